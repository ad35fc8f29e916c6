#pragma once
// Residual and tangent of the Tet4 model with averaged volumes: the isochoric and fibre terms per
// element from F, the volumetric energy Σ_g V_g U(v_g / V_g) on volume groups g, each a weighted
// sum of tet volumes v_g = Σ_{e∈g} w_ge v_e. Nodal averaging (Bonet & Burton 1998, LS-DYNA
// ELFORM 13) has a group per node, its tets with weight 1/4; patch averaging a group per patch of
// face-connected tets (fe::volume_patches), weight 1 (Problem::volume_averaging). The total
// potential
//   Π(x) = Σ_e V_e W_dev(F_e) + Σ_g V_g U_g(v_g/V_g) − f_ext · x − M θ − m g · x_G(θ)
// has gradient R (the residual, f_int − f_ext) and Hessian K (the tangent, symmetric; the
// volumetric term couples all nodes of a group: the 2-ring of a node with nodal averaging, the
// nodes of the patches around it with patch averaging).
//
// Unknowns: the free displacement components (Dirichlet components are eliminated) and, with a
// rigid hinge, θ as the last unknown. Carried nodes follow x = c + R(θ)(X − c), so their force
// enters the θ equation through dx/dθ = n × (x − c) and the tangent through the chain rule,
// including d²x/dθ² = n × (n × (x − c)). With following frames (RigidHinge::follow_length) a
// free node a near the carried ones has unknowns v_a in a frame turned by w_a θ,
// x_a = c + R(w_a θ)(X_a − c + v_a): the residual is R_a = R(w_a θ)ᵀ r_a plus g_a · r_a in the θ
// equation (g_a = w_a n × (x_a − c)), and the tangent Jᵀ K J plus the second derivatives of x_a
// against r_a (J = ∂x/∂z).
#include <Eigen/Dense>
#include <array>
#include <string>
#include <vector>

#include "fe_backend/fe/problem.hpp"
#include "fe_backend/fe/surface_contact.hpp"

namespace prestretch::fe {

// Upper triangle of a symmetric sparse matrix in compressed columns (rows sorted, i <= j), the
// layout CHOLMOD takes with stype = 1. The pattern is built once; values are refilled.
struct UpperMatrix {
  int n = 0;
  std::vector<int> col_ptr, row_idx;
  std::vector<double> values;
  long nonzeros() const { return static_cast<long>(row_idx.size()); }
  int find(int i, int j) const;               // index of (i, j), i <= j; -1 if not in pattern
  Eigen::MatrixXd dense() const;              // full symmetric matrix, for tests
  void multiply(const double* x, double* y) const;   // y = A x (both triangles)
};

// Extra results of a residual evaluation.
struct ResidualDetails {
  Eigen::Matrix3Xd nodal_residual;   // f_int − f_ext per node (N): the reaction at fixed nodes
  double hinge_reaction = 0.0;       // moment the hinge must supply (N·mm): Σ t_a·r_a − t_G·m g
  double external_force_norm = 0.0;  // ||f_ext||_inf over all dofs (N)
  int min_J_element = -1;            // first element with det F <= 0 (failure), else -1
  int min_J_group = -1;              // first volume group (node or patch) with v_g <= 0, else -1
};

class Assembler {
 public:
  // Validates the problem and builds the pattern, including the surface-contact candidates found
  // at the reference positions plus `start_displacement` (where the solve starts) if given.
  explicit Assembler(const Problem& problem, const Eigen::Matrix3Xd* start_displacement = nullptr);

  // Threads that assemble residual and tangent (each takes a slice of the tets and an own copy of
  // the tangent's values); 0: one per core this process may run on. Default 1.
  void set_threads(int threads);
  int threads() const { return threads_; }
  // Where each entry of a tet's and a volume group's tangent goes in pattern().values, found once
  // when the pattern is built (about 0.6 KB per tet; not built above 512 MB), so that assembly
  // does not search the columns. Off (the tables freed): every entry is searched, as the tables'
  // reference.
  void set_scatter_tables(bool use);
  bool scatter_tables() const { return !tet_scatter_ptr_.empty(); }

  int num_equations() const { return num_equations_; }
  int theta_equation() const { return theta_equation_; }   // -1 without a hinge
  const UpperMatrix& pattern() const { return pattern_; }
  const Problem& problem() const { return problem_; }
  // Equation of dof 3 node + c: >= 0 free, -1 prescribed, -2 carried by the hinge.
  int equation(int node, int component) const { return equation_[3 * node + component]; }

  // Current positions of all nodes from the unknowns and the prescribed values of `loads`.
  void positions(const Eigen::VectorXd& z, const LoadValues& loads, Eigen::Matrix3Xd& x) const;
  // Unknowns from a displacement field and θ (the free components are copied).
  Eigen::VectorXd unknowns(const Eigen::Matrix3Xd& displacement, double theta) const;
  double theta(const Eigen::VectorXd& z) const;
  // Moment of the hinge's joint stops at θ (N·mm; 0 inside the range) and its derivative.
  double stop_moment(double theta) const;
  double stop_stiffness(double theta) const;

  // R(z). In angle mode the θ equation is satisfied by construction (θ = z[θ] is set by the
  // caller) and its residual is 0. Returns false when an element or a group volume is inverted.
  bool residual(const Eigen::VectorXd& z, const LoadValues& loads, Eigen::VectorXd& R,
                ResidualDetails* details = nullptr) const;
  // K(z) = ∂R/∂z into `K` (which must be a copy of pattern()). Returns false when inverted.
  bool tangent(const Eigen::VectorXd& z, const LoadValues& loads, UpperMatrix& K) const;

  // The following weight w of a node (0: not following; RigidHinge::follow_length).
  double follow_weight(int node) const { return follow_weight_.empty() ? 0.0 : follow_weight_[node]; }
  int following_nodes() const { return static_cast<int>(following_.size()); }

  // Fibre stretch etc. are evaluated by the output code with these per-tet data.
  const Eigen::Vector3d& tet_fibre(int e) const { return fibre_[e]; }
  const MaterialParameters& tet_material(int e) const;
  int tet_region_setup(int e) const { return tet_setup_[e]; }
  const Eigen::Matrix<double, 4, 3>& shape_gradients(int e) const { return dN_[e]; }
  double reference_volume(int e) const { return volume_[e]; }

 private:
  struct Kinematics;
  bool element_loop(const Eigen::Matrix3Xd& x, const LoadValues& loads, Eigen::Matrix3Xd& f_int,
                    UpperMatrix* K, const Eigen::Vector3d& n, const Eigen::Vector3d& c,
                    int* bad_element, int* bad_group) const;
  void external_forces(const LoadValues& loads, Eigen::Matrix3Xd& f_ext) const;
  // Adds ∂r_a/∂x_b into `values` laid out as pattern().
  void add_block(int a, int b, const Eigen::Matrix3d& block, const Eigen::Matrix3Xd& x,
                 double* values) const;

  const Problem& problem_;
  std::vector<int> equation_;          // per dof
  int num_equations_ = 0;
  int theta_equation_ = -1;
  std::vector<char> carried_;          // per node
  std::vector<int> tet_setup_;         // index into problem.regions
  std::vector<Eigen::Vector3d> fibre_; // per tet, unit
  std::vector<Eigen::Matrix<double, 4, 3>> dN_;   // reference shape gradients per tet
  std::vector<double> volume_;         // reference tet volumes
  // Volume groups (nodes or patches) in both directions, with the weights w_ge.
  std::vector<int> group_tet_ptr_, group_tets_;      // tets of each group
  std::vector<double> group_tet_weight_;
  std::vector<int> tet_group_ptr_, tet_groups_;      // groups of each tet
  std::vector<double> tet_group_weight_;
  std::vector<int> group_node_ptr_, group_nodes_;    // nodes of each group's tets, first seen first
  std::vector<double> group_volume_;   // V_g
  std::vector<double> group_k_;        // volume-weighted bulk modulus per group
  Eigen::Vector3d axis_n_ = Eigen::Vector3d::UnitZ(), axis_c_ = Eigen::Vector3d::Zero();
  std::vector<SurfaceContactSearch> surface_contacts_;   // one per Problem::surface_contacts
  UpperMatrix pattern_;
  int threads_ = 1;
  // Scatter tables (set_scatter_tables): per tet the stored entries of Ke, as (k, position) with
  // k = r + 12 c, Ke(r, c) in column-major order; per group the (i, j) node blocks with a stored
  // entry, as i, j and 9 positions (-1 where that entry is not stored). Only the upper triangle
  // is stored, so about half of each is left out; each stored entry gets the same additions in
  // the same order as through the columns' search. Tets and groups with a node carried by the
  // hinge map through θ and are searched (tet_carried_, an empty group range).
  void build_scatter_tables();
  std::vector<std::size_t> tet_scatter_ptr_;
  std::vector<std::array<int, 2>> tet_scatter_;   // (k, position)
  std::vector<char> tet_carried_;
  std::vector<std::size_t> group_scatter_ptr_;     // into group_pairs_
  std::vector<std::array<int, 11>> group_pairs_;   // i, j, then the 9 positions, (r, s) as r + 3 s

  // Active surface-contact terms at positions x (surface_contact.hpp).
  std::vector<SurfaceContactTerm> surface_terms(const Eigen::Matrix3Xd& x) const;

  // Following frames: the weights per node, the following nodes, and for the tangent's change
  // of variables the pattern positions of every node block that has a following node
  // (a <= b; -1 where an entry is not stored) and of each equation's entry in the θ column.
  void follow_weights();      // before the pattern: weights and following nodes
  void build_follow_blocks(); // after it: follow_blocks_, theta_position_
  void to_following_frames(const Eigen::VectorXd& z, const Eigen::Matrix3Xd& x, const Eigen::Matrix3Xd& r,
                           bool moment_mode, UpperMatrix& K) const;
  Eigen::Matrix3d follow_rotation(int node, double theta) const;
  std::vector<double> follow_weight_;
  std::vector<int> following_;
  struct FollowBlock {
    int a = -1, b = -1;
    std::array<int, 9> position{};   // column-major (r + 3 s); the lower half of a == b is -1
  };
  std::vector<FollowBlock> follow_blocks_;
  std::vector<int> theta_position_;   // per equation
};

// Rodrigues rotation R(θ) about the unit axis n.
Eigen::Matrix3d rotation(const Eigen::Vector3d& n, double theta);

}  // namespace prestretch::fe
