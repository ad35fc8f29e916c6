#pragma once
// Quasi-static load-stepping solver: each step ramps its targets linearly in adaptive increments;
// each increment is solved by SUNDIALS KINSOL (Newton, Jacobian every iteration, full steps with
// a line-search retry, then pseudo-transient continuation) with a CHOLMOD supernodal Cholesky
// linear solver (shifted Cholesky + MINRES when the tangent is not positive definite,
// cholmod_solver.hpp).
#include <Eigen/Dense>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fe_backend/fe/problem.hpp"

namespace prestretch::fe {

// The configuration reached so far: continuing solve() from a State continues the load history.
struct State {
  Eigen::Matrix3Xd displacement;   // per node, mm (empty: start from the reference configuration)
  double hinge_angle = 0.0;        // θ, rad
  double hinge_moment = 0.0;       // moment applied (moment mode) or reaction (angle mode), N·mm
  LoadValues loads;                // values at the end of the last converged increment
  bool initialized = false;
};

struct SolverOptions {
  // Newton (KINSOL) stopping tests, per increment. Converged when
  // ||R||_inf <= max(residual_tolerance * R_ref, absolute_residual_tolerance), with R_ref the
  // largest of ||R||_inf at the start of the increment and ||f_ext||_inf (N). A prescribed jump
  // (angle mode, displacement_scale) inflates R_ref with the forces of the jump before the
  // neighbouring nodes follow; with stiff elements next to the moved nodes the relative test can
  // then accept a state far from equilibrium. Set residual_tolerance = 0 for the absolute test
  // alone where the force scale is known (the arm does).
  double residual_tolerance = 1e-8;
  double absolute_residual_tolerance = 1e-10;   // N
  // Lever arm (mm) at which the hinge's moment equation (N·mm) enters these tests and every other
  // ‖R‖∞ of the solver: its residual counts as |R_θ| / moment_lever N. At 1 a moment residual of
  // 0.02 N·mm weighs as much as a nodal force of 0.02 N, which on a forearm is the force of 0.1
  // mN at 200 mm from the axis, so Newton iterates on the moment alone once the forces have
  // converged. The Newton steps themselves do not depend on it (only KINSOL's line search,
  // which weighs the residual the same way).
  double moment_lever = 1.0;
  double step_tolerance = 1e-12;                // scaled Newton step (relative to model size)
  int max_newton_iterations = 25;
  // KINSOL globalization: full Newton steps (KIN_NONE) or backtracking line search on ||F||
  // (KIN_LINESEARCH). Nearly incompressible tissue (k/μ ≈ 470) makes the residual after a linear
  // step larger than before it (second-order volumetric error k ε² against μ ε), so the residual
  // line search backtracks needlessly and crawls (13 iterations against 5 for full Newton on the
  // test bar, see docs/fe.md). Full Newton is the default; a failed increment is retried once with
  // the other strategy before it is cut back.
  bool line_search = false;
  bool retry_other_strategy = true;
  // Energy line search on the Newton steps, not the pseudo-transient ones (tolerance η; 0: off;
  // before KINSOL's own backtracking where that is on): where the energy's slope
  // along a step, g(α) = R(z + α p)·p, is at its end above η |g(0)|, i.e. the step went far past
  // the minimum along its line, the step is scaled to the root of g (Crisfield 1991, §9.3;
  // FEBio's default line search does the same). It is not the residual line search above: the
  // volumetric error that raises ‖R‖ after a good step leaves g(1) near 0. Its target is a slack
  // muscle between taut tendons, whose sideways stiffness is a fraction of a N/mm: a residual of
  // 0.1 N there is a Newton step of 1 mm, and the tendons' stiffening pushes it back by as much
  // in the next (docs/fe.md §4). The residual at the end of the step is the one Newton goes on
  // from, so a step that needs no scaling costs nothing more; one that does, one to four more
  // residual evaluations.
  double energy_line_search = 0.0;
  // Where the first attempt started from the secant prediction and failed, try the same strategy
  // once more from the last equilibrium before the other one. Where the response stiffens along
  // the step the secant overshoots: at the isometric spindle's second activation increment it
  // puts the tendons far up their exponential limb (docs/fe.md §8).
  bool retry_from_last_equilibrium = true;
  // With that retry, the attempt from the secant gets at most this many iterations (0:
  // max_newton_iterations). At 233k tets that increment's full Newton from the secant ran all of
  // its 25 iterations without converging, finding a new smallest residual often enough for the
  // stagnation test not to stop it; from the last equilibrium it then took 6.
  int secant_attempt_iterations = 10;
  // Predict each increment by linear extrapolation of the last two converged increments of the
  // step (the secant predictor), instead of starting from the last converged configuration.
  bool extrapolate = true;
  // From the third increment of a step that changes no activation, also try the parabola through
  // the last three equilibria and start from whichever of the two predictions has the smaller
  // residual. Off by default: on the coarse arm it cuts LS-3's iterations by 30 %, but the
  // activation steps that follow start from a slightly different equilibrium and their
  // iteration counts change by factors of up to 2 either way (docs/arm.md, "Known problems").
  bool quadratic_extrapolation = false;
  // Predict the first increment of each step (where there is no secant yet) from the tangent at
  // the last equilibrium: K Δz = −(∂R/∂s) Δs, with prescribed displacements and a prescribed
  // hinge angle moved and θ otherwise held (tangent_prediction in solver.cpp). Without it the
  // increment starts from the jump of the prescribed nodes alone, with the neighbouring elements
  // sheared. It costs one tangent and one factorization, counted as a Newton iteration. Steps
  // that change an activation are left out: the prediction holds the geometry's far ends, so an
  // activating muscle would contract isometrically, onto the descending limb where the law
  // loses stability along the fibres (docs/fe.md §8), and Newton then fails more often (the
  // coarse arm's LS-6: 186 → 644 iterations with it, docs/arm.md).
  bool tangent_predictor = true;
  // Give up on a Newton solve after this many iterations without a new smallest residual (0:
  // never), instead of spending all max_newton_iterations on a diverging or cycling iterate.
  int stagnation_iterations = 6;
  // A Newton or pseudo-transient solve that fails (stagnation, divergence, its budget) after it
  // has passed within this many times the tolerance ends at its best iterate, converged (0:
  // off). On the coarse arm Newton reaches 1.05–1.13 times the tolerance in the hinge's moment
  // equation, where the forearm's stiffness is a few N·mm per degree, then leaps off it; the line
  // search and the continuation that followed spent 20–30 iterations on the last 5–13 % of the
  // tolerance (docs/arm.md "Accepted at the stall"). Counted as StepSummary::stall_accepted.
  double stall_acceptance = 0.0;
  // Chord steps: where a Newton step has cut ‖R‖∞ tenfold or more to at most this many times the
  // tolerance, and the tangent it used was factored positive definite, the next step solves with
  // that tangent and factor again instead of assembling and factoring a new one (0: off). Near
  // the end of an increment the last step is small, so the stale tangent costs little accuracy
  // and saves a tangent assembly and a factorization. Counted in StepSummary::chord_steps.
  double chord_below = 0.0;
  // Give up on a Newton solve whose residual has been above this many times its starting value in
  // two iterations in a row (0: never). A full step of nearly incompressible tissue may raise
  // ‖R‖ once (see line_search); two raised far above the start mean the iterate has left the
  // basin, and the stagnation test would take four iterations more to say so.
  double divergence_factor = 100.0;
  // Pseudo-transient continuation (Kelley & Keyes 1998) for an increment that Newton could not
  // solve, before it is cut back: steps (K + δ diag|K|) Δz = −R with δ = δ0 ‖R‖/‖R_0‖
  // (switched evolution relaxation, Mulder & van Leer 1985), raised by decades where K + δ diag|K|
  // is not positive definite. Far from equilibrium this is a damped (viscous) iteration that
  // cannot be drawn to an unstable equilibrium; as ‖R‖ falls δ vanishes and the last steps are
  // Newton steps. It passes the limit points that load control cannot: the fibre law loses
  // stability on the descending active limb (docs/fe.md §8), where parts of a muscle snap to a
  // longer fibre stretch.
  bool pseudo_transient = true;
  double pseudo_transient_shift = 1e-3;     // δ0
  int pseudo_transient_iterations = 80;
  // δ is multiplied by this once per iteration as well (1: off). Where an increment starts close
  // to equilibrium, ‖R‖/‖R_0‖ stays near 1 and the damped iteration converges linearly.
  double pseudo_transient_decay = 1.0;
  // Give up on a pseudo-transient solve that has lowered ||R|| in each of this many iterations in
  // a row, but at a rate that would need more iterations than it has left (0: never). Where the
  // tangent stays indefinite the shift cannot shrink and the damped iteration converges
  // linearly, by a few per cent per iteration; cutting the increment back is then cheaper than
  // spending the rest of pseudo_transient_iterations (crawling(), docs/fe.md §4).
  int crawl_window = 10;
  // After an increment that needed it, the step's later increments try it first. Off by default:
  // on the coarse arm it made one design point slower (112.6 s against 100.8 s, docs/fe.md §4).
  bool pseudo_transient_sticky = false;
  // Inexact Newton steps where a tangent is solved by MINRES (a shifted or reused factor,
  // docs/fe.md §3): the linear residual asked for falls with the Newton residual (Eisenstat &
  // Walker 1996) from this fraction of ‖R‖ at the first iteration of an increment, instead of
  // 1e-10 ‖R‖ every time (0: that). Factored positive definite tangents are solved exactly.
  double forcing_max = 1e-2;
  // After an indefinite tangent, factor this many more shifted without a plain attempt first
  // (CholmodOptions::shifted_after_indefinite).
  int shifted_after_indefinite = 0;
  // Factor indefinite tangents in one pass with their non-positive pivots replaced, and solve
  // them by MINRES with that factor (CholmodOptions::regularize_pivots).
  bool regularize_pivots = false;
  int max_regularized_pivots = 16;
  // Solve a Newton tangent by MINRES preconditioned with the previous tangent's factor while that
  // converges in a few iterations, instead of factoring every tangent (CholmodOptions).
  bool reuse_factorization = false;
  // Trust region on the hinge angle (rad; 0: off): a Newton step that would turn the hinge by
  // more is replaced by the step of the other unknowns for a turn of exactly this much
  // (solve_with_bounded_entry, one more back-substitution). A forearm held by soft muscle has a
  // condensed stiffness of a few N·mm/deg against a gravity moment of thousands of N·mm, so the
  // full Newton step on θ overshoots by tens of degrees and inverts elements. Newton attempts
  // only; the pseudo-transient steps are damped already.
  double max_hinge_step = 0.0;
  // Threads assembling residual and tangent (Assembler::set_threads; 0: one per core). The
  // results of different counts differ by rounding only.
  int assembly_threads = 0;
  // Scatter the tangent through tables built with the pattern (Assembler::set_scatter_tables);
  // off, every entry is searched in its column. The same tangent bit for bit either way.
  bool scatter_tables = true;
  // Turn budget per increment of a moment-mode step (rad; 0: off): after a converged increment
  // that turned the hinge by Δθ, the next one is at most budget/|Δθ| times as long (the first
  // increment of a solve has no such estimate and keeps its size). On the coarse arm an LS-3
  // increment that turns the forearm by several degrees lands after its first Newton step
  // with the hinge within 0.1° of its equilibrium but ~1,500 N·mm out of balance, the largest
  // nodal residuals in brachioradialis' distal tendon, the muscle with the longest lever; the
  // increments then cycle or need the pseudo-transient continuation (docs/arm.md).
  double max_turn_per_increment = 0.0;
  // Adaptive increments, as fractions of a step.
  double min_increment = 1e-4;
  double max_increment = 1.0;
  double growth_factor = 1.5;       // after an increment converging in <= fast_iterations
  int fast_iterations = 4;
  double cutback_factor = 0.5;      // after a failed increment
  bool verbose = false;             // one line per increment on stderr
  // Called after every converged increment and after every converged step (for output).
  std::function<void(const State&, int step, int increment)> after_increment;
  std::function<void(const State&, int step)> after_step;
};

struct IncrementRecord {
  double load_fraction = 0.0;          // end of the increment, in (0, 1]
  bool converged = false;
  int newton_iterations = 0;
  // ||R||_inf (N; the moment over moment_lever) at the start of each Newton iteration + final
  std::vector<double> residual_norms;
  std::string message;                 // why it failed, or which attempt solved it
  bool stall_accepted = false;         // ended at its best iterate (SolverOptions::stall_acceptance)
};

struct StepSummary {
  std::string name;
  bool converged = false;
  int increments = 0;                  // converged increments
  int failed_increments = 0;           // cut back
  int newton_iterations = 0;
  int factorizations = 0;
  int fallback_factorizations = 0;     // tangent not positive definite (shifted Cholesky)
  int reused_factors = 0;              // tangents solved by MINRES with an older factor
  long minres_iterations = 0;          // MINRES iterations those indefinite tangents took
  int pseudo_transient_increments = 0; // increments solved by pseudo-transient continuation
  int damped_steps = 0;                // stalled MINRES solves replaced by the shifted step
  int limited_hinge_steps = 0;         // Newton steps held to max_hinge_step
  int energy_searched_steps = 0;       // Newton steps scaled by the energy line search
  int stall_accepted = 0;              // increments ended at their best iterate (stall_acceptance)
  int chord_steps = 0;                 // Newton steps taken with the tangent before (chord_below)
  double wall_seconds = 0.0;
  double assembly_seconds = 0.0, factorization_seconds = 0.0, solve_seconds = 0.0;
  double max_displacement = 0.0;       // mm, over all nodes at the end of the step
  std::map<std::string, Eigen::Vector3d> reaction_force;   // N, per Dirichlet node set
  double hinge_angle = 0.0;            // rad
  double hinge_moment = 0.0;           // N·mm (applied or reaction)
  std::vector<IncrementRecord> history;
  std::string message;                 // failure report (step, increment, residuals)
  nlohmann::json to_json() const;
};

struct SolveSummary {
  bool converged = false;
  std::vector<StepSummary> steps;
  int num_nodes = 0, num_tets = 0, num_equations = 0;
  long matrix_nonzeros = 0;            // stored (upper triangle)
  long factor_nonzeros = 0;            // nnz(L) of the Cholesky factor (0: never factorized)
  double wall_seconds = 0.0;
  std::string message;
  std::string report() const;          // human-readable table
  nlohmann::json to_json() const;
};

// Solves the load steps of `problem` in order, starting from *state (reference configuration when
// state is null or not initialized) and leaving the last converged configuration in *state.
// Never throws for non-convergence (reported in the summary); throws std::invalid_argument for an
// invalid problem.
SolveSummary solve(const Problem& problem, const SolverOptions& options, State* state = nullptr);

// The crawl test of SolverOptions::crawl_window. `norms` holds ||R|| at the start of each
// iteration so far (the last one is the current residual): true when each of the last `window`
// iterations lowered it and the geometric rate over them, r = (‖R_k‖/‖R_{k−window}‖)^(1/window),
// needs more than `iteration_budget − k` further iterations to reach `target`, and r is above
// kCrawlRate. Where the window qualifies, *rate_out and *needed_out (when given) receive r and
// that projected count.
//
// A residual that falls faster than kCrawlRate per iteration is not crawling, whatever the
// projection says: pseudo-transient steps that fast are nearly Newton steps and speed up as the
// shift decays, so a linear projection is pessimistic. (The 205k-tet spindle's increment to α = 1
// had an attempt stopped at r = 0.38, 22 iterations short of its budget's end; the crawls this
// test is for fall by 0.95–0.97, docs/arm.md.)
constexpr double kCrawlRate = 0.8;
// The divergence test of a Newton solve (SolverOptions::divergence_factor): true when the last
// two of `norms` (‖R‖ at the start of each iteration, the first where the solve began) are both
// above factor × the first, after at least one step (0: never).
bool diverging(const std::vector<double>& norms, double factor);
bool crawling(const std::vector<double>& norms, int window, double target, int iteration_budget,
              double* rate_out = nullptr, double* needed_out = nullptr);

}  // namespace prestretch::fe
