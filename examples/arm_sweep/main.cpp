// A sweep of one muscle's pre-stretch on the coarse FE arm, the other four at the paper's optimum
// (Table 6), each point of the sweep started from the step equilibria of the point before it
// (arm::run_protocol_from, docs/arm.md "Starts from a neighbouring design point"). With --cold
// every point is also run along its own path, the reference the starts are checked against.
// Usage: prestretch_example_arm_sweep [--muscle an|bi|ba|br|tr] [--from A] [--to B] [--step S] [--cold]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>

#include "fe_backend/arm/arm_model.hpp"
#include "fe_backend/arm/protocol.hpp"

using namespace prestretch;

namespace {
// One letter per step: N from the neighbour's equilibrium, P along its path after a failed start,
// 3 for LS-5 from LS-3, - along its path.
std::string starts(const arm::ProtocolSummary& s) {
  std::string out;
  for (const arm::StepRecord& r : s.steps)
    out += r.started_from.empty() ? '-' : r.started_from == "LS-3" ? '3' : r.started_from.rfind("its path", 0) == 0 ? 'P' : 'N';
  return out;
}
}  // namespace

int main(int argc, char** argv) {
  std::string muscle = "bi";
  double from = 0.10, to = 0.45, step = 0.05;
  bool cold = false;
  for (int i = 1; i < argc; ++i) {
    const bool value = i + 1 < argc;
    if (!std::strcmp(argv[i], "--muscle") && value) muscle = argv[++i];
    else if (!std::strcmp(argv[i], "--from") && value) from = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--to") && value) to = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--step") && value) step = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--cold")) cold = true;
    else {
      std::fprintf(stderr, "usage: %s [--muscle an|bi|ba|br|tr] [--from A] [--to B] [--step S] [--cold]\n", argv[0]);
      return 2;
    }
  }
  if (!(step > 0.0) || !(to >= from)) {
    std::fprintf(stderr, "%s: --step must be > 0 and --to at least --from\n", argv[0]);
    return 2;
  }
  try {
    const arm::ArmModel model = arm::build_arm(arm::ArmOptions{});
    arm::Prestretch p = {{"an", 0.41137}, {"bi", 0.1574}, {"ba", 0.35413}, {"br", 0.19412}, {"tr", 0.4252}};
    if (!p.count(muscle)) throw std::invalid_argument("unknown muscle '" + muscle + "' (an, bi, ba, br, tr)");
    std::printf("%s     r       Θ_Ex °   Θ_Fl °  Newton   s   steps%s\n", muscle.c_str(),
                cold ? "   along its path: r, Newton, s" : "");
    arm::StepStates previous;
    double sum_warm = 0.0, sum_cold = 0.0;
    for (int k = 0; from + k * step <= to + 1e-12; ++k) {
      p[muscle] = std::min(from + k * step, to);   // the last point at `to`, not past it by rounding
      arm::StepStates ends;
      const arm::ProtocolSummary s = previous.empty() ? arm::run_protocol(model, p, {}, "", &ends)
                                                      : arm::run_protocol_from(model, p, previous, {}, "", &ends);
      sum_warm += s.wall_seconds;
      std::printf("%.3f  %.4f  %7.2f  %7.2f  %5d  %5.1f  %s", p[muscle], s.r, s.theta_ex, s.theta_fl,
                  s.newton_iterations(), s.wall_seconds, starts(s).c_str());
      if (cold) {
        const arm::ProtocolSummary c = k == 0 ? s : arm::run_protocol(model, p);
        sum_cold += c.wall_seconds;
        std::printf("   %.4f  %5d  %5.1f", c.r, c.newton_iterations(), c.wall_seconds);
      }
      std::printf("%s\n", s.converged ? "" : ("   NOT converged: " + s.failed_step + ": " + s.message).c_str());
      std::fflush(stdout);
      // A failed point leaves the next one to start from the last converged point.
      if (s.converged) previous = std::move(ends);
    }
    std::printf("%.1f s in all%s\n", sum_warm,
                cold ? (", along their paths " + std::to_string(static_cast<int>(std::lround(sum_cold))) + " s").c_str() : "");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s\n", argv[0], e.what());
    return 1;
  }
  return 0;
}
