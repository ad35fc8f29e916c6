#pragma once
// Scalar Laplace problem on a subset of the tets of a mesh, used to build muscle fibre fields
// (Handsfield et al. 2017: the fibres follow the gradient of a harmonic "flow potential" between
// the tendon interfaces). Linear (P1) tets, Dirichlet values on two node sets, natural (zero
// flux) boundary elsewhere. The FE core knows nothing of muscles: callers give tets and sets.
#include <Eigen/Dense>
#include <array>
#include <string>
#include <vector>

namespace prestretch::fe {

struct LaplaceOptions {
  double low_value = 0.0;    // u on `low_nodes` (e.g. the origin face)
  double high_value = 1.0;   // u on `high_nodes` (e.g. the insertion face)
};

struct LaplaceSummary {
  int num_nodes = 0;          // nodes touched by the tets
  int num_free = 0;           // unknowns of the reduced system
  int num_tets = 0;
  double residual_inf = 0.0;  // max |K u| over the free nodes after the solve
  double min_gradient = 0.0;  // smallest |∇u| over the tets (a zero means no direction)
  std::string report() const;
};

struct LaplaceResult {
  Eigen::VectorXd u;                       // per mesh node; NaN for nodes not on the tets
  std::vector<Eigen::Vector3d> direction;  // ∇u/|∇u| per tet of the subset, in the given order
  LaplaceSummary summary;
};

// Solves ∇²u = 0 on `tets` (indices into `nodes`, positive volume) with u = low_value on
// low_nodes and u = high_value on high_nodes, by a sparse Cholesky (CHOLMOD, supernodal) of the
// reduced stiffness. Throws std::invalid_argument if a set is empty, the sets
// overlap, a node of a set is not on the tets, a connected piece of the tets touches no Dirichlet
// node (singular), or a tet has a vanishing gradient (no direction defined).
LaplaceResult solve_laplace(const Eigen::Matrix3Xd& nodes, const std::vector<std::array<int, 4>>& tets,
                            const std::vector<int>& low_nodes, const std::vector<int>& high_nodes,
                            const LaplaceOptions& options = {});

// Gradient of a P1 field on one tet (constant inside it).
Eigen::Vector3d tet_gradient(const Eigen::Matrix3Xd& nodes, const std::array<int, 4>& tet,
                             const Eigen::VectorXd& u);

}  // namespace prestretch::fe
