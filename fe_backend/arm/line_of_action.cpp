#include "fe_backend/arm/line_of_action.hpp"

#include <chrono>
#include <cmath>
#include <functional>
#include <stdexcept>

namespace prestretch::arm {

namespace {

constexpr double kPi = 3.14159265358979323846;
double rad(double deg) { return deg * kPi / 180.0; }
double deg(double r) { return r * 180.0 / kPi; }

Eigen::Vector2d rotate(const Eigen::Vector2d& p, double theta) {
  const double c = std::cos(theta), s = std::sin(theta);
  return {c * p.x() - s * p.y(), s * p.x() + c * p.y()};
}

// Equilibrium reached quasi-statically from theta_start: the first zero of the net moment in the
// direction the out-of-balance moment turns the forearm, located by stepping then bisection.
double follow_to_equilibrium(const std::function<double(double)>& moment, double theta_start) {
  const double m0 = moment(theta_start);
  if (m0 == 0.0) return theta_start;
  const double direction = m0 > 0 ? 1.0 : -1.0;
  const double step = rad(0.25);
  double a = theta_start, ma = m0;
  for (int k = 1; k <= 4 * 360; ++k) {
    const double b = theta_start + direction * step * k;
    const double mb = moment(b);
    if ((ma > 0) != (mb > 0)) {
      double lo = a, hi = b, mlo = ma;
      for (int it = 0; it < 80 && std::abs(hi - lo) > 1e-13; ++it) {
        const double mid = 0.5 * (lo + hi);
        const double mm = moment(mid);
        if ((mm > 0) == (mlo > 0)) { lo = mid; mlo = mm; } else { hi = mid; }
      }
      return 0.5 * (lo + hi);
    }
    a = b;
    ma = mb;
  }
  throw std::runtime_error("line-of-action elbow: no equilibrium within ±360° of " +
                           std::to_string(deg(theta_start)) + "°");
}

}  // namespace

ElbowGeometry ElbowGeometry::standard() {
  ElbowGeometry g;
  // Origins from OpenSim arm26 (biceps: mean of the two heads); insertions placed so the moment
  // arms match Pigeon et al. 1996 (biceps ≈ 35 mm at 60°, brachialis ≈ 20 mm at 60°,
  // brachioradialis ≈ 38 mm at 60°, triceps ≈ −22 mm, anconeus ≈ −8 mm). PCSA from DESIGN.md.
  g.muscles = {
      {"anconeus", "an", MuscleRole::extensor, 200.0, 27.0, {-15.0, 5.0}, {-15.0, -30.0}, 0.0},
      {"biceps", "bi", MuscleRole::flexor, 460.0, 116.0, {-5.85, 293.0}, {10.0, -48.0}, 0.0},
      {"brachialis", "ba", MuscleRole::flexor, 700.0, 86.0, {0.7, 116.5}, {8.0, -24.0}, 0.0},
      {"brachioradialis", "br", MuscleRole::flexor, 120.0, 173.0, {0.0, 55.0}, {18.0, -236.0}, 0.0},
      {"triceps", "tr", MuscleRole::extensor, 1490.0, 134.0, {-42.2, 283.7}, {-22.0, -20.0}, 22.0},
  };
  return g;
}

double ElbowGeometry::length(std::size_t m, double theta) const {
  const auto& mu = muscles.at(m);
  if (mu.wrap_radius_mm > 0.0)
    return (mu.origin - mu.insertion_extended).norm() + mu.wrap_radius_mm * theta;
  return (rotate(mu.insertion_extended, theta) - mu.origin).norm();
}

double ElbowGeometry::length_rate(std::size_t m, double theta) const {
  const auto& mu = muscles.at(m);
  if (mu.wrap_radius_mm > 0.0) return mu.wrap_radius_mm;
  const Eigen::Vector2d p = rotate(mu.insertion_extended, theta);
  const Eigen::Vector2d dp(-p.y(), p.x());  // d/dθ of R(θ) p0
  const Eigen::Vector2d d = p - mu.origin;
  return d.dot(dp) / d.norm();
}

namespace {
// Force (N) of muscle m at θ: the fibre's first Piola stress λ_C S^ff (S^ff in the mesh frame,
// as the FE arm's insertions transmit it) times its reference area.
double muscle_force(const ElbowGeometry& g, std::size_t m, double prestretch,
                    const fe::MaterialParameters& p, double activation, double theta) {
  const auto& mu = g.muscles[m];
  const double lambda_C =
      1.0 + (g.length(m, theta) - g.length(m, rad(g.theta_ini_deg))) / mu.fibre_length_mm;
  return mu.pcsa_mm2 * lambda_C * fe::fibre_stress(p, lambda_C, {prestretch, activation});
}

std::vector<double> role_activation(const ElbowGeometry& g, MuscleRole role) {
  std::vector<double> a(g.muscles.size(), 0.0);
  for (std::size_t m = 0; m < a.size(); ++m) a[m] = g.muscles[m].role == role ? 1.0 : 0.0;
  return a;
}
}  // namespace

double elbow_moment(const ElbowGeometry& g, const std::vector<double>& prestretch,
                    const fe::MaterialParameters& p, const std::vector<double>& activation,
                    double theta, double applied_moment, bool gravity) {
  double moment = applied_moment;
  for (std::size_t m = 0; m < g.muscles.size(); ++m)
    moment -= muscle_force(g, m, prestretch[m], p, activation[m], theta) * g.length_rate(m, theta);
  if (gravity) moment -= g.forearm_mass_t * g.gravity_mm_s2 * g.forearm_com_mm * std::sin(theta);
  // The olecranon and the soft tissue in front of the elbow stop the joint (paper 2.3.1).
  if (theta > rad(g.theta_max_deg)) moment -= g.stop_stiffness_Nmm_per_rad * (theta - rad(g.theta_max_deg));
  if (theta < rad(g.theta_min_deg)) moment -= g.stop_stiffness_Nmm_per_rad * (theta - rad(g.theta_min_deg));
  return moment;
}

ProtocolResult run_protocol(const ElbowGeometry& g, const std::vector<double>& prestretch,
                            const fe::MaterialParameters& p) {
  if (prestretch.size() != g.muscles.size())
    throw std::invalid_argument("line-of-action elbow: " + std::to_string(prestretch.size()) +
                                " pre-stretches for " + std::to_string(g.muscles.size()) + " muscles");
  const std::vector<double> passive(g.muscles.size(), 0.0);
  const auto extensors = role_activation(g, MuscleRole::extensor);
  const auto flexors = role_activation(g, MuscleRole::flexor);
  auto forces = [&](const std::vector<double>& a, double theta) {
    std::vector<double> f(g.muscles.size());
    for (std::size_t m = 0; m < f.size(); ++m) f[m] = muscle_force(g, m, prestretch[m], p, a[m], theta);
    return f;
  };
  auto settle = [&](const std::vector<double>& a, double applied, bool gravity, double from) {
    return follow_to_equilibrium(
        [&](double t) { return elbow_moment(g, prestretch, p, a, t, applied, gravity); }, from);
  };

  ProtocolResult r;
  const double ini = rad(g.theta_ini_deg);
  r.theta_ini = g.theta_ini_deg;
  // LS-1: pre-stretch alone moves the arm.
  const double ls1 = settle(passive, 0.0, false, ini);
  r.theta_ls1 = deg(ls1);
  r.steps.push_back({"LS-1 pre-stretch", r.theta_ls1, forces(passive, ls1)});
  // LS-2: the elbow moment that holds the arm at Θ_ini, kept applied from here on.
  r.elbow_moment_Nmm = -elbow_moment(g, prestretch, p, passive, ini, 0.0, false);
  r.steps.push_back({"LS-2 elbow moment", g.theta_ini_deg, forces(passive, ini)});
  // LS-3: gravity.
  const double ls3 = settle(passive, r.elbow_moment_Nmm, true, ini);
  r.theta_ls3 = deg(ls3);
  r.steps.push_back({"LS-3 gravity", r.theta_ls3, forces(passive, ls3)});
  // LS-4: extensors fully active.
  const double ex = settle(extensors, r.elbow_moment_Nmm, true, ls3);
  r.theta_ex = deg(ex);
  r.steps.push_back({"LS-4 extensors", r.theta_ex, forces(extensors, ex)});
  // LS-5: extensors off: the law has a potential, so the arm returns to the LS-3 state.
  const double ls5 = settle(passive, r.elbow_moment_Nmm, true, ex);
  r.steps.push_back({"LS-5 extensors off", deg(ls5), forces(passive, ls5)});
  // LS-6: flexors fully active.
  const double fl = settle(flexors, r.elbow_moment_Nmm, true, ls5);
  r.theta_fl = deg(fl);
  r.steps.push_back({"LS-6 flexors", r.theta_fl, forces(flexors, fl)});
  // LS-7: flexion ratio, rotations measured from Θ_ini (paper eqs. 11-12).
  r.flexion = r.theta_fl - r.theta_ini;
  r.extension = r.theta_ini - r.theta_ex;
  r.rom = r.flexion + r.extension;
  r.r = r.flexion / r.rom;
  return r;
}

fe_backend::NamedValues ProtocolResult::responses() const {
  fe_backend::NamedValues out{{"theta_ls1", theta_ls1}, {"M_E", elbow_moment_Nmm},         {"theta_ls3", theta_ls3},
                              {"theta_ex", theta_ex},   {"theta_fl", theta_fl}, {"flexion", flexion},
                              {"extension", extension}, {"rom", rom},           {"r", r}};
  return out;
}

LineOfActionBackend::LineOfActionBackend(fe::FibreStressFrame frame)
    : geometry_(ElbowGeometry::standard()), muscle_(fe::MaterialParameters::muscle()) {
  muscle_.fibre_frame = frame;
}

std::string LineOfActionBackend::name() const {
  if (muscle_.fibre_frame == fe::FibreStressFrame::unstretched) return "analytic:elbow-line";
  return std::string("analytic:elbow-line:fibre-frame=") + fe::to_string(muscle_.fibre_frame);
}

std::vector<doe::Variable> LineOfActionBackend::variables() const {
  std::vector<doe::Variable> v;
  for (const auto& m : geometry_.muscles) v.push_back({m.key, 0.05, 0.45});  // paper Table 5
  return v;
}

std::vector<std::string> LineOfActionBackend::responses() const {
  return {"theta_ls1", "M_E", "theta_ls3", "theta_ex", "theta_fl", "flexion", "extension", "rom", "r"};
}

fe_backend::Evaluation LineOfActionBackend::evaluate(const fe_backend::NamedValues& point) {
  const auto start = std::chrono::steady_clock::now();
  fe_backend::Evaluation e;
  std::vector<double> prestretch;
  for (const auto& m : geometry_.muscles) {
    const auto it = point.find(m.key);
    if (it == point.end()) {
      e.status = fe_backend::Status::failed;
      e.message = "no pre-stretch given for muscle '" + m.key + "' (" + m.name + ")";
      return e;
    }
    prestretch.push_back(it->second);
  }
  try {
    const auto result = run_protocol(geometry_, prestretch, muscle_);
    e.responses = result.responses();
    for (const auto& s : result.steps) {
      nlohmann::json step{{"name", s.name}, {"theta", s.theta_deg}};
      for (std::size_t m = 0; m < s.muscle_force_N.size(); ++m)
        step["force_N"][geometry_.muscles[m].key] = s.muscle_force_N[m];
      e.diagnostics["steps"].push_back(step);
    }
  } catch (const std::exception& ex) {
    e.status = fe_backend::Status::failed;
    e.message = ex.what();
  }
  e.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return e;
}

}  // namespace prestretch::arm
