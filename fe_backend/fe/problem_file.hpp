#pragma once
// TOML problem files for `prestretch fe run`: mesh (Gmsh file or generator), materials per region
// (preset muscle | tendon | transition plus overrides of any parameter of the law), fibres,
// boundary conditions, tractions, an optional rigid hinge, load steps and solver settings.
// See examples/fe/*.toml and docs/fe.md for the keys. Every error names the file, the line and the
// key: unknown keys, wrong types, non-positive parameters, missing groups or regions.
#include <filesystem>
#include <string>

#include "fe_backend/fe/problem.hpp"
#include "fe_backend/fe/solver.hpp"

namespace prestretch::fe {

struct ProblemFile {
  Problem problem;
  SolverOptions options;
};

// Throws std::invalid_argument "FILE:LINE: message" for anything wrong.
ProblemFile read_problem_file(const std::filesystem::path& path);
// The same from a string (path is only used in messages; relative mesh files resolve against
// its directory).
ProblemFile parse_problem(const std::string& text, const std::filesystem::path& path);

}  // namespace prestretch::fe
