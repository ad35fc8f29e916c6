#pragma once
// CalculiX (ccx) as an independent reference solver for tests: writes a C3D10 (or C3D4) model of
// a Tet4 mesh (quadratic elements by edge midpoints), a Mooney-Rivlin material
//   W = C10 (Ī1 − 3) + C01 (Ī2 − 3) + (J − 1)² / D1      (CalculiX *HYPERELASTIC, MOONEY-RIVLIN)
// clamped nodes, a dead uniform traction on boundary triangles as consistent nodal forces, and
// reads the final displacements of chosen nodes from *NODE PRINT in the .dat file.
#include <Eigen/Dense>
#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "fe_backend/fe/mesh.hpp"

namespace prestretch::testing {

struct CcxModel {
  const fe::Mesh* mesh = nullptr;
  double C10 = 0.0, C01 = 0.0, D1 = 0.0;        // MPa, MPa, 1/MPa
  std::vector<int> clamped_nodes;               // all three components fixed (with the midside
                                                // nodes of edges between two clamped nodes)
  std::vector<std::array<int, 3>> loaded_faces; // boundary triangles carrying the traction
  Eigen::Vector3d traction = Eigen::Vector3d::Zero();   // MPa on the reference area (dead load)
  std::vector<int> print_nodes;                 // Tet4 node indices whose displacement is read back
  bool fix_all_z = false;                       // u_z = 0 at every node (plane strain in x-y)
  int increments = 10;                          // fixed, equal increments (*STATIC, DIRECT)
  bool quadratic = true;                        // C3D10 (else C3D4)
};

struct CcxResult {
  bool ok = false;
  std::string message;                          // why it failed (ccx output tail)
  std::vector<Eigen::Vector3d> displacement;    // per print node, end of the step
  double seconds = 0.0;
  int elements = 0, nodes = 0;
};

// True when the `ccx` executable is on the PATH.
bool ccx_available();

// Writes <workdir>/job.inp, runs ccx there and parses job.dat.
CcxResult run_ccx(const CcxModel& model, const std::filesystem::path& workdir);

}  // namespace prestretch::testing
