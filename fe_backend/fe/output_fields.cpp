#include "fe_backend/fe/output_fields.hpp"

#include <stdexcept>
#include <string>

#include "fe_backend/fe/material.hpp"

namespace prestretch::fe {

VtuData solution_fields(const Assembler& assembler, const State& state) {
  const Mesh& mesh = assembler.problem().mesh;
  if (state.displacement.cols() != mesh.num_nodes())
    throw std::invalid_argument("solution_fields: the displacement has " +
                                std::to_string(state.displacement.cols()) + " columns for " +
                                std::to_string(mesh.num_nodes()) + " nodes");
  VtuData d;
  VtuArray u{"displacement", 3, {}, false};
  u.values.assign(state.displacement.data(), state.displacement.data() + state.displacement.size());
  d.point_data.push_back(std::move(u));
  VtuArray fibre{"fibre", 3, {}, false}, fibre_current{"fibre_current", 3, {}, false},
      lc{"lambda_C", 1, {}, false}, ls{"lambda_s", 1, {}, false}, sp{"S_passive", 1, {}, false},
      sa{"S_active", 1, {}, false}, act{"activation", 1, {}, false}, E{"green_strain", 6, {}, false},
      J{"J", 1, {}, false}, region{"region", 1, {}, true};
  for (int e = 0; e < mesh.num_tets(); ++e) {
    Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
    for (int i = 0; i < 4; ++i) {
      const int a = mesh.tets[e][i];
      F += (mesh.nodes.col(a) + state.displacement.col(a)) * assembler.shape_gradients(e).row(i);
    }
    const Eigen::Matrix3d C = F.transpose() * F;
    const int r = mesh.tet_region[e];
    const FibreLoad load = r < static_cast<int>(state.loads.fibre.size()) ? state.loads.fibre[r] : FibreLoad{};
    const Eigen::Vector3d& a0 = assembler.tet_fibre(e);
    const FibreState fs = fibre_state(assembler.tet_material(e), C, a0, load);
    const Eigen::Vector3d a = (F * a0).normalized();
    fibre.values.insert(fibre.values.end(), {a0.x(), a0.y(), a0.z()});
    fibre_current.values.insert(fibre_current.values.end(), {a.x(), a.y(), a.z()});
    lc.values.push_back(fs.lambda_C);
    ls.values.push_back(fs.lambda_s);
    sp.values.push_back(fs.S_passive);
    sa.values.push_back(fs.S_active);
    act.values.push_back(load.activation);
    const Eigen::Matrix3d G = 0.5 * (C - Eigen::Matrix3d::Identity());
    E.values.insert(E.values.end(), {G(0, 0), G(1, 1), G(2, 2), G(0, 1), G(1, 2), G(0, 2)});
    J.values.push_back(F.determinant());
    region.values.push_back(r);
  }
  for (auto* f : {&fibre, &fibre_current, &lc, &ls, &sp, &sa, &act, &E, &J, &region})
    d.cell_data.push_back(std::move(*f));
  return d;
}

State reference_state(const Mesh& mesh) {
  State s;
  s.displacement = Eigen::Matrix3Xd::Zero(3, mesh.num_nodes());
  return s;
}

}  // namespace prestretch::fe
