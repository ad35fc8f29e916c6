#include "fe_backend/fe/assembly.hpp"

#include <sched.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <functional>
#include <queue>
#include <unordered_map>
#include <stdexcept>
#include <thread>

#include "fe_backend/fe/contact.hpp"

namespace prestretch::fe {

namespace {

// Fewer tets than this per thread are assembled by fewer threads: starting a thread costs tens of
// microseconds, a tet's stress, tangent and scatter about two.
constexpr int kMinTetsPerThread = 2000;

// Scatter tables above this size are not built; assembly then searches each column. The nodal
// 1-ring groups are the large part: about 9 × 15² positions per node.
constexpr std::size_t kMaxScatterBytes = std::size_t(512) << 20;

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// Gradient of the current tet volume v = (x1−x0)·((x2−x0)×(x3−x0))/6 with respect to the four
// node positions.
void volume_gradient(const Eigen::Vector3d x[4], Eigen::Vector3d g[4]) {
  const Eigen::Vector3d a = x[1] - x[0], b = x[2] - x[0], c = x[3] - x[0];
  g[1] = b.cross(c) / 6.0;
  g[2] = c.cross(a) / 6.0;
  g[3] = a.cross(b) / 6.0;
  g[0] = -(g[1] + g[2] + g[3]);
}

// Hessian of v (12 x 12, node-major). With T = a·(b×c) = ε_ijk a_i b_j c_k the edge blocks are
// ∂²T/∂a∂b = −[c]×, ∂²T/∂b∂c = −[a]×, ∂²T/∂a∂c = [b]× (and transposes); node 0 enters through
// a = x1 − x0, b = x2 − x0, c = x3 − x0.
void volume_hessian(const Eigen::Vector3d x[4], double scale, Eigen::Matrix<double, 12, 12>& H) {
  const Eigen::Vector3d a = x[1] - x[0], b = x[2] - x[0], c = x[3] - x[0];
  Eigen::Matrix3d E[3][3];
  E[0][0] = E[1][1] = E[2][2] = Eigen::Matrix3d::Zero();
  E[0][1] = -skew(c) * (scale / 6.0);
  E[1][2] = -skew(a) * (scale / 6.0);
  E[0][2] = skew(b) * (scale / 6.0);
  E[1][0] = E[0][1].transpose();
  E[2][1] = E[1][2].transpose();
  E[2][0] = E[0][2].transpose();
  Eigen::Matrix3d row_sum[3], total = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d col_sum[3];
  for (int i = 0; i < 3; ++i) {
    row_sum[i] = E[i][0] + E[i][1] + E[i][2];
    col_sum[i] = E[0][i] + E[1][i] + E[2][i];
    total += row_sum[i];
  }
  H.block<3, 3>(0, 0) += total;
  for (int i = 0; i < 3; ++i) {
    H.block<3, 3>(0, 3 * (i + 1)) -= col_sum[i];
    H.block<3, 3>(3 * (i + 1), 0) -= row_sum[i];
    for (int j = 0; j < 3; ++j) H.block<3, 3>(3 * (i + 1), 3 * (j + 1)) += E[i][j];
  }
}

// r += the forces of the rigid-body interactions and anchor springs (fe/contact.hpp) and of the
// deformable-body contacts (∂E/∂x = −f m at the slave node, f ξ_i m at the triangle's nodes);
// returns the interactions' moment on θ.
double add_contact_forces(const std::vector<NodeInteraction>& interactions,
                          const std::vector<SurfaceContactTerm>& surface, Eigen::Matrix3Xd& r) {
  double moment = 0.0;
  for (const NodeInteraction& t : interactions) {
    r.col(t.node) += t.dx;
    moment += t.dtheta;
  }
  for (const SurfaceContactTerm& t : surface) {
    const Eigen::Vector3d f = t.force * t.outward;
    r.col(t.node) -= f;
    for (int i = 0; i < 3; ++i) r.col(t.face[i]) += t.xi[i] * f;
  }
  return moment;
}

}  // namespace

Eigen::Matrix3d rotation(const Eigen::Vector3d& n, double theta) {
  const Eigen::Matrix3d K = skew(n);
  return Eigen::Matrix3d::Identity() + std::sin(theta) * K + (1.0 - std::cos(theta)) * K * K;
}

int UpperMatrix::find(int i, int j) const {
  const auto begin = row_idx.begin() + col_ptr[j], end = row_idx.begin() + col_ptr[j + 1];
  const auto it = std::lower_bound(begin, end, i);
  if (it == end || *it != i) return -1;
  return static_cast<int>(it - row_idx.begin());
}

Eigen::MatrixXd UpperMatrix::dense() const {
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  for (int j = 0; j < n; ++j)
    for (int p = col_ptr[j]; p < col_ptr[j + 1]; ++p) {
      A(row_idx[p], j) = values[p];
      A(j, row_idx[p]) = values[p];
    }
  return A;
}

void UpperMatrix::multiply(const double* x, double* y) const {
  std::fill(y, y + n, 0.0);
  // Column j's own sum is kept in a register: no row of an earlier column is j (rows <= their
  // column), so y[j] is still 0 here and the sums are the same, in the same order, as adding
  // into y[j] entry by entry.
  for (int j = 0; j < n; ++j) {
    const double xj = x[j];
    double yj = 0.0;
    for (int p = col_ptr[j]; p < col_ptr[j + 1]; ++p) {
      const int i = row_idx[p];
      const double v = values[p];
      if (i != j) {
        y[i] += v * xj;
        yj += v * x[i];
      } else {
        yj += v * xj;
      }
    }
    y[j] = yj;
  }
}

Assembler::Assembler(const Problem& problem, const Eigen::Matrix3Xd* start_displacement)
    : problem_(problem) {
  validate(problem);
  const Mesh& mesh = problem.mesh;
  const int nn = mesh.num_nodes(), ne = mesh.num_tets();

  // Region setups per tet, fibres, reference geometry.
  std::vector<int> setup_of_region(mesh.region_names.size(), -1);
  for (std::size_t s = 0; s < problem.regions.size(); ++s)
    setup_of_region[mesh.region(problem.regions[s].name)] = static_cast<int>(s);
  tet_setup_.resize(ne);
  fibre_.resize(ne);
  dN_.resize(ne);
  volume_.resize(ne);
  for (int e = 0; e < ne; ++e) {
    tet_setup_[e] = setup_of_region[mesh.tet_region[e]];
    const Eigen::Vector3d f =
        problem.tet_fibre.empty() ? problem.regions[tet_setup_[e]].fibre : problem.tet_fibre[e];
    fibre_[e] = f.normalized();
    const auto& t = mesh.tets[e];
    Eigen::Matrix3d Dm;
    for (int k = 0; k < 3; ++k) Dm.col(k) = mesh.nodes.col(t[k + 1]) - mesh.nodes.col(t[0]);
    const Eigen::Matrix3d Dinv = Dm.inverse();
    // F = Σ x_i ⊗ ∇N_i with ∇N_i (i = 1..3) the rows of Dm⁻¹, ∇N_0 = −Σ.
    for (int k = 0; k < 3; ++k) dN_[e].row(k + 1) = Dinv.row(k);
    dN_[e].row(0) = -(Dinv.row(0) + Dinv.row(1) + Dinv.row(2));
    volume_[e] = Dm.determinant() / 6.0;
  }

  // Volume groups: the tets of each with their weights, and the reverse map.
  tet_group_ptr_.assign(ne + 1, 0);
  if (problem.volume_averaging == VolumeAveraging::nodal) {
    tet_groups_.resize(4 * static_cast<std::size_t>(ne));
    tet_group_weight_.assign(tet_groups_.size(), 0.25);
    for (int e = 0; e < ne; ++e) {
      for (int i = 0; i < 4; ++i) tet_groups_[4 * e + i] = mesh.tets[e][i];
      tet_group_ptr_[e + 1] = 4 * (e + 1);
    }
  } else {
    tet_groups_ = volume_patches(mesh);
    tet_group_weight_.assign(tet_groups_.size(), 1.0);
    for (int e = 0; e < ne; ++e) tet_group_ptr_[e + 1] = e + 1;
  }
  const int ng = tet_groups_.empty() ? 0 : *std::max_element(tet_groups_.begin(), tet_groups_.end()) + 1;
  group_tet_ptr_.assign(ng + 1, 0);
  for (int g : tet_groups_) ++group_tet_ptr_[g + 1];
  for (int g = 0; g < ng; ++g) group_tet_ptr_[g + 1] += group_tet_ptr_[g];
  group_tets_.resize(group_tet_ptr_[ng]);
  group_tet_weight_.resize(group_tet_ptr_[ng]);
  group_volume_.assign(ng, 0.0);
  group_k_.assign(ng, 0.0);
  {
    std::vector<int> fill(group_tet_ptr_.begin(), group_tet_ptr_.end() - 1);
    for (int e = 0; e < ne; ++e) {
      const double k = problem.regions[tet_setup_[e]].material.k;
      for (int q = tet_group_ptr_[e]; q < tet_group_ptr_[e + 1]; ++q) {
        const int g = tet_groups_[q];
        const double w = tet_group_weight_[q];
        group_tets_[fill[g]] = e;
        group_tet_weight_[fill[g]++] = w;
        group_volume_[g] += w * volume_[e];
        group_k_[g] += w * k * volume_[e];
      }
    }
  }
  for (int g = 0; g < ng; ++g)
    if (group_volume_[g] > 0.0) group_k_[g] /= group_volume_[g];   // 0: a node in no tet

  // Equation numbering: node-major, free components only, θ last.
  equation_.assign(3 * nn, 0);
  carried_.assign(nn, 0);
  for (const DirichletCondition& d : problem.dirichlet)
    for (int a : mesh.node_set(d.node_set))
      for (int c = 0; c < 3; ++c)
        if (d.fixed[c]) equation_[3 * a + c] = -1;
  if (problem.hinge) {
    axis_n_ = problem.hinge->axis_direction.normalized();
    axis_c_ = problem.hinge->axis_point;
    for (int a : mesh.node_set(problem.hinge->node_set)) {
      carried_[a] = 1;
      for (int c = 0; c < 3; ++c) equation_[3 * a + c] = -2;
    }
  }
  num_equations_ = 0;
  for (int& q : equation_)
    if (q == 0) q = num_equations_++;
  if (problem.hinge) theta_equation_ = num_equations_++;
  follow_weights();

  // Surface-contact candidates where the solve starts: each couples a slave node to the three
  // nodes of a master triangle (the master bodies found once each, surface_contact_masters).
  if (!problem.surface_contacts.empty()) {
    Eigen::Matrix3Xd x = mesh.nodes;
    if (start_displacement && start_displacement->cols() == nn) x += *start_displacement;
    const SurfaceContactMasters masters = surface_contact_masters(problem);
    for (std::size_t k = 0; k < problem.surface_contacts.size(); ++k)
      surface_contacts_.emplace_back(mesh, problem.surface_contacts[k], masters.masters[k], x, carried_);
  }

  // Node adjacency: b and c couple when some volume group has both among the nodes of its tets
  // (every tet lies in a group, so this includes the element stencil). With nodal averaging that
  // is the 2-ring.
  group_node_ptr_.assign(group_tet_ptr_.size(), 0);
  {
    std::vector<int> mark(nn, -1);
    for (std::size_t g = 0; g + 1 < group_tet_ptr_.size(); ++g) {
      for (int q = group_tet_ptr_[g]; q < group_tet_ptr_[g + 1]; ++q)
        for (int b : mesh.tets[group_tets_[q]])
          if (mark[b] != static_cast<int>(g)) {
            mark[b] = static_cast<int>(g);
            group_nodes_.push_back(b);
          }
      group_node_ptr_[g + 1] = static_cast<int>(group_nodes_.size());
    }
  }
  std::vector<int> node_group_ptr(nn + 1, 0), node_groups;
  for (int b : group_nodes_) ++node_group_ptr[b + 1];
  for (int a = 0; a < nn; ++a) node_group_ptr[a + 1] += node_group_ptr[a];
  node_groups.resize(group_nodes_.size());
  {
    std::vector<int> fill(node_group_ptr.begin(), node_group_ptr.end() - 1);
    for (std::size_t g = 0; g + 1 < group_node_ptr_.size(); ++g)
      for (int q = group_node_ptr_[g]; q < group_node_ptr_[g + 1]; ++q)
        node_groups[fill[group_nodes_[q]]++] = static_cast<int>(g);
  }
  // Columns of the equation pattern (upper triangle: row <= column).
  pattern_.n = num_equations_;
  pattern_.col_ptr.assign(num_equations_ + 1, 0);
  std::vector<int> mark(nn, -1), stencil;
  std::vector<char> couples_to_theta(nn, 0);
  std::vector<std::vector<int>> columns(num_equations_);
  for (int b = 0; b < nn; ++b) {
    stencil.clear();
    for (int p = node_group_ptr[b]; p < node_group_ptr[b + 1]; ++p) {
      const int g = node_groups[p];
      for (int q = group_node_ptr_[g]; q < group_node_ptr_[g + 1]; ++q)
        if (mark[group_nodes_[q]] != b) {
          mark[group_nodes_[q]] = b;
          stencil.push_back(group_nodes_[q]);
        }
    }
    std::sort(stencil.begin(), stencil.end());
    // Equations next to a carried node, or to a following one (whose frame turns with θ), couple
    // to θ.
    for (int c : stencil)
      if (carried_[c] || follow_weight(c) > 0.0) couples_to_theta[b] = 1;
    for (int cb = 0; cb < 3; ++cb) {
      const int j = equation_[3 * b + cb];
      if (j < 0) continue;
      auto& col = columns[j];
      for (int c : stencil)
        for (int cc = 0; cc < 3; ++cc) {
          const int i = equation_[3 * c + cc];
          if (i >= 0 && i <= j) col.push_back(i);
        }
    }
  }
  auto couple = [&](int a, int b) {   // rows of a into the columns of b (upper triangle)
    for (int cb = 0; cb < 3; ++cb) {
      const int j = equation_[3 * b + cb];
      if (j < 0) continue;
      for (int ca = 0; ca < 3; ++ca) {
        const int i = equation_[3 * a + ca];
        if (i >= 0 && i <= j) columns[j].push_back(i);
      }
    }
  };
  for (const SurfaceContactSearch& search : surface_contacts_)
    for (std::size_t s = 0; s < search.slaves().size(); ++s)
      for (int q = search.candidate_ptr()[s]; q < search.candidate_ptr()[s + 1]; ++q)
        for (int a : search.faces()[search.candidates()[q]]) {
          const int slave = search.slaves()[s];
          couple(slave, a);
          couple(a, slave);
          if (follow_weight(slave) > 0.0 || follow_weight(a) > 0.0)
            couples_to_theta[slave] = couples_to_theta[a] = 1;
        }
  if (theta_equation_ >= 0) {
    auto& col = columns[theta_equation_];
    for (int b = 0; b < nn; ++b)
      if (couples_to_theta[b])
        for (int cb = 0; cb < 3; ++cb)
          if (equation_[3 * b + cb] >= 0) col.push_back(equation_[3 * b + cb]);
    // Contact with carried capsules and springs to carried anchors couple their nodes to θ.
    for (int b : hinge_coupled_nodes(problem))
      for (int cb = 0; cb < 3; ++cb)
        if (equation_[3 * b + cb] >= 0) col.push_back(equation_[3 * b + cb]);
    col.push_back(theta_equation_);
  }
  for (int j = 0; j < num_equations_; ++j) {
    auto& col = columns[j];
    std::sort(col.begin(), col.end());
    col.erase(std::unique(col.begin(), col.end()), col.end());
    if (col.empty() || col.back() != j) col.push_back(j);   // keep the diagonal
    pattern_.col_ptr[j + 1] = pattern_.col_ptr[j] + static_cast<int>(col.size());
  }
  pattern_.row_idx.reserve(pattern_.col_ptr[num_equations_]);
  for (auto& col : columns) {
    pattern_.row_idx.insert(pattern_.row_idx.end(), col.begin(), col.end());
    std::vector<int>().swap(col);
  }
  pattern_.values.assign(pattern_.row_idx.size(), 0.0);
  build_scatter_tables();
  build_follow_blocks();
}

void Assembler::follow_weights() {
  follow_weight_.clear();
  following_.clear();
  if (!problem_.hinge) return;
  const RigidHinge& hinge = *problem_.hinge;
  if (!(hinge.follow_length > 0.0) && hinge.follow_weights.empty()) return;
  const Mesh& mesh = problem_.mesh;
  const int nn = mesh.num_nodes();
  const double length = std::max(hinge.follow_length, 0.0);
  // Distances from the carried set along the edges (Dijkstra from all carried nodes), up to
  // `length` (none needed without it: only the given weights then).
  std::vector<double> d(nn, length);
  if (length > 0.0) {
    std::vector<std::vector<std::pair<int, double>>> edges(nn);
    for (const auto& t : mesh.tets)
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j) {
          const double l = (mesh.nodes.col(t[i]) - mesh.nodes.col(t[j])).norm();
          edges[t[i]].emplace_back(t[j], l);
          edges[t[j]].emplace_back(t[i], l);
        }
    using Entry = std::pair<double, int>;
    std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> queue;
    for (int a = 0; a < nn; ++a)
      if (carried_[a]) {
        d[a] = 0.0;
        queue.emplace(0.0, a);
      }
    while (!queue.empty()) {
      const auto [da, a] = queue.top();
      queue.pop();
      if (da > d[a]) continue;
      for (const auto& [b, l] : edges[a])
        if (da + l < d[b]) {
          d[b] = da + l;
          queue.emplace(d[b], b);
        }
    }
  }
  follow_weight_.assign(nn, 0.0);
  for (int a = 0; a < nn; ++a) {
    const bool free = equation_[3 * a] >= 0 && equation_[3 * a + 1] >= 0 && equation_[3 * a + 2] >= 0;
    const double w = std::max(d[a] < length ? 1.0 - d[a] / length : 0.0,
                              hinge.follow_weights.empty() ? 0.0 : hinge.follow_weights[a]);
    if (carried_[a] || !free || !(w > 0.0)) continue;
    follow_weight_[a] = w;
    following_.push_back(a);
  }
}

void Assembler::build_follow_blocks() {
  follow_blocks_.clear();
  theta_position_.clear();
  if (following_.empty()) return;
  const int nn = problem_.mesh.num_nodes();
  std::vector<int> node_of(num_equations_, -1), component_of(num_equations_, -1);
  for (int a = 0; a < nn; ++a)
    for (int c = 0; c < 3; ++c)
      if (equation_[3 * a + c] >= 0) {
        node_of[equation_[3 * a + c]] = a;
        component_of[equation_[3 * a + c]] = c;
      }
  std::unordered_map<long long, int> index;
  for (int j = 0; j < pattern_.n; ++j) {
    const int b = node_of[j];
    if (b < 0) continue;   // the θ column
    for (int p = pattern_.col_ptr[j]; p < pattern_.col_ptr[j + 1]; ++p) {
      const int a = node_of[pattern_.row_idx[p]];
      if (a < 0 || (follow_weight(a) == 0.0 && follow_weight(b) == 0.0)) continue;
      const long long key = static_cast<long long>(a) * nn + b;
      auto [it, added] = index.emplace(key, static_cast<int>(follow_blocks_.size()));
      if (added) {
        FollowBlock block;
        block.a = a;
        block.b = b;
        block.position.fill(-1);
        follow_blocks_.push_back(block);
      }
      follow_blocks_[it->second].position[component_of[pattern_.row_idx[p]] + 3 * component_of[j]] = p;
    }
  }
  theta_position_.assign(num_equations_, -1);
  for (int p = pattern_.col_ptr[theta_equation_]; p < pattern_.col_ptr[theta_equation_ + 1]; ++p)
    theta_position_[pattern_.row_idx[p]] = p;
}

Eigen::Matrix3d Assembler::follow_rotation(int node, double theta) const {
  return rotation(axis_n_, follow_weight_[node] * theta);
}

// K = Jᵀ K_x J + Σ_a r_a · ∂²x_a/∂z² for the following frames, in place (K holds K_x on entry:
// the tangent in the free displacements and θ, carried nodes already mapped through θ). J is the
// identity but for a following node a: ∂x_a/∂v_a = R_a, ∂x_a/∂θ = g_a = w_a n × (x_a − c); the
// second derivatives are ∂²x_a/∂θ² = w_a² n × (n × (x_a − c)) and ∂²x_a/∂θ∂v_a = w_a [n]× R_a.
void Assembler::to_following_frames(const Eigen::VectorXd& z, const Eigen::Matrix3Xd& x,
                                    const Eigen::Matrix3Xd& r, bool moment_mode, UpperMatrix& K) const {
  const double th = theta(z);
  const int t = theta_equation_;
  std::vector<Eigen::Matrix3d> rot(follow_weight_.size(), Eigen::Matrix3d::Identity());
  for (int a : following_) rot[a] = follow_rotation(a, th);
  if (moment_mode) {
    // The θ column from the untransformed values: Jᵀ K_x ĝ, ĝ = J's θ column.
    Eigen::VectorXd g = Eigen::VectorXd::Zero(K.n), y(K.n);
    g[t] = 1.0;
    for (int a : following_)
      g.segment<3>(equation_[3 * a]) = follow_weight_[a] * axis_n_.cross(x.col(a) - axis_c_);
    K.multiply(g.data(), y.data());
    double tt = g.dot(y);
    for (int a : following_) {
      const int i0 = equation_[3 * a];
      const double w = follow_weight_[a];
      const Eigen::Vector3d ra = r.col(a), arm = x.col(a) - axis_c_;
      y.segment<3>(i0) = rot[a].transpose() * (Eigen::Vector3d(y.segment<3>(i0)) - w * axis_n_.cross(ra));
      tt += w * w * axis_n_.cross(axis_n_.cross(arm)).dot(ra);
    }
    for (int i = 0; i < K.n; ++i)
      if (i != t && theta_position_[i] >= 0) K.values[theta_position_[i]] = y[i];
    K.values[theta_position_[t]] = tt;
  }
  for (const FollowBlock& block : follow_blocks_) {
    Eigen::Matrix3d B;
    for (int s = 0; s < 3; ++s)
      for (int q = 0; q < 3; ++q) {
        int p = block.position[q + 3 * s];
        if (p < 0 && block.a == block.b) p = block.position[s + 3 * q];   // the stored upper half
        B(q, s) = p >= 0 ? K.values[p] : 0.0;
      }
    const bool turn_a = follow_weight_[block.a] > 0.0, turn_b = follow_weight_[block.b] > 0.0;
    const Eigen::Matrix3d T = turn_a && turn_b ? Eigen::Matrix3d(rot[block.a].transpose() * B * rot[block.b])
                              : turn_a         ? Eigen::Matrix3d(rot[block.a].transpose() * B)
                                               : Eigen::Matrix3d(B * rot[block.b]);
    for (int k = 0; k < 9; ++k)
      if (block.position[k] >= 0) K.values[block.position[k]] = T.data()[k];
  }
}

void Assembler::build_scatter_tables() {
  const Mesh& mesh = problem_.mesh;
  const int ne = mesh.num_tets(), ng = static_cast<int>(group_volume_.size());
  // About 78 stored entries of a tet's 12 × 12 (its upper triangle) and count (count + 1) / 2
  // node blocks of a group (a few more where prescribed components interleave).
  std::size_t group_pairs = 0;
  for (int g = 0; g < ng; ++g) {
    const std::size_t count = group_node_ptr_[g + 1] - group_node_ptr_[g];
    group_pairs += count * (count + 1) / 2;
  }
  if (sizeof(std::array<int, 2>) * 78 * static_cast<std::size_t>(ne) +
          sizeof(std::array<int, 11>) * group_pairs > kMaxScatterBytes)
    return;
  // Positions of ∂r_(a,0..2)/∂x_(b,s) in the values, as add_block stores them; -1: not stored.
  // Where a's three components are free they are consecutive rows of every column, so one search
  // finds all three (as in add_block's fast path).
  auto positions = [&](int a, int b, int s, int* at) {
    at[0] = at[1] = at[2] = -1;
    const int j = equation_[3 * b + s];
    if (j < 0) return;
    const int i0 = equation_[3 * a];
    if (i0 >= 0 && equation_[3 * a + 1] == i0 + 1 && equation_[3 * a + 2] == i0 + 2 && i0 + 2 <= j) {
      const int p = pattern_.find(i0, j);
      if (p >= 0) {
        at[0] = p;
        at[1] = p + 1;
        at[2] = p + 2;
      }
      return;
    }
    for (int r = 0; r < 3; ++r) {
      const int i = equation_[3 * a + r];
      if (i >= 0 && i <= j) at[r] = pattern_.find(i, j);
    }
  };
  tet_scatter_ptr_.assign(ne + 1, 0);
  tet_scatter_.clear();
  tet_carried_.assign(ne, 0);
  for (int e = 0; e < ne; ++e) {
    const auto& t = mesh.tets[e];
    for (int a : t) tet_carried_[e] = tet_carried_[e] || carried_[a];
    if (!tet_carried_[e])
      for (int c = 0; c < 12; ++c)
        for (int n = 0; n < 4; ++n) {
          int at[3];
          positions(t[n], t[c / 3], c % 3, at);
          for (int r = 0; r < 3; ++r)
            if (at[r] >= 0) tet_scatter_.push_back({3 * n + r + 12 * c, at[r]});
        }
    tet_scatter_ptr_[e + 1] = tet_scatter_.size();
  }
  group_scatter_ptr_.assign(ng + 1, 0);
  group_pairs_.clear();
  for (int g = 0; g < ng; ++g) {
    const int* nodes = group_nodes_.data() + group_node_ptr_[g];
    const int count = group_node_ptr_[g + 1] - group_node_ptr_[g];
    bool any_carried = false;
    for (int i = 0; i < count; ++i) any_carried = any_carried || carried_[nodes[i]];
    if (!any_carried)
      for (int i = 0; i < count; ++i)
        for (int j = 0; j < count; ++j) {
          std::array<int, 11> pair{i, j};
          bool stored = false;
          for (int s = 0; s < 3; ++s) {
            positions(nodes[i], nodes[j], s, pair.data() + 2 + 3 * s);
            for (int r = 0; r < 3; ++r) stored = stored || pair[2 + r + 3 * s] >= 0;
          }
          if (stored) group_pairs_.push_back(pair);
        }
    group_scatter_ptr_[g + 1] = group_pairs_.size();
  }
}

void Assembler::set_scatter_tables(bool use) {
  if (use) {
    if (!scatter_tables()) build_scatter_tables();
    return;
  }
  std::vector<std::size_t>().swap(tet_scatter_ptr_);
  std::vector<std::array<int, 2>>().swap(tet_scatter_);
  std::vector<char>().swap(tet_carried_);
  std::vector<std::size_t>().swap(group_scatter_ptr_);
  std::vector<std::array<int, 11>>().swap(group_pairs_);
}

const MaterialParameters& Assembler::tet_material(int e) const {
  return problem_.regions[tet_setup_[e]].material;
}

void Assembler::set_threads(int threads) {
  if (threads < 0) throw std::invalid_argument("assembly threads must be >= 0 (0: one per core)");
  if (threads > 0) {
    threads_ = threads;
    return;
  }
  // The cores this process may run on (taskset, a container's CPU set), not all of the machine's.
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  const int usable = sched_getaffinity(0, sizeof allowed, &allowed) == 0
                         ? CPU_COUNT(&allowed)
                         : static_cast<int>(std::thread::hardware_concurrency());
  threads_ = std::max(1, usable);
}

double Assembler::theta(const Eigen::VectorXd& z) const {
  return theta_equation_ >= 0 ? z[theta_equation_] : 0.0;
}

void Assembler::positions(const Eigen::VectorXd& z, const LoadValues& loads,
                          Eigen::Matrix3Xd& x) const {
  const Mesh& mesh = problem_.mesh;
  x = mesh.nodes;
  for (int a = 0; a < mesh.num_nodes(); ++a)
    for (int c = 0; c < 3; ++c) {
      const int q = equation_[3 * a + c];
      if (q >= 0) x(c, a) += z[q];
    }
  for (const DirichletCondition& d : problem_.dirichlet)
    for (int a : mesh.node_set(d.node_set))
      for (int c = 0; c < 3; ++c)
        if (d.fixed[c]) x(c, a) = mesh.nodes(c, a) + loads.displacement_scale * d.displacement[c];
  if (theta_equation_ >= 0) {
    const Eigen::Matrix3d R = rotation(axis_n_, theta(z));
    for (int a = 0; a < mesh.num_nodes(); ++a)
      if (carried_[a]) x.col(a) = axis_c_ + R * (mesh.nodes.col(a) - axis_c_);
    for (int a : following_)
      x.col(a) = axis_c_ + follow_rotation(a, theta(z)) *
                               (mesh.nodes.col(a) - axis_c_ + z.segment<3>(equation_[3 * a]));
  }
}

Eigen::VectorXd Assembler::unknowns(const Eigen::Matrix3Xd& displacement, double theta) const {
  Eigen::VectorXd z = Eigen::VectorXd::Zero(num_equations_);
  for (int a = 0; a < problem_.mesh.num_nodes(); ++a)
    for (int c = 0; c < 3; ++c) {
      const int q = equation_[3 * a + c];
      if (q >= 0 && displacement.cols() > a) z[q] = displacement(c, a);
    }
  if (theta_equation_ >= 0) z[theta_equation_] = theta;
  for (int a : following_)
    if (displacement.cols() > a) {
      const Eigen::Vector3d X = problem_.mesh.nodes.col(a);
      z.segment<3>(equation_[3 * a]) =
          follow_rotation(a, theta).transpose() * (X + displacement.col(a) - axis_c_) - (X - axis_c_);
    }
  return z;
}

void Assembler::external_forces(const LoadValues& loads, Eigen::Matrix3Xd& f_ext) const {
  const Mesh& mesh = problem_.mesh;
  f_ext.setZero(3, mesh.num_nodes());
  if (loads.gravity.squaredNorm() > 0.0)
    for (int e = 0; e < mesh.num_tets(); ++e) {
      const Eigen::Vector3d f =
          problem_.regions[tet_setup_[e]].density * volume_[e] / 4.0 * loads.gravity;
      for (int a : mesh.tets[e]) f_ext.col(a) += f;
    }
  if (loads.traction_scale != 0.0)
    for (const Traction& t : problem_.tractions)
      for (const auto& tri : mesh.face_sets.at(t.face_set)) {
        const double area = 0.5 * (mesh.nodes.col(tri[1]) - mesh.nodes.col(tri[0]))
                                      .cross(mesh.nodes.col(tri[2]) - mesh.nodes.col(tri[0]))
                                      .norm();
        const Eigen::Vector3d f = loads.traction_scale * t.traction * area / 3.0;
        for (int a : tri) f_ext.col(a) += f;
      }
}

// Adds the 3x3 block ∂r_a/∂x_b to K, mapping carried nodes through dx/dθ = n × (x − c). Called
// for every ordered node pair (a, b) of a contribution; only entries with row <= column are kept,
// so each symmetric pair is stored once.
void Assembler::add_block(int a, int b, const Eigen::Matrix3d& block, const Eigen::Matrix3Xd& x,
                          double* values) const {
  const UpperMatrix& K = pattern_;
  const bool ca = carried_[a], cb = carried_[b];
  if (!ca && !cb) {
    const int i0 = equation_[3 * a];
    // Fast path: the three dofs of a are free, so their rows are consecutive in every column.
    const bool a_free = i0 >= 0 && equation_[3 * a + 1] == i0 + 1 && equation_[3 * a + 2] == i0 + 2;
    for (int s = 0; s < 3; ++s) {
      const int j = equation_[3 * b + s];
      if (j < 0) continue;
      if (a_free && i0 + 2 <= j) {
        const int p = K.find(i0, j);
        values[p] += block(0, s);
        values[p + 1] += block(1, s);
        values[p + 2] += block(2, s);
        continue;
      }
      for (int r = 0; r < 3; ++r) {
        const int i = equation_[3 * a + r];
        if (i < 0 || i > j) continue;
        values[K.find(i, j)] += block(r, s);
      }
    }
  } else if (!ca && cb) {
    const Eigen::Vector3d tb = axis_n_.cross(x.col(b) - axis_c_);
    const Eigen::Vector3d v = block * tb;
    for (int r = 0; r < 3; ++r) {
      const int i = equation_[3 * a + r];
      if (i < 0) continue;
      values[K.find(i, theta_equation_)] += v[r];
    }
  } else if (ca && cb) {
    const Eigen::Vector3d ta = axis_n_.cross(x.col(a) - axis_c_);
    const Eigen::Vector3d tb = axis_n_.cross(x.col(b) - axis_c_);
    values[K.find(theta_equation_, theta_equation_)] += ta.dot(block * tb);
  }
  // (carried a, free b) is the transpose of (free b, carried a), stored by that call.
}

bool Assembler::element_loop(const Eigen::Matrix3Xd& x, const LoadValues& loads,
                             Eigen::Matrix3Xd& f_int, UpperMatrix* K, const Eigen::Vector3d&,
                             const Eigen::Vector3d&, int* bad_element, int* bad_group) const {
  const Mesh& mesh = problem_.mesh;
  const int nn = mesh.num_nodes(), ne = mesh.num_tets();
  f_int.setZero(3, nn);
  *bad_element = -1;
  *bad_group = -1;

  // Pass 1: current tet volumes and their gradients, group volumes v_g.
  const int ng = static_cast<int>(group_volume_.size());
  std::vector<double> group_v(ng, 0.0);
  std::vector<std::array<Eigen::Vector3d, 4>> grad(ne);
  for (int e = 0; e < ne; ++e) {
    const auto& t = mesh.tets[e];
    Eigen::Vector3d xe[4];
    for (int i = 0; i < 4; ++i) xe[i] = x.col(t[i]);
    volume_gradient(xe, grad[e].data());
    const double v = (xe[1] - xe[0]).dot(grad[e][1]);   // = (a · (b×c)) / 6
    if (!(v > 0.0) && *bad_element < 0) *bad_element = e;
    for (int q = tet_group_ptr_[e]; q < tet_group_ptr_[e + 1]; ++q)
      group_v[tet_groups_[q]] += tet_group_weight_[q] * v;
  }
  if (*bad_element >= 0) return false;
  // Group pressures p_g = U'(J_g), J_g = v_g / V_g.
  std::vector<double> p(ng, 0.0), dp(ng, 0.0);
  for (int g = 0; g < ng; ++g) {
    if (group_volume_[g] <= 0.0) continue;   // a node in no tet
    const double J = group_v[g] / group_volume_[g];
    if (!(J > 0.0)) {
      *bad_group = g;
      return false;
    }
    const Volumetric u = volumetric(group_k_[g], J);
    p[g] = u.pressure;
    dp[g] = u.dpressure_dJ;
  }

  // Passes 2 and 3 for the tets [e0, e1) and groups [g0, g1), into f and (with a tangent) the
  // values of K's pattern.
  const bool tables = scatter_tables();
  auto accumulate = [&](int e0, int e1, int g0, int g1, Eigen::Matrix3Xd& f, double* values) {
    // Pass 2: deviatoric + fibre terms per element, and the volumetric force p̄_e ∇v_e with
    // p̄_e = Σ_{g∋e} w_ge p_g (the derivative of Σ_g V_g U(v_g/V_g)).
    Eigen::Matrix<double, 12, 12> Ke;
    for (int e = e0; e < e1; ++e) {
      const auto& t = mesh.tets[e];
      const auto& dN = dN_[e];
      Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
      for (int i = 0; i < 4; ++i) F += x.col(t[i]) * dN.row(i);
      const Eigen::Matrix3d C = F.transpose() * F;
      const int s = tet_setup_[e];
      const RegionSetup& region = problem_.regions[s];
      const int region_index = mesh.tet_region[e];
      const FibreLoad load = region_index < static_cast<int>(loads.fibre.size())
                                 ? loads.fibre[region_index]
                                 : FibreLoad{};
      StressTangent st;   // a residual needs the stress alone
      if (values)
        st = deviatoric_stress_tangent(region.material, C, fibre_[e], load);
      else
        st.S = deviatoric_stress(region.material, C, fibre_[e], load);
      const double V = volume_[e];
      double pbar = 0.0;
      for (int q = tet_group_ptr_[e]; q < tet_group_ptr_[e + 1]; ++q)
        pbar += tet_group_weight_[q] * p[tet_groups_[q]];
      for (int i = 0; i < 4; ++i)
        f.col(t[i]) += V * F * (st.S * dN.row(i).transpose()) + pbar * grad[e][i];
      if (!values) continue;

      // Material + geometric stiffness: K_ij = V [(∇N_i·S∇N_j) I + B_iᵀ ℂ B_j], B the Green-strain
      // operator in Voigt order (11, 22, 33, 12, 23, 13) with engineering shears.
      Eigen::Matrix<double, 6, 12> B;
      for (int i = 0; i < 4; ++i) {
        const double d1 = dN(i, 0), d2 = dN(i, 1), d3 = dN(i, 2);
        for (int k = 0; k < 3; ++k) {
          B(0, 3 * i + k) = d1 * F(k, 0);
          B(1, 3 * i + k) = d2 * F(k, 1);
          B(2, 3 * i + k) = d3 * F(k, 2);
          B(3, 3 * i + k) = d2 * F(k, 0) + d1 * F(k, 1);
          B(4, 3 * i + k) = d3 * F(k, 1) + d2 * F(k, 2);
          B(5, 3 * i + k) = d3 * F(k, 0) + d1 * F(k, 2);
        }
      }
      Ke.noalias() = V * (B.transpose() * st.tangent * B);
      const Eigen::Matrix<double, 4, 4> G = V * dN * st.S * dN.transpose();
      for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) Ke.block<3, 3>(3 * i, 3 * j).diagonal().array() += G(i, j);
      // Volumetric: p̄_e times the Hessian of v_e (the rank-one group part is added below).
      Eigen::Vector3d xe[4];
      for (int i = 0; i < 4; ++i) xe[i] = x.col(t[i]);
      volume_hessian(xe, pbar, Ke);
      if (tables && !tet_carried_[e]) {
        const double* ke = Ke.data();
        for (std::size_t q = tet_scatter_ptr_[e]; q < tet_scatter_ptr_[e + 1]; ++q)
          values[tet_scatter_[q][1]] += ke[tet_scatter_[q][0]];
        continue;
      }
      for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) add_block(t[i], t[j], Ke.block<3, 3>(3 * i, 3 * j), x, values);
    }
    if (!values) return;

    // Pass 3: Σ_g (U''(J_g)/V_g) d_g d_gᵀ with d_g = ∂v_g/∂x = Σ_{e∈g} w_ge ∇v_e, over the
    // group's nodes as listed when the pattern was built.
    std::vector<int> local(nn, -1);
    std::vector<Eigen::Vector3d> d;
    for (int g = g0; g < g1; ++g) {
      if (group_volume_[g] <= 0.0) continue;
      const int* nodes = group_nodes_.data() + group_node_ptr_[g];
      const int count = group_node_ptr_[g + 1] - group_node_ptr_[g];
      for (int i = 0; i < count; ++i) local[nodes[i]] = i;
      d.assign(count, Eigen::Vector3d::Zero());
      for (int q = group_tet_ptr_[g]; q < group_tet_ptr_[g + 1]; ++q) {
        const int e = group_tets_[q];
        for (int i = 0; i < 4; ++i) d[local[mesh.tets[e][i]]] += group_tet_weight_[q] * grad[e][i];
      }
      const double w = dp[g] / group_volume_[g];
      if (tables && group_scatter_ptr_[g + 1] > group_scatter_ptr_[g]) {
        for (std::size_t q = group_scatter_ptr_[g]; q < group_scatter_ptr_[g + 1]; ++q) {
          const std::array<int, 11>& pair = group_pairs_[q];
          const Eigen::Matrix3d block = w * d[pair[0]] * d[pair[1]].transpose();
          for (int k = 0; k < 9; ++k)
            if (pair[2 + k] >= 0) values[pair[2 + k]] += block.data()[k];
        }
        continue;
      }
      for (int i = 0; i < count; ++i)
        for (int j = 0; j < count; ++j)
          add_block(nodes[i], nodes[j], w * d[i] * d[j].transpose(), x, values);
    }
  };

  // Thread t takes the t-th slice of the tets and of the groups into its own copy of f_int and
  // of K's values; the copies are added in thread order, so a thread count gives one result.
  const int threads = std::max(1, std::min(threads_, ne / kMinTetsPerThread));
  double* values = K ? K->values.data() : nullptr;
  if (threads == 1) {
    accumulate(0, ne, 0, ng, f_int, values);
    return true;
  }
  std::vector<Eigen::Matrix3Xd> f(threads - 1, Eigen::Matrix3Xd::Zero(3, nn));
  std::vector<std::vector<double>> v(threads - 1);
  std::vector<std::exception_ptr> failure(threads);
  auto run = [&](int t) {
    try {
      if (K && t > 0) v[t - 1].assign(K->values.size(), 0.0);
      accumulate(static_cast<int>(static_cast<long>(ne) * t / threads),
                 static_cast<int>(static_cast<long>(ne) * (t + 1) / threads),
                 static_cast<int>(static_cast<long>(ng) * t / threads),
                 static_cast<int>(static_cast<long>(ng) * (t + 1) / threads),
                 t == 0 ? f_int : f[t - 1], t == 0 ? values : (K ? v[t - 1].data() : nullptr));
    } catch (...) {
      failure[t] = std::current_exception();
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(run, t);
  run(0);
  for (std::thread& worker : pool) worker.join();
  for (const std::exception_ptr& e : failure)
    if (e) std::rethrow_exception(e);
  for (int t = 1; t < threads; ++t) {
    f_int += f[t - 1];
    if (!K) continue;
    const std::vector<double>& add = v[t - 1];
    for (std::size_t q = 0; q < add.size(); ++q) K->values[q] += add[q];
  }
  return true;
}

bool Assembler::residual(const Eigen::VectorXd& z, const LoadValues& loads, Eigen::VectorXd& R,
                         ResidualDetails* details) const {
  const Mesh& mesh = problem_.mesh;
  Eigen::Matrix3Xd x, f_int, f_ext;
  positions(z, loads, x);
  int bad_e, bad_g;
  R.setZero(num_equations_);
  const bool ok = element_loop(x, loads, f_int, nullptr, axis_n_, axis_c_, &bad_e, &bad_g);
  if (details) {
    details->min_J_element = bad_e;
    details->min_J_group = bad_g;
  }
  if (!ok) return false;
  external_forces(loads, f_ext);
  Eigen::Matrix3Xd r = f_int - f_ext;
  std::vector<NodeInteraction> interactions;
  if (!problem_.contacts.empty() || !problem_.springs.empty())
    node_interactions(problem_, x, theta(z), false, carried_, interactions);
  const double interaction_moment = add_contact_forces(interactions, surface_terms(x), r);
  for (int a = 0; a < mesh.num_nodes(); ++a)
    for (int c = 0; c < 3; ++c) {
      const int q = equation_[3 * a + c];
      if (q >= 0) R[q] = r(c, a);
    }
  double reaction = interaction_moment;
  if (theta_equation_ >= 0) {
    const RigidHinge& h = *problem_.hinge;
    for (int a = 0; a < mesh.num_nodes(); ++a)
      if (carried_[a]) reaction += axis_n_.cross(x.col(a) - axis_c_).dot(r.col(a));
    // The following nodes' residuals load θ as well; they vanish at equilibrium, so the reaction
    // reported stays that of the carried nodes (within the tolerance it does not sum hundreds of
    // small nodal residuals times their arms).
    double following_moment = 0.0;
    for (int a : following_) {
      const int i0 = equation_[3 * a];
      R.segment<3>(i0) = follow_rotation(a, theta(z)).transpose() * r.col(a);
      following_moment += follow_weight_[a] * axis_n_.cross(x.col(a) - axis_c_).dot(r.col(a));
    }
    if (h.mass > 0.0) {
      const Eigen::Vector3d xg =
          axis_c_ + rotation(axis_n_, theta(z)) * (h.centre_of_mass - axis_c_);
      reaction -= axis_n_.cross(xg - axis_c_).dot(h.mass * loads.gravity);
    }
    R[theta_equation_] = loads.hinge_mode == HingeMode::moment
                             ? reaction + following_moment + stop_moment(theta(z)) - loads.hinge_moment
                             : 0.0;
  }
  if (details) {
    details->nodal_residual = r;
    details->hinge_reaction = reaction;
    double fmax = f_ext.size() ? f_ext.cwiseAbs().maxCoeff() : 0.0;
    if (theta_equation_ >= 0 && loads.hinge_mode == HingeMode::moment)
      fmax = std::max(fmax, std::abs(loads.hinge_moment));
    details->external_force_norm = fmax;
  }
  return true;
}

std::vector<SurfaceContactTerm> Assembler::surface_terms(const Eigen::Matrix3Xd& x) const {
  std::vector<SurfaceContactTerm> terms;
  for (const SurfaceContactSearch& search : surface_contacts_) search.active_terms(x, terms);
  return terms;
}

double Assembler::stop_moment(double theta) const {
  if (!problem_.hinge) return 0.0;
  const RigidHinge& h = *problem_.hinge;
  if (theta > h.angle_max) return h.stop_stiffness * (theta - h.angle_max);
  if (theta < h.angle_min) return h.stop_stiffness * (theta - h.angle_min);
  return 0.0;
}

double Assembler::stop_stiffness(double theta) const {
  if (!problem_.hinge) return 0.0;
  const RigidHinge& h = *problem_.hinge;
  return theta > h.angle_max || theta < h.angle_min ? h.stop_stiffness : 0.0;
}

bool Assembler::tangent(const Eigen::VectorXd& z, const LoadValues& loads, UpperMatrix& K) const {
  const Mesh& mesh = problem_.mesh;
  Eigen::Matrix3Xd x, f_int, f_ext;
  positions(z, loads, x);
  std::fill(K.values.begin(), K.values.end(), 0.0);
  int bad_e, bad_g;
  if (!element_loop(x, loads, f_int, &K, axis_n_, axis_c_, &bad_e, &bad_g)) return false;
  std::vector<NodeInteraction> interactions;
  if (!problem_.contacts.empty() || !problem_.springs.empty()) {
    node_interactions(problem_, x, theta(z), true, carried_, interactions);
    for (const NodeInteraction& t : interactions) {
      add_block(t.node, t.node, t.dxdx, x, K.values.data());
      if (theta_equation_ < 0) continue;
      for (int c = 0; c < 3; ++c) {
        const int i = equation_[3 * t.node + c];
        // Terms of fixed bodies have dxdθ = 0 and are not in the θ column of the pattern.
        const int p = i >= 0 ? K.find(i, theta_equation_) : -1;
        if (p >= 0) K.values[p] += t.dxdtheta[c];
      }
      K.values[K.find(theta_equation_, theta_equation_)] += t.dthetadtheta;
    }
  }
  // Deformable-body contact (surface_contact.hpp): f' G Gᵀ + f ∂G/∂X, or the slave-node
  // approximation c_a c_b [f' m mᵀ + (f/d)(P − m mᵀ)], c = (1, −ξ_1, −ξ_2, −ξ_3).
  const std::vector<SurfaceContactTerm> surface = surface_terms(x);
  for (const SurfaceContactTerm& t : surface) {
    const std::array<int, 4> nodes{t.node, t.face[0], t.face[1], t.face[2]};
    if (t.exact_tangent) {
      const Eigen::Matrix<double, 12, 12> k = surface_contact_tangent(t, x);
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) add_block(nodes[a], nodes[b], k.block<3, 3>(3 * a, 3 * b), x, K.values.data());
      continue;
    }
    const std::array<double, 4> c{1.0, -t.xi[0], -t.xi[1], -t.xi[2]};
    const Eigen::Matrix3d mm = t.outward * t.outward.transpose();
    const Eigen::Matrix3d kP = t.force_rate * mm + t.force / t.depth * (t.projector - mm);
    for (int a = 0; a < 4; ++a)
      for (int b = 0; b < 4; ++b) add_block(nodes[a], nodes[b], c[a] * c[b] * kP, x, K.values.data());
  }
  // f_int − f_ext, on which the second derivatives of the carried and following positions act
  // (an angle-mode hinge without following nodes decouples θ and needs none).
  Eigen::Matrix3Xd r;
  if (!following_.empty() || (theta_equation_ >= 0 && loads.hinge_mode == HingeMode::moment)) {
    external_forces(loads, f_ext);
    r = f_int - f_ext;
  }
  if (!following_.empty()) {
    Eigen::Matrix3Xd r_all = r;   // the following nodes' residual includes their contact forces
    add_contact_forces(interactions, surface, r_all);
    to_following_frames(z, x, r_all, loads.hinge_mode == HingeMode::moment, K);
  }
  if (theta_equation_ >= 0) {
    const int tt = K.find(theta_equation_, theta_equation_);
    if (loads.hinge_mode == HingeMode::angle) {
      // θ prescribed: its equation is θ − θ* = 0 (already satisfied), decoupled. The diagonal is
      // scaled like the other diagonals so the factorization stays well conditioned.
      double diag = 0.0;
      int count = 0;
      for (int j = 0; j < K.n; ++j)
        if (j != theta_equation_) {
          diag += std::abs(K.values[K.col_ptr[j + 1] - 1]);
          ++count;
        }
      for (int p = K.col_ptr[theta_equation_]; p < K.col_ptr[theta_equation_ + 1]; ++p)
        K.values[p] = 0.0;
      K.values[tt] = count ? diag / count : 1.0;
    } else {
      // Second derivative of the carried positions: d²x/dθ² = n × (n × (x − c)).
      double extra = 0.0;
      for (int a = 0; a < mesh.num_nodes(); ++a)
        if (carried_[a]) extra += axis_n_.cross(axis_n_.cross(x.col(a) - axis_c_)).dot(r.col(a));
      const RigidHinge& h = *problem_.hinge;
      if (h.mass > 0.0) {
        const Eigen::Vector3d xg =
            axis_c_ + rotation(axis_n_, theta(z)) * (h.centre_of_mass - axis_c_);
        extra -= axis_n_.cross(axis_n_.cross(xg - axis_c_)).dot(h.mass * loads.gravity);
      }
      K.values[tt] += extra + stop_stiffness(theta(z));
    }
  }
  return true;
}

}  // namespace prestretch::fe
