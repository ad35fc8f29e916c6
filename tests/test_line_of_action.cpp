#include <gtest/gtest.h>

#include <cmath>

#include "fe_backend/arm/line_of_action.hpp"
#include "fe_backend/registry.hpp"

using namespace prestretch;
using namespace prestretch::arm;

namespace {
constexpr double kPi = 3.14159265358979323846;
double rad(double d) { return d * kPi / 180.0; }
const std::vector<double> kPaperOptimum{0.41137, 0.1574, 0.35413, 0.19412, 0.4252};  // paper Table 6
}  // namespace

TEST(LineOfAction, LengthRateIsTheDerivativeOfLength) {
  const auto g = ElbowGeometry::standard();
  for (std::size_t m = 0; m < g.muscles.size(); ++m)
    for (double d : {0.0, 45.0, 62.1, 100.0, 140.0}) {
      const double h = 1e-6, t = rad(d);
      const double fd = (g.length(m, t + h) - g.length(m, t - h)) / (2 * h);
      EXPECT_NEAR(g.length_rate(m, t), fd, 1e-6) << g.muscles[m].name << " at " << d;
    }
}

TEST(LineOfAction, MomentArmsMatchTheAnatomy) {
  // DESIGN.md / Pigeon et al. 1996 at 60° flexion; the synthetic geometry is within a few mm.
  const auto g = ElbowGeometry::standard();
  const double t = rad(60.0);
  EXPECT_NEAR(g.moment_arm(0, t), -8.0, 2.0);   // anconeus
  EXPECT_NEAR(g.moment_arm(1, t), 40.0, 5.0);   // biceps: 35 at 60°, 47 at 90°
  EXPECT_NEAR(g.moment_arm(1, rad(90.0)), 47.0, 3.0);
  EXPECT_NEAR(g.moment_arm(2, t), 21.0, 3.0);   // brachialis
  EXPECT_NEAR(g.moment_arm(3, t), 41.0, 4.0);   // brachioradialis
  EXPECT_NEAR(g.moment_arm(4, t), -22.0, 1e-12);  // triceps wraps at constant radius
}

TEST(LineOfAction, ReportedAnglesAreEquilibria) {
  const auto g = ElbowGeometry::standard();
  const auto p = fe::MaterialParameters::muscle();
  const auto r = run_protocol(g, kPaperOptimum, p);
  const std::vector<double> none(5, 0.0), ext{1, 0, 0, 0, 1}, flex{0, 1, 1, 1, 0};
  // Net moment vanishes at each step's angle (scale: gravity moment ≈ 2.7e3 N·mm).
  EXPECT_NEAR(elbow_moment(g, kPaperOptimum, p, none, rad(r.theta_ls1), 0.0, false), 0.0, 1e-6);
  EXPECT_NEAR(elbow_moment(g, kPaperOptimum, p, none, rad(r.theta_ini), r.elbow_moment_Nmm, false), 0.0, 1e-9);
  EXPECT_NEAR(elbow_moment(g, kPaperOptimum, p, none, rad(r.theta_ls3), r.elbow_moment_Nmm, true), 0.0, 1e-6);
  EXPECT_NEAR(elbow_moment(g, kPaperOptimum, p, ext, rad(r.theta_ex), r.elbow_moment_Nmm, true), 0.0, 1e-6);
  EXPECT_NEAR(elbow_moment(g, kPaperOptimum, p, flex, rad(r.theta_fl), r.elbow_moment_Nmm, true), 0.0, 1e-6);
  // Eqs. 11-12.
  EXPECT_NEAR(r.r, (r.theta_fl - 62.1) / (r.theta_fl - r.theta_ex), 1e-12);
  EXPECT_NEAR(r.rom, r.theta_fl - r.theta_ex, 1e-12);
}

TEST(LineOfAction, Physiology) {
  const auto g = ElbowGeometry::standard();
  const auto r = run_protocol(g, kPaperOptimum);
  EXPECT_LT(r.theta_ls3, r.theta_ini);   // gravity alone extends with the humerus vertical
  EXPECT_LT(r.theta_ex, r.theta_ls3);    // extensors extend
  EXPECT_GT(r.theta_fl, r.theta_ini);    // flexors flex
  // Magnitudes of DESIGN.md's plausibility check (Θ_Ex ≈ −20°, Θ_Fl ≈ 96°, M_E ≈ 970 N·mm, r ≈ 0.30).
  EXPECT_GT(r.theta_fl, 70.0);
  EXPECT_LT(r.theta_fl, 110.0);
  EXPECT_LT(r.theta_ex, 0.0);
  EXPECT_GT(r.elbow_moment_Nmm, 200.0);
  EXPECT_LT(r.elbow_moment_Nmm, 2000.0);
  EXPECT_GT(r.r, 0.15);
  EXPECT_LT(r.r, 0.45);
  // The biceps sits on the ascending limb: more pre-stretch, more flexion.
  auto more = kPaperOptimum;
  more[1] += 0.1;
  EXPECT_GT(run_protocol(g, more).theta_fl, r.theta_fl);
  // The antagonist's passive force rises as it is stretched: triceps at LS-6 vs LS-3.
  EXPECT_GT(r.steps[5].muscle_force_N[4], r.steps[2].muscle_force_N[4]);
}

// In the unstretched frame the passive force of a fibre at Θ_ini (λ_C = 1, λ_s = 1 + ε) is its
// Cauchy stress times PCSA, C3 ((1 + ε)^C4 − 1) PCSA (eq. 4 times λ_s²), so M_E is that sum of
// forces times moment arms; in the mesh frame it is eq. 4 itself, smaller by λ_s².
TEST(LineOfAction, UnstretchedFrameElbowMomentIsTheCauchyForcesMoment) {
  const auto g = ElbowGeometry::standard();
  for (auto frame : {fe::FibreStressFrame::mesh, fe::FibreStressFrame::unstretched}) {
    auto p = fe::MaterialParameters::muscle();
    p.fibre_frame = frame;
    double expected = 0.0;
    for (std::size_t m = 0; m < g.muscles.size(); ++m) {
      const double ls = 1.0 + kPaperOptimum[m];
      const double cauchy = p.C3 * (std::pow(ls, p.C4) - 1.0);
      const double force = g.muscles[m].pcsa_mm2 * (frame == fe::FibreStressFrame::mesh ? cauchy / (ls * ls) : cauchy);
      expected += force * g.length_rate(m, rad(g.theta_ini_deg));
    }
    EXPECT_NEAR(run_protocol(g, kPaperOptimum, p).elbow_moment_Nmm, expected, 1e-9 * std::abs(expected))
        << fe::to_string(frame);
  }
}

// DESIGN.md's plausibility numbers for the line-of-action elbow at the paper's optimum (Θ_Ex ≈ −20°,
// Θ_Fl ≈ 96°, M_E ≈ 970 N·mm, r ≈ 0.30; r about 0.15-0.70 over the box) are met by the
// unstretched frame: M_E within 5 %, where the mesh frame gives less than half of it.
TEST(LineOfAction, UnstretchedFrameMeetsTheDesignPlausibilityNumbers) {
  const auto g = ElbowGeometry::standard();
  auto p = fe::MaterialParameters::muscle();
  const auto mesh = run_protocol(g, kPaperOptimum, p);
  p.fibre_frame = fe::FibreStressFrame::unstretched;
  const auto fibre = run_protocol(g, kPaperOptimum, p);
  EXPECT_NEAR(fibre.elbow_moment_Nmm, 970.0, 0.05 * 970.0);
  EXPECT_LT(mesh.elbow_moment_Nmm, 0.5 * 970.0);
  EXPECT_NEAR(fibre.theta_fl, 96.0, 5.0);
  EXPECT_NEAR(fibre.r, 0.30, 0.03);
  // Both directions move farther than in the mesh frame: every fibre force grows by (λ_s/λ_C)².
  EXPECT_GT(fibre.theta_fl, mesh.theta_fl + 5.0);
  EXPECT_LT(fibre.theta_ex, mesh.theta_ex);
  // Through the registry: the backend's default since model revision 2, and the mesh frame by name.
  const fe_backend::NamedValues optimum{{"an", 0.41137}, {"bi", 0.1574}, {"ba", 0.35413}, {"br", 0.19412}, {"tr", 0.4252}};
  for (const char* spec : {"analytic:elbow-line", "analytic:elbow-line:fibre-frame=unstretched"}) {
    auto backend = fe_backend::make_backend(spec);
    EXPECT_EQ(backend->name(), "analytic:elbow-line");
    const auto e = backend->evaluate(optimum);
    ASSERT_EQ(e.status, fe_backend::Status::ok) << e.message;
    EXPECT_EQ(e.responses.at("r"), fibre.r);
  }
  auto in_mesh_frame = fe_backend::make_backend("analytic:elbow-line:fibre-frame=mesh");
  EXPECT_EQ(in_mesh_frame->name(), "analytic:elbow-line:fibre-frame=mesh");
  EXPECT_EQ(in_mesh_frame->evaluate(optimum).responses.at("r"), mesh.r);
  try {
    fe_backend::make_backend("analytic:elbow-line:fibre-frame=cauchy");
    ADD_FAILURE() << "no error";
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("mesh or unstretched, not 'cauchy'"), std::string::npos) << ex.what();
  }
  EXPECT_THROW(fe_backend::make_backend("analytic:elbow-line:frame=mesh"), std::invalid_argument);
}

TEST(LineOfAction, BackendRangeContainsTheTarget) {
  LineOfActionBackend backend;
  ASSERT_EQ(backend.variables().size(), 5u);
  double lo = 1.0, hi = 0.0;
  // A coarse 3^5 grid of the design box: the measured r̃ = 0.519 must lie inside the range.
  for (int i = 0; i < 243; ++i) {
    fe_backend::NamedValues point;
    int code = i;
    for (const auto& v : backend.variables()) {
      point[v.name] = v.lower + (v.upper - v.lower) * 0.5 * (code % 3);
      code /= 3;
    }
    const auto e = backend.evaluate(point);
    ASSERT_EQ(e.status, fe_backend::Status::ok) << e.message;
    lo = std::min(lo, e.responses.at("r"));
    hi = std::max(hi, e.responses.at("r"));
  }
  EXPECT_LT(lo, 0.519 - 0.1);
  EXPECT_GT(hi, 0.519);
  const auto missing = backend.evaluate({{"an", 0.1}});
  EXPECT_EQ(missing.status, fe_backend::Status::failed);
  EXPECT_NE(missing.message.find("bi"), std::string::npos);
}

TEST(LineOfAction, ReachableThroughMakeBackend) {
  auto backend = fe_backend::make_backend("analytic:elbow-line");
  ASSERT_EQ(backend->name(), "analytic:elbow-line");
  const auto e = backend->evaluate({{"an", 0.41137}, {"bi", 0.1574}, {"ba", 0.35413}, {"br", 0.19412}, {"tr", 0.4252}});
  ASSERT_EQ(e.status, fe_backend::Status::ok) << e.message;
  auto unstretched = fe::MaterialParameters::muscle();
  unstretched.fibre_frame = fe::FibreStressFrame::unstretched;
  EXPECT_NEAR(e.responses.at("r"), run_protocol(ElbowGeometry::standard(), kPaperOptimum, unstretched).r, 1e-15);
  EXPECT_THROW(fe_backend::make_backend("arm:nonsense-level"), std::invalid_argument);
}
