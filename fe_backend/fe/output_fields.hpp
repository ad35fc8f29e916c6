#pragma once
// The fields of a solved configuration that ParaView shows: what `prestretch fe run --vtu` and
// `prestretch arm run --vtu` write per converged step.
#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/solver.hpp"
#include "fe_backend/fe/vtu.hpp"

namespace prestretch::fe {

// Point data: displacement (mm). Cell data per tet: fibre (the reference direction a0),
// fibre_current (F a0 / |F a0|), lambda_C, lambda_s (λ_C + ε_pre), S_passive and S_active (the
// fibre terms' S^ff, MPa, S_active including γ α), activation (α), green_strain (E, Voigt order
// 11 22 33 12 23 13), J (det F of the tet), region. `state.displacement` must have a column per
// node; regions beyond `state.loads.fibre` count as unloaded.
VtuData solution_fields(const Assembler& assembler, const State& state);

// The unloaded reference configuration (zero displacement, no fibre loads): step 0 of a series.
State reference_state(const Mesh& mesh);

}  // namespace prestretch::fe
