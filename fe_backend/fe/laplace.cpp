#include "fe_backend/fe/laplace.hpp"

#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/cholmod_solver.hpp"

#include <Eigen/Sparse>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace prestretch::fe {

namespace {
// Shape-function gradients of a linear tet: rows of the inverse of [x1-x0, x2-x0, x3-x0]^T give
// ∇N1..∇N3, and ∇N0 = -(∇N1 + ∇N2 + ∇N3).
Eigen::Matrix<double, 4, 3> shape_gradients(const Eigen::Matrix3Xd& nodes, const std::array<int, 4>& t,
                                            double& volume) {
  Eigen::Matrix3d J;
  for (int a = 0; a < 3; ++a) J.row(a) = (nodes.col(t[a + 1]) - nodes.col(t[0])).transpose();
  volume = J.determinant() / 6.0;
  const Eigen::Matrix3d G = J.inverse();   // columns: ∇N1, ∇N2, ∇N3
  Eigen::Matrix<double, 4, 3> g;
  for (int a = 0; a < 3; ++a) g.row(a + 1) = G.col(a).transpose();
  g.row(0) = -(g.row(1) + g.row(2) + g.row(3));
  return g;
}
}  // namespace

std::string LaplaceSummary::report() const {
  std::ostringstream os;
  os << "laplace: " << num_tets << " tets, " << num_nodes << " nodes, " << num_free
     << " unknowns, residual " << residual_inf << ", min |grad u| " << min_gradient;
  return os.str();
}

Eigen::Vector3d tet_gradient(const Eigen::Matrix3Xd& nodes, const std::array<int, 4>& t,
                             const Eigen::VectorXd& u) {
  double volume = 0.0;
  const auto g = shape_gradients(nodes, t, volume);
  Eigen::Vector3d grad = Eigen::Vector3d::Zero();
  for (int a = 0; a < 4; ++a) grad += u[t[a]] * g.row(a).transpose();
  return grad;
}

LaplaceResult solve_laplace(const Eigen::Matrix3Xd& nodes, const std::vector<std::array<int, 4>>& tets,
                            const std::vector<int>& low_nodes, const std::vector<int>& high_nodes,
                            const LaplaceOptions& options) {
  const int n = static_cast<int>(nodes.cols());
  if (tets.empty()) throw std::invalid_argument("laplace: no tetrahedra");
  if (low_nodes.empty()) throw std::invalid_argument("laplace: the low-value node set is empty");
  if (high_nodes.empty()) throw std::invalid_argument("laplace: the high-value node set is empty");
  std::vector<int> used(n, 0);
  for (std::size_t e = 0; e < tets.size(); ++e)
    for (int i : tets[e]) {
      if (i < 0 || i >= n)
        throw std::invalid_argument("laplace: tet " + std::to_string(e) + " has node index " + std::to_string(i) +
                                    " outside [0, " + std::to_string(n) + ")");
      used[i] = 1;
    }
  // Node role: -1 free, 0 low, 1 high.
  std::vector<int> role(n, -1);
  for (int i : low_nodes) {
    if (i < 0 || i >= n || !used[i])
      throw std::invalid_argument("laplace: low-value node " + std::to_string(i) + " is not on the tets");
    role[i] = 0;
  }
  for (int i : high_nodes) {
    if (i < 0 || i >= n || !used[i])
      throw std::invalid_argument("laplace: high-value node " + std::to_string(i) + " is not on the tets");
    if (role[i] == 0)
      throw std::invalid_argument("laplace: node " + std::to_string(i) + " is in both Dirichlet sets");
    role[i] = 1;
  }
  std::vector<int> free_index(n, -1);
  int num_free = 0, num_used = 0;
  for (int i = 0; i < n; ++i) {
    num_used += used[i];
    if (used[i] && role[i] < 0) free_index[i] = num_free++;
  }
  const double value[2] = {options.low_value, options.high_value};

  // Assemble K_ff and the right-hand side -K_fd u_d (element stiffness V ∇Na·∇Nb).
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(tets.size() * 16);
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(num_free);
  for (std::size_t e = 0; e < tets.size(); ++e) {
    double volume = 0.0;
    const auto g = shape_gradients(nodes, tets[e], volume);
    if (!(volume > 0.0))
      throw std::invalid_argument("laplace: tet " + std::to_string(e) + " has non-positive volume " +
                                  std::to_string(volume));
    const Eigen::Matrix4d k = volume * g * g.transpose();
    for (int a = 0; a < 4; ++a) {
      const int fa = free_index[tets[e][a]];
      if (fa < 0) continue;
      for (int b = 0; b < 4; ++b) {
        const int nb = tets[e][b];
        const int fb = free_index[nb];
        if (fb >= 0) triplets.emplace_back(fa, fb, k(a, b));
        else rhs[fa] -= k(a, b) * value[role[nb]];
      }
    }
  }
  LaplaceResult result;
  result.u = Eigen::VectorXd::Constant(n, std::numeric_limits<double>::quiet_NaN());
  for (int i = 0; i < n; ++i)
    if (used[i] && role[i] >= 0) result.u[i] = value[role[i]];
  if (num_free > 0) {
    // A piece of the mesh without a Dirichlet node makes K singular: find it by a sweep over the
    // tets from the Dirichlet nodes before factorizing.
    {
      std::vector<int> parent(n);
      for (int i = 0; i < n; ++i) parent[i] = i;
      auto find = [&](int i) {
        while (parent[i] != i) i = parent[i] = parent[parent[i]];
        return i;
      };
      for (const auto& t : tets)
        for (int a = 1; a < 4; ++a) parent[find(t[a])] = find(t[0]);
      std::vector<char> anchored(n, 0);
      for (int i = 0; i < n; ++i)
        if (used[i] && role[i] >= 0) anchored[find(i)] = 1;
      for (int i = 0; i < n; ++i)
        if (used[i] && !anchored[find(i)])
          throw std::invalid_argument("laplace: node " + std::to_string(i) +
                                      " is on a piece of the mesh that touches neither node set (singular)");
    }
    Eigen::SparseMatrix<double> K(num_free, num_free);
    K.setFromTriplets(triplets.begin(), triplets.end());
    Eigen::SparseMatrix<double> upper = K.triangularView<Eigen::Upper>();
    upper.makeCompressed();
    UpperMatrix A;
    A.n = num_free;
    A.col_ptr.assign(upper.outerIndexPtr(), upper.outerIndexPtr() + num_free + 1);
    A.row_idx.assign(upper.innerIndexPtr(), upper.innerIndexPtr() + upper.nonZeros());
    A.values.assign(upper.valuePtr(), upper.valuePtr() + upper.nonZeros());
    // Supernodal CHOLMOD (the FE core's solver): a simplicial factor of the ~50k-node muscles of
    // the fine mesh takes minutes, this takes about a second.
    CholmodSolver solver;
    Eigen::VectorXd x(num_free);
    if (!solver.factorize(A) || !solver.solve(rhs.data(), x.data()) || !x.allFinite())
      throw std::invalid_argument("laplace: the sparse Cholesky failed: " + solver.message());
    result.summary.residual_inf = (K * x - rhs).cwiseAbs().maxCoeff();
    for (int i = 0; i < n; ++i)
      if (free_index[i] >= 0) result.u[i] = x[free_index[i]];
  }
  double scale = 0.0;   // a length scale for "vanishing": |Δu| over the mesh extent
  {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    for (int i = 0; i < n; ++i)
      if (used[i]) { lo = lo.cwiseMin(nodes.col(i)); hi = hi.cwiseMax(nodes.col(i)); }
    scale = std::abs(options.high_value - options.low_value) / std::max((hi - lo).norm(), 1e-300);
  }
  result.direction.reserve(tets.size());
  result.summary.min_gradient = std::numeric_limits<double>::infinity();
  for (std::size_t e = 0; e < tets.size(); ++e) {
    const Eigen::Vector3d g = tet_gradient(nodes, tets[e], result.u);
    const double norm = g.norm();
    result.summary.min_gradient = std::min(result.summary.min_gradient, norm);
    if (!(norm > 1e-9 * scale))
      throw std::invalid_argument("laplace: tet " + std::to_string(e) + " has a vanishing gradient (|grad u| = " +
                                  std::to_string(norm) + "): no direction defined");
    result.direction.push_back(g / norm);
  }
  result.summary.num_nodes = num_used;
  result.summary.num_free = num_free;
  result.summary.num_tets = static_cast<int>(tets.size());
  return result;
}

}  // namespace prestretch::fe
