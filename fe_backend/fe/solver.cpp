#include "fe_backend/fe/solver.hpp"

#include <kinsol/kinsol.h>
#include <kinsol/kinsol_ls.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_linearsolver.h>
#include <sundials/sundials_matrix.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/cholmod_solver.hpp"

namespace prestretch::fe {

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Everything the KINSOL callbacks need for one increment.
struct NewtonContext {
  const Assembler* assembler = nullptr;
  LoadValues loads;
  UpperMatrix K;
  CholmodSolver* linear = nullptr;
  double assembly_seconds = 0.0, factorization_seconds = 0.0, solve_seconds = 0.0;
  int factorizations = 0, fallbacks = 0, reused_factors = 0;
  long minres_iterations = 0;           // Krylov iterations of shifted-preconditioned solves
  int damped_steps = 0;                 // stalled MINRES solves replaced by the shifted step
  std::vector<double> residual_norms;   // ||R||_inf at the start of each Newton iteration
  std::string error;                    // last problem reported by a callback or by KINSOL
  bool stopped = false;                 // the Jacobian callback stopped a solve that was not converging
  int stagnation_iterations = 0;        // 0: no stagnation test
  double divergence_factor = 0.0;       // 0: no divergence test (SolverOptions::divergence_factor)
  int crawl_window = 0;                 // 0: no crawl test (SolverOptions::crawl_window)
  int iteration_budget = 0;             // iterations this solve may take
  double target = 0.0;                  // ||R||_inf that counts as converged, N
  double forcing_max = 0.0;             // SolverOptions::forcing_max; 0: exact linear solves
  double pseudo_shift = 0.0;            // δ0 of a pseudo-transient solve; 0: Newton
  double pseudo_decay = 1.0;            // SolverOptions::pseudo_transient_decay
  int theta_equation = -1;              // the hinge angle's equation, -1 without a hinge
  double moment_lever = 1.0;            // mm (SolverOptions::moment_lever)
  double max_hinge_step = 0.0;          // rad, 0: off (SolverOptions::max_hinge_step)
  int limited_hinge_steps = 0;
  // Energy line search (SolverOptions::energy_line_search): the iterate the step starts from,
  // and the last residual evaluated by the search, which KINSOL's own evaluation at the same
  // point then takes instead of assembling it again.
  double energy_search_tolerance = 0.0;   // 0: off
  Eigen::VectorXd iterate;
  Eigen::VectorXd cached_z, cached_R;
  bool cached_valid = false;
  int searched_steps = 0;
  // Chord steps (SolverOptions::chord_below): whether the factor at hand is that of a positive
  // definite tangent, and whether this iteration reuses it.
  double chord_below = 0.0;
  bool factor_positive_definite = false;
  bool chord = false;
  int chord_steps = 0;
  // The state with the smallest ||R||_inf this solve evaluated (SolverOptions::stall_acceptance).
  bool keep_best = false;
  double best_norm = 0.0;
  Eigen::VectorXd best_iterate;
};

// True when the last `window` residual norms brought no new minimum below 0.9 × the best before.
bool stagnated(const std::vector<double>& norms, int window) {
  if (window <= 0 || static_cast<int>(norms.size()) <= window) return false;
  const auto split = norms.end() - window;
  const double best_before = *std::min_element(norms.begin(), split);
  const double best_since = *std::min_element(split, norms.end());
  return best_since > 0.9 * best_before;
}

// ‖R‖∞ with the hinge's moment equation (N·mm) counted as its force at SolverOptions::
// moment_lever (N), the norm of every stopping test.
double residual_norm(const NewtonContext& ctx, const double* R, long n) {
  double m = 0.0;
  for (long i = 0; i < n; ++i)
    m = std::max(m, i == ctx.theta_equation ? std::abs(R[i]) / ctx.moment_lever : std::abs(R[i]));
  return m;
}
double residual_norm(const NewtonContext& ctx, const Eigen::VectorXd& R) {
  return residual_norm(ctx, R.data(), R.size());
}

// Every state KINSOL evaluates is a candidate for SolverOptions::stall_acceptance.
void keep_if_best(NewtonContext& ctx, const Eigen::Ref<const Eigen::VectorXd>& z, const Eigen::VectorXd& R) {
  if (!ctx.keep_best) return;
  const double r = residual_norm(ctx, R);
  if (!(r < ctx.best_norm)) return;
  ctx.best_norm = r;
  ctx.best_iterate = z;
}

int system_function(N_Vector u, N_Vector f, void* user_data) {
  auto* ctx = static_cast<NewtonContext*>(user_data);
  const long n = N_VGetLength_Serial(u);
  const Eigen::Map<const Eigen::VectorXd> z(N_VGetArrayPointer_Serial(u), n);
  if (ctx->cached_valid && ctx->cached_z.size() == n &&
      std::equal(z.data(), z.data() + n, ctx->cached_z.data())) {
    Eigen::Map<Eigen::VectorXd>(N_VGetArrayPointer_Serial(f), n) = ctx->cached_R;
    keep_if_best(*ctx, z, ctx->cached_R);
    return 0;
  }
  Eigen::VectorXd R;
  ResidualDetails details;
  const auto t0 = Clock::now();
  const bool ok = ctx->assembler->residual(z, ctx->loads, R, &details);
  ctx->assembly_seconds += seconds_since(t0);
  if (!ok || !R.allFinite()) {
    ctx->error = details.min_J_element >= 0
                     ? "element " + std::to_string(details.min_J_element) + " inverted"
                 : details.min_J_group >= 0
                     ? (ctx->assembler->problem().volume_averaging == VolumeAveraging::nodal
                            ? "nodal volume of node "
                            : "volume of patch ") +
                           std::to_string(details.min_J_group) + " inverted"
                     : "residual is not finite";
    return 1;   // recoverable: KINSOL backtracks or gives up; the increment is then cut back
  }
  Eigen::Map<Eigen::VectorXd>(N_VGetArrayPointer_Serial(f), n) = R;
  keep_if_best(*ctx, z, R);
  return 0;
}

// Ends a solve that is not converging (stagnation, divergence, crawl): an unrecoverable error for
// KINSOL, after which the increment is retried or cut back; the record says "stopped: <reason>".
int stop_solve(NewtonContext* ctx, std::string reason) {
  ctx->error = std::move(reason);
  ctx->stopped = true;
  return -1;
}

int jacobian_function(N_Vector u, N_Vector fu, SUNMatrix, void* user_data, N_Vector, N_Vector) {
  auto* ctx = static_cast<NewtonContext*>(user_data);
  const long n = N_VGetLength_Serial(u);
  ctx->residual_norms.push_back(residual_norm(*ctx, N_VGetArrayPointer_Serial(fu), n));
  if (stagnated(ctx->residual_norms, ctx->stagnation_iterations))
    return stop_solve(ctx, "no progress in " + std::to_string(ctx->stagnation_iterations) + " iterations");
  if (diverging(ctx->residual_norms, ctx->divergence_factor)) {
    char msg[120];
    std::snprintf(msg, sizeof msg, "diverging: ||R|| above %g times its start in two iterations",
                  ctx->divergence_factor);
    return stop_solve(ctx, msg);
  }
  double rate = 0.0, needed = 0.0;
  if (crawling(ctx->residual_norms, ctx->crawl_window, ctx->target, ctx->iteration_budget, &rate, &needed)) {
    char msg[160];
    std::snprintf(msg, sizeof msg, "crawling: ||R|| falls by a factor %.3f per iteration, %.0f more "
                  "iterations to the tolerance", rate, needed);
    return stop_solve(ctx, msg);
  }
  const Eigen::Map<const Eigen::VectorXd> z(N_VGetArrayPointer_Serial(u), n);
  if (ctx->energy_search_tolerance > 0.0) ctx->iterate = z;
  const std::vector<double>& r = ctx->residual_norms;
  ctx->chord = ctx->chord_below > 0.0 && ctx->pseudo_shift == 0.0 && ctx->factor_positive_definite &&
               r.size() >= 2 && r.back() <= ctx->chord_below * ctx->target && r.back() <= 0.1 * r[r.size() - 2];
  if (ctx->chord) {   // K and its factor stay those of the last tangent
    ++ctx->chord_steps;
    return 0;
  }
  const auto t0 = Clock::now();
  const bool ok = ctx->assembler->tangent(z, ctx->loads, ctx->K);
  ctx->assembly_seconds += seconds_since(t0);
  if (!ok) {
    ctx->error = "inverted element while assembling the tangent";
    return 1;
  }
  return 0;
}

// A SUNMatrix that only stands for the tangent held in the context: KINSOL hands it to the
// Jacobian function (which fills ctx->K) and to the linear solver (which factorizes ctx->K).
SUNMatrix_ID matrix_id(SUNMatrix) { return SUNMATRIX_CUSTOM; }
int matrix_zero(SUNMatrix) { return 0; }   // the assembly zeroes the values itself
void matrix_destroy(SUNMatrix A) { SUNMatFreeEmpty(A); }
int matrix_matvec(SUNMatrix A, N_Vector x, N_Vector y) {
  auto* ctx = static_cast<NewtonContext*>(A->content);
  ctx->K.multiply(N_VGetArrayPointer_Serial(x), N_VGetArrayPointer_Serial(y));
  return 0;
}

SUNLinearSolver_Type ls_type(SUNLinearSolver) { return SUNLINEARSOLVER_DIRECT; }
SUNLinearSolver_ID ls_id(SUNLinearSolver) { return SUNLINEARSOLVER_CUSTOM; }
int ls_setup(SUNLinearSolver S, SUNMatrix) {
  auto* ctx = static_cast<NewtonContext*>(S->content);
  if (ctx->chord) return SUNLS_SUCCESS;
  CholmodSolver& linear = *ctx->linear;
  const double f0 = linear.factorization_seconds();
  const int n0 = linear.factorizations(), r0 = linear.reused_factors();
  bool ok;
  if (ctx->pseudo_shift > 0.0) {
    // Switched evolution relaxation on the smallest residual so far: the pseudo time step grows
    // as the residual falls and does not shrink again when a full step overshoots (nearly
    // incompressible tissue makes every other residual large, see SolverOptions::line_search).
    const std::vector<double>& r = ctx->residual_norms;
    const double ratio = *std::min_element(r.begin(), r.end()) / std::max(r.front(), 1e-300);
    const double decay = std::pow(ctx->pseudo_decay, static_cast<double>(r.size()) - 1.0);
    ok = linear.factorize_shifted(ctx->K, ctx->pseudo_shift * ratio * decay);
  } else {
    ok = linear.factorize(ctx->K);
  }
  ctx->factorization_seconds += linear.factorization_seconds() - f0;
  ctx->factorizations += linear.factorizations() - n0;
  ctx->reused_factors += linear.reused_factors() - r0;
  if (linear.last_was_fallback()) ++ctx->fallbacks;
  ctx->factor_positive_definite = ok && ctx->pseudo_shift == 0.0 && !linear.last_was_fallback() &&
                                  linear.reused_factors() == r0;
  if (!ok) {
    ctx->error = linear.message();
    return SUNLS_PACKAGE_FAIL_REC;
  }
  return SUNLS_SUCCESS;
}
// The relative linear residual a Newton step needs (SolverOptions::forcing_max): Eisenstat &
// Walker's (1996) choice 2, η_k = γ (‖R_k‖/‖R_{k−1}‖)² with γ = 0.9, at most forcing_max (the
// first iteration of an increment: forcing_max). Its safeguard against η falling too fast only
// acts above η = 0.1 and is left out. No smaller than what leaves a linear residual of a tenth
// of the convergence tolerance: ‖R_{k+1}‖∞ ≈ ‖R_k + K Δz‖∞ ≤ ‖R_k + K Δz‖₂ once the step is
// small enough to be linear, so solving further would not change the converged state.
double forcing_term(const NewtonContext& ctx, const double* b, long n) {
  if (!(ctx.forcing_max > 0.0) || ctx.pseudo_shift > 0.0) return 0.0;
  const std::vector<double>& r = ctx.residual_norms;
  double eta = ctx.forcing_max;
  if (r.size() >= 2 && r[r.size() - 2] > 0.0)
    eta = std::min(eta, 0.9 * std::pow(r.back() / r[r.size() - 2], 2.0));
  double b_norm = 0.0;
  for (long i = 0; i < n; ++i) b_norm += b[i] * b[i];
  b_norm = std::sqrt(b_norm);
  if (b_norm > 0.0) eta = std::max(eta, std::min(ctx.forcing_max, 0.1 * ctx.target / b_norm));
  return eta;
}

// Scales the Newton step p (x, from the iterate ctx.iterate) to the root of the energy's slope
// g(α) = R(z + α p)·p by secant steps with the Illinois modification, where the full step overshoots
// (SolverOptions::energy_line_search). b = −R(z).
void energy_line_search(NewtonContext& ctx, const double* b, double* x) {
  const long n = ctx.iterate.size();
  Eigen::Map<Eigen::VectorXd> p(x, n);
  const double g0 = -Eigen::Map<const Eigen::VectorXd>(b, n).dot(p);   // b = −R(z)
  ctx.cached_valid = false;
  if (!(g0 < 0.0)) return;
  // g(α), keeping R(z + α p) for KINSOL's evaluation of that point.
  auto slope = [&](double alpha, double* g) {
    ctx.cached_valid = false;
    ctx.cached_z = ctx.iterate + alpha * p;
    const auto t0 = Clock::now();
    const bool valid = ctx.assembler->residual(ctx.cached_z, ctx.loads, ctx.cached_R) &&
                       ctx.cached_R.allFinite();
    ctx.assembly_seconds += seconds_since(t0);
    if (valid) *g = ctx.cached_R.dot(p);
    ctx.cached_valid = valid;
    return valid;
  };
  double g1 = 0.0;
  if (!slope(1.0, &g1)) return;
  if (!(g1 > ctx.energy_search_tolerance * -g0)) return;
  double lo = 0.0, g_lo = g0, hi = 1.0, g_hi = g1, alpha = 1.0, g = g1;
  for (int k = 0; k < 4; ++k) {
    const double width = hi - lo;
    alpha = std::clamp((lo * g_hi - hi * g_lo) / (g_hi - g_lo), lo + 0.01 * width, hi - 0.01 * width);
    if (!slope(alpha, &g)) {   // an element inverted: stay inside the bracket's valid end
      hi = alpha;
      continue;
    }
    if (std::abs(g) <= 0.5 * -g0) break;
    if (g > 0.0) {
      hi = alpha, g_hi = g, g_lo *= 0.5;
    } else {
      lo = alpha, g_lo = g, g_hi *= 0.5;
    }
  }
  if (!ctx.cached_valid) return;   // the full step, as without the search
  // KINSOL adds z + (α p) with α p formed first, the point the last evaluation was at.
  p *= alpha;
  ++ctx.searched_steps;
}

int ls_solve(SUNLinearSolver S, SUNMatrix, N_Vector x, N_Vector b, realtype) {
  auto* ctx = static_cast<NewtonContext*>(S->content);
  CholmodSolver& linear = *ctx->linear;
  const auto t0 = Clock::now();
  const double f0 = linear.factorization_seconds();
  const int n0 = linear.factorizations();
  const long minres0 = linear.minres_iterations();
  const int damped0 = linear.damped_steps();
  const double hinge_bound = ctx->pseudo_shift > 0.0 ? 0.0 : ctx->max_hinge_step;
  bool limited = false;
  const long n = N_VGetLength_Serial(b);
  const double* rhs = N_VGetArrayPointer_Serial(b);
  const bool ok = solve_with_bounded_entry(linear, n, rhs, N_VGetArrayPointer_Serial(x),
                                           ctx->theta_equation, hinge_bound, &limited,
                                           forcing_term(*ctx, rhs, n));
  if (limited) ++ctx->limited_hinge_steps;
  // The search's residuals count as assembly, not as solve time.
  const double assembly0 = ctx->assembly_seconds;
  if (ok && ctx->energy_search_tolerance > 0.0 && ctx->pseudo_shift == 0.0 && ctx->iterate.size() == n)
    energy_line_search(*ctx, rhs, N_VGetArrayPointer_Serial(x));
  const double search_seconds = ctx->assembly_seconds - assembly0;
  // A reused factor that no longer fits is replaced inside the solve: count that factorization
  // as one.
  const double refactor_seconds = linear.factorization_seconds() - f0;
  ctx->factorization_seconds += refactor_seconds;
  ctx->factorizations += linear.factorizations() - n0;
  if (linear.factorizations() > n0 && linear.last_was_fallback()) ++ctx->fallbacks;
  ctx->solve_seconds += seconds_since(t0) - refactor_seconds - search_seconds;
  ctx->minres_iterations += linear.minres_iterations() - minres0;
  ctx->damped_steps += linear.damped_steps() - damped0;
  return ok ? SUNLS_SUCCESS : SUNLS_PACKAGE_FAIL_REC;
}
int ls_free(SUNLinearSolver S) {
  SUNLinSolFreeEmpty(S);
  return 0;
}

// KINSOL's own message, after what a callback said went wrong (KINSOL then only reports that the
// callback failed).
void error_handler(int, const char*, const char*, char* msg, void* user_data) {
  auto* ctx = static_cast<NewtonContext*>(user_data);
  // A deliberate stop: KINSOL's "the Jacobian routine failed" would only mislead the reader.
  if (ctx->stopped) return;
  ctx->error = ctx->error.empty() ? std::string(msg) : ctx->error + " (" + msg + ")";
}

// Where a failed increment left its largest residual: the node (and a region it belongs to) or
// the hinge equation, so a user can find it in the VTU output.
// The hinge's equation is weighed as in the stopping tests (moment_lever) and reported in N·mm.
std::string largest_residual_location(const Assembler& assembler, const Eigen::VectorXd& R,
                                      double moment_lever) {
  if (R.size() == 0) return {};
  Eigen::VectorXd weighed = R.cwiseAbs();
  if (assembler.theta_equation() >= 0) weighed[assembler.theta_equation()] /= moment_lever;
  Eigen::Index worst = 0;
  weighed.maxCoeff(&worst);
  std::ostringstream os;
  os << "largest residual " << std::abs(R[worst]);
  if (worst == assembler.theta_equation()) {
    os << " N·mm in the hinge moment equation";
    return os.str();
  }
  os << " N";
  const Mesh& mesh = assembler.problem().mesh;
  for (int a = 0; a < mesh.num_nodes(); ++a)
    for (int c = 0; c < 3; ++c)
      if (assembler.equation(a, c) == worst) {
        os << " at node " << a;
        for (int e = 0; e < mesh.num_tets(); ++e)
          if (std::find(mesh.tets[e].begin(), mesh.tets[e].end(), a) != mesh.tets[e].end()) {
            os << " (region '" << mesh.region_names[mesh.tet_region[e]] << "')";
            break;
          }
        return os.str();
      }
  return os.str();
}

// One KINSOL solve (one load increment). RAII around the SUNDIALS objects.
class NewtonSolver {
 public:
  NewtonSolver(const Assembler& assembler, CholmodSolver& linear, const SolverOptions& options)
      : options_(options), n_(assembler.num_equations()) {
    ctx_.assembler = &assembler;
    ctx_.linear = &linear;
    ctx_.K = assembler.pattern();
    ctx_.theta_equation = assembler.theta_equation();
    ctx_.moment_lever = options.moment_lever;
    ctx_.max_hinge_step = options.max_hinge_step;
    ctx_.energy_search_tolerance = options.energy_line_search;
    ctx_.chord_below = options.chord_below;
    if (SUNContext_Create(nullptr, &sunctx_) != 0) throw std::runtime_error("SUNContext_Create");
    u_ = N_VNew_Serial(n_, sunctx_);
    uscale_ = N_VNew_Serial(n_, sunctx_);
    fscale_ = N_VNew_Serial(n_, sunctx_);
    A_ = SUNMatNewEmpty(sunctx_);
    A_->content = &ctx_;
    A_->ops->getid = matrix_id;
    A_->ops->zero = matrix_zero;
    A_->ops->destroy = matrix_destroy;
    A_->ops->matvec = matrix_matvec;
    LS_ = SUNLinSolNewEmpty(sunctx_);
    LS_->content = &ctx_;
    LS_->ops->gettype = ls_type;
    LS_->ops->getid = ls_id;
    LS_->ops->setup = ls_setup;
    LS_->ops->solve = ls_solve;
    LS_->ops->free = ls_free;
    kmem_ = KINCreate(sunctx_);
    if (!kmem_ || KINInit(kmem_, system_function, u_) != KIN_SUCCESS)
      throw std::runtime_error("KINSOL initialization failed");
    KINSetUserData(kmem_, &ctx_);
    KINSetErrHandlerFn(kmem_, error_handler, &ctx_);
    KINSetLinearSolver(kmem_, LS_, A_);
    KINSetJacFn(kmem_, jacobian_function);
    if (std::getenv("PRESTRETCH_KINSOL_DEBUG")) KINSetPrintLevel(kmem_, 2);
    KINSetMaxSetupCalls(kmem_, 1);   // full Newton: a new tangent every iteration
    KINSetNumMaxIters(kmem_, options.max_newton_iterations);
    KINSetScaledStepTol(kmem_, options.step_tolerance);
    // Displacements are scaled by the model size, θ (rad) by 1.
    const Eigen::Matrix3Xd& X = assembler.problem().mesh.nodes;
    const double size =
        std::max((X.rowwise().maxCoeff() - X.rowwise().minCoeff()).norm(), 1e-12);
    double* us = N_VGetArrayPointer_Serial(uscale_);
    for (long i = 0; i < n_; ++i) us[i] = 1.0 / size;
    if (assembler.theta_equation() >= 0) us[assembler.theta_equation()] = 1.0;
    KINSetMaxNewtonStep(kmem_, 1e3 * std::sqrt(static_cast<double>(n_)));
  }
  ~NewtonSolver() {
    KINFree(&kmem_);
    SUNLinSolFree(LS_);
    SUNMatDestroy(A_);
    N_VDestroy(u_);
    N_VDestroy(uscale_);
    N_VDestroy(fscale_);
    SUNContext_Free(&sunctx_);
  }

  NewtonContext& context() { return ctx_; }

  // Solves R(z; loads) = 0 from z. Fills the record; returns true when converged.
  // pseudo_transient: the steps of the pseudo-transient continuation instead of Newton steps.
  // budget > 0: at most that many iterations instead of max_newton_iterations.
  bool solve(Eigen::VectorXd& z, const LoadValues& loads, IncrementRecord& record,
             ResidualDetails& details, bool line_search, bool pseudo_transient = false, int budget = 0) {
    ctx_.loads = loads;
    ctx_.pseudo_shift = pseudo_transient ? options_.pseudo_transient_shift : 0.0;
    ctx_.pseudo_decay = options_.pseudo_transient_decay;
    // The pseudo-transient iteration may pass through a long stretch without progress (the snap).
    ctx_.stagnation_iterations = pseudo_transient ? 0 : options_.stagnation_iterations;
    ctx_.divergence_factor = pseudo_transient ? 0.0 : options_.divergence_factor;
    // Newton's slow early iterates often turn quadratic; the test is for the damped iteration.
    ctx_.crawl_window = pseudo_transient ? options_.crawl_window : 0;
    ctx_.iteration_budget = pseudo_transient ? options_.pseudo_transient_iterations
                            : budget > 0     ? std::min(budget, options_.max_newton_iterations)
                                             : options_.max_newton_iterations;
    KINSetNumMaxIters(kmem_, ctx_.iteration_budget);
    ctx_.residual_norms.clear();
    ctx_.error.clear();
    ctx_.stopped = false;
    ctx_.cached_valid = false;   // another load: a residual kept from the last solve is stale
    ctx_.factor_positive_definite = false;   // a chord step reuses only this solve's tangents
    ctx_.chord = false;
    ctx_.iterate.resize(0);
    ctx_.keep_best = options_.stall_acceptance > 0.0;
    ctx_.best_norm = std::numeric_limits<double>::infinity();
    ctx_.best_iterate.resize(0);
    Eigen::VectorXd R;
    {
      const auto t0 = Clock::now();
      const bool ok = ctx_.assembler->residual(z, loads, R, &details);
      ctx_.assembly_seconds += seconds_since(t0);
      if (!ok) {
        record.message = "inverted element at the start of the increment";
        return false;
      }
    }
    const double r0 = residual_norm(ctx_, R);
    const double ref = std::max({r0, details.external_force_norm, 1e-300});
    const double target = std::max(options_.residual_tolerance * ref,
                                   options_.absolute_residual_tolerance);
    ctx_.target = target;
    ctx_.forcing_max = options_.forcing_max;
    if (r0 <= target || n_ == 0) {
      record.residual_norms = {r0};
      record.converged = true;
      return true;
    }
    N_VConst(1.0 / ref, fscale_);
    if (ctx_.theta_equation >= 0) N_VGetArrayPointer_Serial(fscale_)[ctx_.theta_equation] /= ctx_.moment_lever;
    KINSetFuncNormTol(kmem_, target / ref);
    Eigen::Map<Eigen::VectorXd>(N_VGetArrayPointer_Serial(u_), n_) = z;
    const int flag = KINSol(kmem_, u_, line_search ? KIN_LINESEARCH : KIN_NONE, uscale_, fscale_);
    long iterations = 0;
    KINGetNumNonlinSolvIters(kmem_, &iterations);
    record.newton_iterations = static_cast<int>(iterations);
    Eigen::VectorXd z_new = Eigen::Map<Eigen::VectorXd>(N_VGetArrayPointer_Serial(u_), n_);
    record.residual_norms = ctx_.residual_norms;
    bool ok = false;
    if (flag >= 0) {
      const auto t0 = Clock::now();
      const bool valid = ctx_.assembler->residual(z_new, loads, R, &details);
      ctx_.assembly_seconds += seconds_since(t0);
      if (valid) {
        const double r = residual_norm(ctx_, R);
        record.residual_norms.push_back(r);
        // KIN_STEP_LT_STPTOL only means the step stalled: accept it when the residual is small.
        ok = r <= (flag == KIN_STEP_LT_STPTOL ? 10.0 : 1.0) * target * (1.0 + 1e-12);
        if (!ok) {
          std::ostringstream msg;
          msg << "Newton stopped at ||R|| = " << r << " N > tolerance " << target << " N, "
              << largest_residual_location(*ctx_.assembler, R, ctx_.moment_lever);
          record.message = msg.str();
        }
      }
    } else {
      // KINGetReturnFlagName returns a malloc'd string that the caller owns.
      char* flag_name = KINGetReturnFlagName(flag);
      record.message = ctx_.stopped ? "stopped: " + ctx_.error
                                    : std::string(flag_name ? flag_name : "KINSOL failure") +
                                          (ctx_.error.empty() ? "" : ": " + ctx_.error);
      std::free(flag_name);
      const auto t0 = Clock::now();
      if (ctx_.assembler->residual(z_new, loads, R))
        record.message += "; " + largest_residual_location(*ctx_.assembler, R, ctx_.moment_lever);
      ctx_.assembly_seconds += seconds_since(t0);
    }
    if (!ok && options_.stall_acceptance > 0.0 && ctx_.best_iterate.size() == n_ &&
        ctx_.best_norm <= options_.stall_acceptance * target) {
      // Evaluated once more for its details: in angle mode the caller keeps the hinge's reaction.
      const auto t0 = Clock::now();
      const bool valid = ctx_.assembler->residual(ctx_.best_iterate, loads, R, &details);
      ctx_.assembly_seconds += seconds_since(t0);
      if (valid) {
        z_new = ctx_.best_iterate;
        record.residual_norms.push_back(residual_norm(ctx_, R));
        char ratio[48];
        std::snprintf(ratio, sizeof ratio, "%.3g times the tolerance", ctx_.best_norm / target);
        record.message = std::string("at its best iterate, ") + ratio + " (" + record.message + ")";
        record.stall_accepted = true;
        ok = true;
      }
    }
    if (ok) z = z_new;
    record.converged = ok;
    return ok;
  }

 private:
  const SolverOptions& options_;
  long n_;
  NewtonContext ctx_;
  SUNContext sunctx_ = nullptr;
  N_Vector u_ = nullptr, uscale_ = nullptr, fscale_ = nullptr;
  SUNMatrix A_ = nullptr;
  SUNLinearSolver LS_ = nullptr;
  void* kmem_ = nullptr;
};

LoadValues interpolate(const LoadValues& a, const LoadValues& b, double t) {
  LoadValues v = b;
  for (std::size_t r = 0; r < v.fibre.size(); ++r) {
    v.fibre[r].prestretch = a.fibre[r].prestretch + t * (b.fibre[r].prestretch - a.fibre[r].prestretch);
    v.fibre[r].activation = a.fibre[r].activation + t * (b.fibre[r].activation - a.fibre[r].activation);
  }
  v.gravity = a.gravity + t * (b.gravity - a.gravity);
  v.traction_scale = a.traction_scale + t * (b.traction_scale - a.traction_scale);
  v.displacement_scale = a.displacement_scale + t * (b.displacement_scale - a.displacement_scale);
  v.hinge_moment = a.hinge_moment + t * (b.hinge_moment - a.hinge_moment);
  v.hinge_angle = a.hinge_angle + t * (b.hinge_angle - a.hinge_angle);
  return v;
}

nlohmann::json vec_json(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// The tangent (Euler) predictor of an increment from load fraction s0 to s1 (loads at1): z0 + Δz with
// K(z0) Δz = −(∂R/∂s)(s1 − s0), the load derivative by a one-sided difference over a thousandth
// of the increment (prescribed displacements and a prescribed θ move with it, the free dofs stay).
// The hinge angle is held in the linear solve: in angle mode it is set to its value at s1, in
// moment mode it keeps θ0 (a rigid body on a soft hinge, like the elbow model's forearm at a few
// N·mm/deg, would be overshot by a linear prediction of θ). Returns false where a residual or the
// tangent cannot be evaluated (an inverted element) or the linear solve fails; `z` is then unset.
bool tangent_prediction(const Assembler& assembler, CholmodSolver& linear, NewtonContext& ctx,
                        const LoadValues& start, const LoadValues& target, double s0, double s1,
                        const LoadValues& at1, const Eigen::VectorXd& z0, Eigen::VectorXd& z) {
  constexpr double kDifference = 1e-3;   // of the increment
  const int t = assembler.theta_equation();
  const LoadValues at0 = interpolate(start, target, s0);
  const LoadValues at_eps = interpolate(start, target, s0 + kDifference * (s1 - s0));
  const bool angle = t >= 0 && target.hinge_mode == HingeMode::angle;
  Eigen::VectorXd z_eps = z0, R0, R_eps;
  if (angle) z_eps[t] = at_eps.hinge_angle;
  auto t0 = Clock::now();
  const bool residuals = assembler.residual(z0, at0, R0) && assembler.residual(z_eps, at_eps, R_eps);
  // θ held: the tangent of angle mode, whose θ row and column are decoupled.
  LoadValues held = at0;
  if (t >= 0) {
    held.hinge_mode = HingeMode::angle;
    held.hinge_angle = z0[t];
  }
  const bool tangent = residuals && assembler.tangent(z0, held, ctx.K);
  ctx.assembly_seconds += seconds_since(t0);
  if (!tangent) return false;
  Eigen::VectorXd b = -(R_eps - R0) / kDifference, dz(b.size());
  if (t >= 0) b[t] = 0.0;
  const double f0 = linear.factorization_seconds();
  const int n0 = linear.factorizations();
  t0 = Clock::now();
  const bool ok = linear.factorize(ctx.K) && linear.solve(b.data(), dz.data());
  const double factor_seconds = linear.factorization_seconds() - f0;
  ctx.factorization_seconds += factor_seconds;
  ctx.solve_seconds += seconds_since(t0) - factor_seconds;
  ctx.factorizations += linear.factorizations() - n0;
  if (!ok) return false;
  z = z0 + dz;
  if (t >= 0) z[t] = angle ? at1.hinge_angle : z0[t];
  return true;
}

}  // namespace

bool diverging(const std::vector<double>& norms, double factor) {
  const std::size_t k = norms.size();
  return factor > 0.0 && k >= 3 && norms[k - 1] > factor * norms[0] &&
         norms[k - 2] > factor * norms[0];
}

bool crawling(const std::vector<double>& norms, int window, double target, int iteration_budget,
              double* rate_out, double* needed_out) {
  const int k = static_cast<int>(norms.size()) - 1;
  if (window <= 0 || k < window || !(norms[k] > target) || !(target > 0.0)) return false;
  for (int i = k - window; i < k; ++i)
    if (!(norms[i + 1] < norms[i])) return false;
  const double rate = std::pow(norms[k] / norms[k - window], 1.0 / window);
  const double needed = std::log(target / norms[k]) / std::log(rate);
  if (rate_out) *rate_out = rate;
  if (needed_out) *needed_out = needed;
  return rate > kCrawlRate && k + needed > iteration_budget;
}

nlohmann::json StepSummary::to_json() const {
  nlohmann::json j;
  j["name"] = name;
  j["converged"] = converged;
  j["increments"] = increments;
  j["failed_increments"] = failed_increments;
  j["newton_iterations"] = newton_iterations;
  j["factorizations"] = factorizations;
  j["fallback_factorizations"] = fallback_factorizations;
  j["reused_factors"] = reused_factors;
  j["minres_iterations"] = minres_iterations;
  j["pseudo_transient_increments"] = pseudo_transient_increments;
  j["stall_accepted"] = stall_accepted;
  j["damped_steps"] = damped_steps;
  j["limited_hinge_steps"] = limited_hinge_steps;
  j["energy_searched_steps"] = energy_searched_steps;
  j["chord_steps"] = chord_steps;
  j["wall_seconds"] = wall_seconds;
  j["assembly_seconds"] = assembly_seconds;
  j["factorization_seconds"] = factorization_seconds;
  j["solve_seconds"] = solve_seconds;
  j["max_displacement_mm"] = max_displacement;
  nlohmann::json reactions = nlohmann::json::object();
  for (const auto& [set, f] : reaction_force) reactions[set] = vec_json(f);
  j["reaction_force_N"] = reactions;
  j["hinge_angle_rad"] = hinge_angle;
  j["hinge_angle_deg"] = hinge_angle * 180.0 / M_PI;
  j["hinge_moment_Nmm"] = hinge_moment;
  nlohmann::json hist = nlohmann::json::array();
  for (const IncrementRecord& r : history)
    hist.push_back({{"load_fraction", r.load_fraction},
                    {"converged", r.converged},
                    {"newton_iterations", r.newton_iterations},
                    {"residual_norms_N", r.residual_norms},
                    {"message", r.message}});
  j["increment_history"] = hist;
  if (!message.empty()) j["message"] = message;
  return j;
}

nlohmann::json SolveSummary::to_json() const {
  nlohmann::json j;
  j["converged"] = converged;
  j["num_nodes"] = num_nodes;
  j["num_tets"] = num_tets;
  j["num_equations"] = num_equations;
  j["matrix_nonzeros"] = matrix_nonzeros;
  j["factor_nonzeros"] = factor_nonzeros;
  j["wall_seconds"] = wall_seconds;
  if (!message.empty()) j["message"] = message;
  j["steps"] = nlohmann::json::array();
  for (const StepSummary& s : steps) j["steps"].push_back(s.to_json());
  return j;
}

std::string SolveSummary::report() const {
  std::ostringstream os;
  char line[256];
  std::snprintf(line, sizeof line, "FE solve: %d nodes, %d tets, %d equations, %ld stored nonzeros\n",
                num_nodes, num_tets, num_equations, matrix_nonzeros);
  os << line;
  os << "step                 conv  incr  cut  newton  max|u| mm   theta deg   moment Nmm   wall s\n";
  for (const StepSummary& s : steps) {
    std::snprintf(line, sizeof line, "%-20s %-5s %5d %4d %7d %10.4g %11.5g %12.5g %8.3f\n",
                  s.name.substr(0, 20).c_str(), s.converged ? "yes" : "NO", s.increments,
                  s.failed_increments, s.newton_iterations, s.max_displacement,
                  s.hinge_angle * 180.0 / M_PI, s.hinge_moment, s.wall_seconds);
    os << line;
    if (!s.message.empty()) os << "  " << s.message << "\n";
  }
  std::snprintf(line, sizeof line, "%s in %.3f s\n", converged ? "converged" : "FAILED", wall_seconds);
  os << line;
  if (!message.empty()) os << message << "\n";
  return os.str();
}

SolveSummary solve(const Problem& problem, const SolverOptions& options, State* state_in) {
  const auto t_start = Clock::now();
  if (!(options.moment_lever > 0.0) || !std::isfinite(options.moment_lever))
    throw std::invalid_argument("solver option moment_lever must be positive and finite (mm)");
  // Validates; surface-contact candidates from where the solve starts.
  const bool resumes = state_in && state_in->initialized &&
                       state_in->displacement.cols() == problem.mesh.num_nodes();
  Assembler configured(problem, resumes ? &state_in->displacement : nullptr);
  configured.set_threads(options.assembly_threads);
  configured.set_scatter_tables(options.scatter_tables);
  const Assembler& assembler = configured;
  const Mesh& mesh = problem.mesh;
  State local;
  State& state = state_in ? *state_in : local;
  if (!state.initialized) {
    state = State{};
    state.displacement = Eigen::Matrix3Xd::Zero(3, mesh.num_nodes());
    state.loads.fibre.assign(mesh.region_names.size(), FibreLoad{});
    state.initialized = true;
  }
  if (state.displacement.cols() != mesh.num_nodes() ||
      state.loads.fibre.size() != mesh.region_names.size())
    throw std::invalid_argument("solver state does not match the mesh");

  SolveSummary summary;
  summary.num_nodes = mesh.num_nodes();
  summary.num_tets = mesh.num_tets();
  summary.num_equations = assembler.num_equations();
  summary.matrix_nonzeros = assembler.pattern().nonzeros();
  summary.converged = true;

  CholmodOptions linear_options;
  linear_options.reuse_factor = options.reuse_factorization;
  linear_options.shifted_after_indefinite = options.shifted_after_indefinite;
  linear_options.regularize_pivots = options.regularize_pivots;
  linear_options.max_regularized_pivots = options.max_regularized_pivots;
  CholmodSolver linear(linear_options);
  NewtonSolver newton(assembler, linear, options);
  NewtonContext& ctx = newton.context();

  for (std::size_t s = 0; s < problem.steps.size(); ++s) {
    const LoadStep& step = problem.steps[s];
    StepSummary out;
    out.name = step.name.empty() ? "step-" + std::to_string(s + 1) : step.name;
    const auto t_step = Clock::now();
    const double a0 = ctx.assembly_seconds, f0 = ctx.factorization_seconds,
                 s0 = ctx.solve_seconds;
    const int nf0 = ctx.factorizations, fb0 = ctx.fallbacks, rf0 = ctx.reused_factors;
    const long mr0 = ctx.minres_iterations;
    const int ds0 = ctx.damped_steps, lh0 = ctx.limited_hinge_steps, es0 = ctx.searched_steps;
    const int cs0 = ctx.chord_steps;

    // Start values (a mode switch starts from the current θ and moment) and targets.
    LoadValues start = state.loads;
    start.hinge_angle = state.hinge_angle;
    start.hinge_moment = state.hinge_moment;
    LoadValues target = start;
    for (const auto& [name, load] : step.fibre) target.fibre[mesh.region(name)] = load;
    if (step.gravity) target.gravity = *step.gravity;
    if (step.traction_scale) target.traction_scale = *step.traction_scale;
    if (step.displacement_scale) target.displacement_scale = *step.displacement_scale;
    if (step.hinge_moment) {
      target.hinge_mode = HingeMode::moment;
      target.hinge_moment = *step.hinge_moment;
    }
    if (step.hinge_angle) {
      target.hinge_mode = HingeMode::angle;
      target.hinge_angle = *step.hinge_angle;
    }
    start.hinge_mode = target.hinge_mode;

    // The tangent predictor leaves out steps that change an activation (SolverOptions).
    bool activation_changes = false;
    for (std::size_t r = 0; r < start.fibre.size(); ++r)
      activation_changes = activation_changes || start.fibre[r].activation != target.fibre[r].activation;

    double fraction = 0.0;
    Eigen::VectorXd z_previous;   // configuration before the last converged increment
    bool have_previous = false;
    double previous_increment = 0.0;
    Eigen::VectorXd z_previous2;  // and before the one before (quadratic_extrapolation)
    bool have_previous2 = false;
    double previous_increment2 = 0.0;
    double increment = std::min(1.0 / step.increments, options.max_increment);
    bool pseudo_transient_first = false;
    out.converged = true;
    while (fraction < 1.0 - 1e-12) {
      const double next = std::min(1.0, fraction + increment);
      const LoadValues loads = interpolate(start, target, next);
      const Eigen::VectorXd z_last = assembler.unknowns(state.displacement, state.hinge_angle);
      Eigen::VectorXd z = z_last;
      if (assembler.theta_equation() >= 0 && loads.hinge_mode == HingeMode::angle)
        z[assembler.theta_equation()] = loads.hinge_angle;
      int predictor_solves = 0;
      bool extrapolated = false;   // z is the secant (or parabola) prediction
      if (options.tangent_predictor && !have_previous && !activation_changes) {
        // The first increment of a step has no secant: predict it from the tangent where the
        // start is not already in equilibrium, and keep the prediction where its residual is the
        // smaller one.
        Eigen::VectorXd R_start, guess, R_guess;
        const auto t0 = Clock::now();
        const bool start_ok = assembler.residual(z, loads, R_start);
        ctx.assembly_seconds += seconds_since(t0);
        if (start_ok && residual_norm(ctx, R_start) > options.absolute_residual_tolerance) {
          ++predictor_solves;
          if (tangent_prediction(assembler, linear, ctx, start, target, fraction, next, loads, z_last, guess)) {
            const auto t1 = Clock::now();
            const bool guess_ok = assembler.residual(guess, loads, R_guess);
            ctx.assembly_seconds += seconds_since(t1);
            if (guess_ok && residual_norm(ctx, R_guess) < residual_norm(ctx, R_start)) z = guess;
          }
        }
      }
      if (options.extrapolate && have_previous && previous_increment > 0.0) {
        Eigen::VectorXd guess = z + (next - fraction) / previous_increment * (z_last - z_previous);
        if (assembler.theta_equation() >= 0 && loads.hinge_mode == HingeMode::angle)
          guess[assembler.theta_equation()] = loads.hinge_angle;
        Eigen::VectorXd R_guess;
        const auto t0 = Clock::now();
        const bool secant = assembler.residual(guess, loads, R_guess);   // else: not extrapolated
        if (secant) z = guess;
        extrapolated = secant;
        // Through the last three equilibria (Lagrange in the load fraction), kept where its
        // residual is the smaller: nodes that turn with a rigid body move on arcs, which the
        // secant misses by r Δθ², the parabola by r Δθ³ (SolverOptions::quadratic_extrapolation).
        if (options.quadratic_extrapolation && !activation_changes && have_previous2 && previous_increment2 > 0.0 &&
            secant) {
          const double s0 = fraction, s1 = fraction - previous_increment, s2 = s1 - previous_increment2;
          const double l0 = (next - s1) * (next - s2) / ((s0 - s1) * (s0 - s2));
          const double l1 = (next - s0) * (next - s2) / ((s1 - s0) * (s1 - s2));
          const double l2 = (next - s0) * (next - s1) / ((s2 - s0) * (s2 - s1));
          Eigen::VectorXd parabola = l0 * z_last + l1 * z_previous + l2 * z_previous2, R_parabola;
          if (assembler.theta_equation() >= 0 && loads.hinge_mode == HingeMode::angle)
            parabola[assembler.theta_equation()] = loads.hinge_angle;
          if (assembler.residual(parabola, loads, R_parabola) &&
              residual_norm(ctx, R_parabola) < residual_norm(ctx, R_guess))
            z = parabola;
        }
        ctx.assembly_seconds += seconds_since(t0);
      }
      IncrementRecord record;   // the successful attempt, or the last failed one
      ResidualDetails details;
      const Eigen::VectorXd z_start = z;
      // Attempts in order: Newton with the configured globalization, the same from the last
      // equilibrium if the first started from the secant (retry_from_last_equilibrium), Newton
      // with the other globalization, pseudo-transient continuation. With
      // pseudo_transient_sticky, once an increment of this step has needed the last, the step's
      // later increments try it first.
      enum class Attempt { newton, newton_from_last, other_newton, pseudo_transient };
      std::vector<Attempt> attempts = {Attempt::newton};
      const bool retry_from_last = options.retry_from_last_equilibrium && extrapolated;
      if (retry_from_last) attempts.push_back(Attempt::newton_from_last);
      if (options.retry_other_strategy) attempts.push_back(Attempt::other_newton);
      if (options.pseudo_transient) {
        if (pseudo_transient_first) attempts.insert(attempts.begin(), Attempt::pseudo_transient);
        else attempts.push_back(Attempt::pseudo_transient);
      }
      bool ok = false;
      int spent = predictor_solves;   // a predictor's linear solve costs a Newton iteration
      std::string failures;
      for (const Attempt a : attempts) {
        IncrementRecord attempt;
        attempt.load_fraction = next;
        if (a == Attempt::pseudo_transient || a == Attempt::newton_from_last) {
          // From the last equilibrium, not the extrapolated guess: a state that exists, for the
          // pseudo time history to start from, and the start that does not overshoot.
          z = z_last;
          if (assembler.theta_equation() >= 0 && loads.hinge_mode == HingeMode::angle)
            z[assembler.theta_equation()] = loads.hinge_angle;
        } else {
          z = z_start;
        }
        const bool line_search = a == Attempt::other_newton ? !options.line_search : options.line_search;
        // A start from the secant that has a retry from the last equilibrium behind it gets a
        // shorter budget: Newton from a good prediction converges in a few iterations.
        const int budget = a == Attempt::newton && retry_from_last ? options.secant_attempt_iterations : 0;
        ok = newton.solve(z, loads, attempt, details, line_search, a == Attempt::pseudo_transient, budget);
        spent += attempt.newton_iterations;
        std::string label = a == Attempt::pseudo_transient ? "pseudo-transient"
                            : line_search                  ? "line search"
                                                           : "full Newton";
        if (a == Attempt::newton_from_last) label += " from the last equilibrium";
        if (ok) {
          if (a == Attempt::pseudo_transient) {
            ++out.pseudo_transient_increments;
            pseudo_transient_first = options.pseudo_transient_sticky;
          }
          if (attempt.stall_accepted) {
            ++out.stall_accepted;
            label += " " + attempt.message;
          }
          attempt.message = label;   // which attempt solved the increment
          record = attempt;
          break;
        }
        failures += (failures.empty() ? "" : "; ") + label + " (" + std::to_string(attempt.newton_iterations) +
                    " iterations): " + attempt.message;
        record = attempt;
      }
      record.newton_iterations = spent;
      if (!ok) record.message = failures;
      out.newton_iterations += record.newton_iterations;
      if (options.verbose) {
        // The residual norms of the attempt that ended the increment show whether Newton
        // converged quadratically or crawled to the tolerance.
        std::string norms;
        char buf[32];
        for (const double r : record.residual_norms) {
          std::snprintf(buf, sizeof buf, " %.2g", r);
          norms += buf;
        }
        // The hinge angle (from the reference pose) shows when a step runs into a joint stop.
        std::string hinge;
        if (assembler.theta_equation() >= 0) {
          std::snprintf(buf, sizeof buf, ", hinge %+.2f deg", assembler.theta(z) * 180.0 / M_PI);
          hinge = buf;
        }
        // A converged increment names the attempts that failed before it: where the iterations went.
        const std::string before = ok && !failures.empty() ? " after " + failures : "";
        std::fprintf(stderr, "  %s: load %.4f%s, %d Newton iterations, %s %s%s (step %.1f s); |R| (N):%s\n",
                     out.name.c_str(), next, hinge.c_str(), record.newton_iterations, ok ? "converged" : "FAILED",
                     record.message.c_str(), before.c_str(), seconds_since(t_step), norms.c_str());
      }
      out.history.push_back(record);
      if (ok) {
        const double turn = assembler.theta_equation() >= 0 ? assembler.theta(z) - state.hinge_angle : 0.0;
        if (have_previous) {
          z_previous2 = z_previous;
          previous_increment2 = previous_increment;
          have_previous2 = true;
        }
        z_previous = z_last;
        have_previous = true;
        previous_increment = next - fraction;
        fraction = next;
        ++out.increments;
        Eigen::Matrix3Xd x;
        assembler.positions(z, loads, x);
        state.displacement = x - mesh.nodes;
        state.hinge_angle = assembler.theta(z);
        state.hinge_moment = loads.hinge_mode == HingeMode::moment ? loads.hinge_moment
                                                                    : details.hinge_reaction;
        if (assembler.theta_equation() < 0) state.hinge_moment = 0.0;
        state.loads = loads;
        out.reaction_force.clear();
        for (const DirichletCondition& d : problem.dirichlet) {
          Eigen::Vector3d f = Eigen::Vector3d::Zero();
          for (int a : mesh.node_set(d.node_set)) f += details.nodal_residual.col(a);
          out.reaction_force[d.node_set] = f;
        }
        if (options.after_increment) options.after_increment(state, static_cast<int>(s), out.increments);
        if (record.newton_iterations <= options.fast_iterations)
          increment = std::min(increment * options.growth_factor, options.max_increment);
        if (options.max_turn_per_increment > 0.0 && loads.hinge_mode == HingeMode::moment && turn != 0.0) {
          const double within_budget = previous_increment * options.max_turn_per_increment / std::abs(turn);
          increment = std::max(std::min(increment, within_budget), options.min_increment);
        }
      } else {
        ++out.failed_increments;
        increment *= options.cutback_factor;
        if (increment < options.min_increment) {
          out.converged = false;
          std::ostringstream msg;
          msg << "step " << s + 1 << " ('" << out.name << "') failed at load fraction " << next
              << " (last converged " << fraction << ") after " << out.failed_increments
              << " cut-backs: " << record.message << "; residual norms (N):";
          for (double r : record.residual_norms) msg << " " << r;
          out.message = msg.str();
          break;
        }
      }
    }
    out.max_displacement = state.displacement.colwise().norm().maxCoeff();
    out.hinge_angle = state.hinge_angle;
    out.hinge_moment = state.hinge_moment;
    out.wall_seconds = seconds_since(t_step);
    out.assembly_seconds = ctx.assembly_seconds - a0;
    out.factorization_seconds = ctx.factorization_seconds - f0;
    out.solve_seconds = ctx.solve_seconds - s0;
    out.factorizations = ctx.factorizations - nf0;
    out.reused_factors = ctx.reused_factors - rf0;
    out.fallback_factorizations = ctx.fallbacks - fb0;
    out.minres_iterations = ctx.minres_iterations - mr0;
    out.damped_steps = ctx.damped_steps - ds0;
    out.limited_hinge_steps = ctx.limited_hinge_steps - lh0;
    out.energy_searched_steps = ctx.searched_steps - es0;
    out.chord_steps = ctx.chord_steps - cs0;
    summary.steps.push_back(out);
    if (!out.converged) {
      summary.converged = false;
      summary.message = out.message;
      break;
    }
    if (options.after_step) options.after_step(state, static_cast<int>(s));
  }
  summary.factor_nonzeros = linear.factor_nonzeros();
  summary.wall_seconds = seconds_since(t_start);
  return summary;
}

}  // namespace prestretch::fe
