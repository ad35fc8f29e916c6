// Problem files: a valid file gives the problem it describes (and solves); every kind of bad input
// gives one error naming the file, line and key.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <utility>

#include "fe_backend/fe/mesh.hpp"
#include "fe_backend/fe/problem_file.hpp"

using namespace prestretch::fe;

namespace {

const std::string kValid = R"(
[mesh]
generator = "box"
lower = [0.0, 0.0, 0.0]
upper = [10.0, 2.0, 2.0]
divisions = [4, 1, 1]
volume_averaging = "nodal"

[[region]]
name = "solid"
preset = "tendon"
C1 = 0.05
fibre = [1.0, 0.0, 0.0]

[[dirichlet]]
set = "xmin"

[[traction]]
set = "xmax"
traction = [0.01, 0.0, 0.0]

[[step]]
name = "pull"
increments = 2
traction_scale = 1.0
[step.fibre.solid]
prestretch = 0.01

[solver]
residual_tolerance = 1e-9
reuse_factorization = true
max_hinge_step_deg = 2.5
max_turn_per_increment_deg = 1.5
pseudo_transient_decay = 0.8
crawl_window = 12
forcing_max = 0.001
shifted_after_indefinite = 1
regularize_pivots = true
max_regularized_pivots = 8
assembly_threads = 2
divergence_factor = 50.0
tangent_predictor = false
retry_from_last_equilibrium = false
secant_attempt_iterations = 7
energy_line_search = 0.5
stall_acceptance = 3.0
chord_below = 20.0
moment_lever = 12.5
)";

std::string error_of(const std::string& text) {
  try {
    parse_problem(text, "p.toml");
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return s.replace(at, from.size(), to);
}

}  // namespace

TEST(FeProblemFile, ValidFileDescribesAndSolves) {
  const ProblemFile f = parse_problem(kValid, "p.toml");
  ASSERT_EQ(f.problem.regions.size(), 1u);
  EXPECT_DOUBLE_EQ(f.problem.regions[0].material.C1, 0.05);                        // override
  EXPECT_DOUBLE_EQ(f.problem.regions[0].material.C3, MaterialParameters::tendon().C3);   // preset
  EXPECT_EQ(f.problem.mesh.num_tets(), 4 * 6);
  EXPECT_EQ(f.problem.volume_averaging, VolumeAveraging::nodal);
  EXPECT_EQ(parse_problem(replace(kValid, "volume_averaging = \"nodal\"\n", ""), "p.toml")
                .problem.volume_averaging,
            Problem{}.volume_averaging);
  ASSERT_EQ(f.problem.steps.size(), 1u);
  EXPECT_EQ(f.problem.steps[0].increments, 2);
  EXPECT_DOUBLE_EQ(f.problem.steps[0].fibre.at("solid").prestretch, 0.01);
  EXPECT_DOUBLE_EQ(f.options.residual_tolerance, 1e-9);
  EXPECT_TRUE(f.options.reuse_factorization);
  EXPECT_NEAR(f.options.max_hinge_step, 2.5 * M_PI / 180.0, 1e-15);
  EXPECT_NEAR(f.options.max_turn_per_increment, 1.5 * M_PI / 180.0, 1e-15);
  EXPECT_DOUBLE_EQ(f.options.pseudo_transient_decay, 0.8);
  EXPECT_EQ(f.options.crawl_window, 12);
  EXPECT_DOUBLE_EQ(f.options.forcing_max, 0.001);
  EXPECT_EQ(f.options.shifted_after_indefinite, 1);
  EXPECT_TRUE(f.options.regularize_pivots);
  EXPECT_EQ(f.options.max_regularized_pivots, 8);
  EXPECT_EQ(f.options.assembly_threads, 2);
  EXPECT_DOUBLE_EQ(f.options.divergence_factor, 50.0);
  EXPECT_DOUBLE_EQ(f.options.energy_line_search, 0.5);
  EXPECT_DOUBLE_EQ(f.options.stall_acceptance, 3.0);
  EXPECT_DOUBLE_EQ(f.options.chord_below, 20.0);
  EXPECT_DOUBLE_EQ(f.options.moment_lever, 12.5);
  EXPECT_FALSE(f.options.tangent_predictor);
  EXPECT_TRUE(SolverOptions{}.tangent_predictor);
  EXPECT_FALSE(f.options.retry_from_last_equilibrium);
  EXPECT_TRUE(SolverOptions{}.retry_from_last_equilibrium);
  EXPECT_EQ(f.options.secant_attempt_iterations, 7);
  const SolveSummary s = solve(f.problem, f.options);
  ASSERT_TRUE(s.converged) << s.report();
  // Total reaction balances the applied traction: 0.01 MPa on 2 x 2 mm².
  EXPECT_NEAR(s.steps[0].reaction_force.at("xmin").x(), -0.04, 1e-9);
}

// A bar held at both ends with a pre-stretched fibre along it stays undeformed (the fibre stress
// is uniform and puts no traction on the sides), so the end reaction is the fibre term's S^ff
// times the section: eq. 4 at λ_s = 1 + ε in the mesh frame, (1 + ε)² times that in the
// unstretched one (λ_C = 1).
TEST(FeProblemFile, FibreFrameSetsTheHeldBarsReaction) {
  const double eps = 0.04;
  const auto t = MaterialParameters::tendon();
  const double S = t.C3 * (std::pow(1.0 + eps, t.C4) - 1.0) / ((1.0 + eps) * (1.0 + eps));
  std::string held = replace(kValid, "[[traction]]\nset = \"xmax\"\ntraction = [0.01, 0.0, 0.0]\n",
                             "[[dirichlet]]\nset = \"xmax\"\n");
  held = replace(held, "prestretch = 0.01", "prestretch = 0.04");
  for (const char* frame : {"mesh", "unstretched"}) {
    const std::string text = replace(held, "C1 = 0.05", std::string("C1 = 0.05\nfibre_frame = \"") + frame + "\"");
    const ProblemFile f = parse_problem(text, "p.toml");
    const bool unstretched = std::string(frame) == "unstretched";
    EXPECT_EQ(f.problem.regions[0].material.fibre_frame,
              unstretched ? FibreStressFrame::unstretched : FibreStressFrame::mesh);
    const SolveSummary s = solve(f.problem, f.options);
    ASSERT_TRUE(s.converged) << s.report();
    const double expected = 4.0 * S * (unstretched ? (1.0 + eps) * (1.0 + eps) : 1.0);   // 2 x 2 mm²
    EXPECT_NEAR(std::abs(s.steps[0].reaction_force.at("xmin").x()), expected, 1e-9 * expected) << frame;
  }
  EXPECT_NE(error_of(replace(kValid, "C1 = 0.05", "C1 = 0.05\nfibre_frame = \"cauchy\""))
                .find("fibre_frame must be \"mesh\" or \"unstretched\", not \"cauchy\""),
            std::string::npos);
}

TEST(FeProblemFile, UnknownKeyNamesKeyAndLine) {
  const std::string e = error_of(replace(kValid, "C1 = 0.05", "C1 = 0.05\nstifness = 3"));
  EXPECT_NE(e.find("p.toml:13"), std::string::npos) << e;
  EXPECT_NE(e.find("stifness"), std::string::npos) << e;
}

TEST(FeProblemFile, NonPositiveParameterNamesIt) {
  const std::string e = error_of(replace(kValid, "C1 = 0.05", "C1 = -0.05"));
  EXPECT_NE(e.find("p.toml:12"), std::string::npos) << e;
  EXPECT_NE(e.find("C1"), std::string::npos) << e;
  EXPECT_NE(e.find("positive"), std::string::npos) << e;
}

TEST(FeProblemFile, MissingGroupsAndRegionsAreNamed) {
  std::string e = error_of(replace(kValid, "set = \"xmin\"", "set = \"origin\""));
  EXPECT_NE(e.find("origin"), std::string::npos) << e;
  EXPECT_NE(e.find("p.toml:16"), std::string::npos) << e;
  e = error_of(replace(kValid, "name = \"solid\"", "name = \"belly\""));
  EXPECT_NE(e.find("belly"), std::string::npos) << e;
  EXPECT_NE(e.find("solid"), std::string::npos) << e;   // lists the regions there are
  e = error_of(replace(kValid, "[step.fibre.solid]", "[step.fibre.bone]"));
  EXPECT_NE(e.find("bone"), std::string::npos) << e;
  e = error_of(replace(kValid, "set = \"xmax\"", "set = \"top\""));
  EXPECT_NE(e.find("top"), std::string::npos) << e;
}

TEST(FeProblemFile, OtherBadInput) {
  EXPECT_NE(error_of(replace(kValid, "fibre = [1.0, 0.0, 0.0]", "fibre = [0.0, 0.0, 0.0]"))
                .find("zero length"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "increments = 2", "increments = 0")).find("increments"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "preset = \"tendon\"", "preset = \"bone\"")).find("preset"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "[[step]]", "[[step]]\nhinge_moment = 3.0")).find("hinge"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "pseudo_transient_decay = 0.8", "pseudo_transient_decay = 1.5"))
                .find("pseudo_transient_decay must be in (0, 1]"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "crawl_window = 12", "crawl_window = -1"))
                .find("crawl_window must be >= 0"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "forcing_max = 0.001", "forcing_max = 1.0"))
                .find("p.toml:36: [solver].forcing_max must be in [0, 1)"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "shifted_after_indefinite = 1", "shifted_after_indefinite = -2"))
                .find("[solver].shifted_after_indefinite must be >= 0"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "max_regularized_pivots = 8", "max_regularized_pivots = 0"))
                .find("p.toml:39: [solver].max_regularized_pivots must be >= 1"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "energy_line_search = 0.5", "energy_line_search = -1"))
                .find("p.toml:45: [solver].energy_line_search must be >= 0"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "stall_acceptance = 3.0", "stall_acceptance = 0.5"))
                .find("p.toml:46: [solver].stall_acceptance must be >= 1 (0: off)"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "chord_below = 20.0", "chord_below = -1.0"))
                .find("p.toml:47: [solver].chord_below must be >= 0 (0: off)"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "moment_lever = 12.5", "moment_lever = 0.0"))
                .find("p.toml:48: [solver].moment_lever must be positive (got 0)"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "assembly_threads = 2", "assembly_threads = -1"))
                .find("[solver].assembly_threads must be >= 0"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "secant_attempt_iterations = 7", "secant_attempt_iterations = -1"))
                .find("[solver].secant_attempt_iterations must be >= 0"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "divergence_factor = 50.0", "divergence_factor = 0.5"))
                .find("[solver].divergence_factor must be > 1 (0: off)"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "volume_averaging = \"nodal\"", "volume_averaging = \"hex\""))
                .find("p.toml:7: [mesh].volume_averaging must be \"nodal\" or \"patch\", not \"hex\""),
            std::string::npos);
  EXPECT_NE(error_of("[mesh\n").find("p.toml:1"), std::string::npos);   // TOML syntax
  EXPECT_NE(error_of(replace(kValid, "generator = \"box\"", "file = \"missing.msh\"\nx = 1"))
                .find("in [mesh]"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "generator = \"box\"\nlower = [0.0, 0.0, 0.0]\nupper = [10.0, 2.0, 2.0]\ndivisions = [4, 1, 1]",
                             "file = \"missing.msh\""))
                .find("missing.msh"),
            std::string::npos);
  EXPECT_NE(error_of(replace(kValid, "[[step]]\nname = \"pull\"\nincrements = 2\ntraction_scale = 1.0\n[step.fibre.solid]\nprestretch = 0.01\n", ""))
                .find("[[step]]"),
            std::string::npos);
}

// The spindle generator with its section profile; a profile it does not know names the line.
TEST(FeProblemFile, HingeTakesTheFollowingFramesLength) {
  const std::string hinged = replace(kValid, "[[traction]]", R"([hinge]
set = "xmax"
axis_point = [12.0, 5.0, 1.0]
axis_direction = [0.0, 0.0, 1.0]
follow_length = 4.5

[[traction]])");
  const Problem p = parse_problem(hinged, "p.toml").problem;
  ASSERT_TRUE(p.hinge.has_value());
  EXPECT_EQ(p.hinge->follow_length, 4.5);
  EXPECT_EQ(parse_problem(replace(hinged, "follow_length = 4.5\n", ""), "p.toml").problem.hinge->follow_length, 0.0);
  EXPECT_NE(error_of(replace(hinged, "follow_length = 4.5", "follow_length = -1.0"))
                .find("p.toml:22: [hinge].follow_length must be >= 0"),
            std::string::npos)
      << error_of(replace(hinged, "follow_length = 4.5", "follow_length = -1.0"));
}

TEST(FeProblemFile, SpindleGeneratorTakesTheSectionProfile) {
  std::string spindle = R"([mesh]
generator = "spindle"
refinement = 0.6
profile = "kept-belly"
)";
  for (const auto& [region, preset] : {std::pair{"tendon_proximal", "tendon"}, {"transition_proximal", "transition"},
                                       {"belly", "muscle"}, {"transition_distal", "transition"},
                                       {"tendon_distal", "tendon"}})
    spindle += std::string("[[region]]\nname = \"") + region + "\"\npreset = \"" + preset +
               "\"\nfibre = [0.0, 0.0, 1.0]\n";
  spindle += R"([[dirichlet]]
set = "origin"

[[step]]
name = "prestretch"
[step.fibre.belly]
prestretch = 0.1
)";
  SpindleOptions o;
  o.refinement = 0.6;
  o.profile = SpindleProfile::kept_belly;
  const Mesh expected = spindle_mesh(o);
  const ProblemFile f = parse_problem(spindle, "p.toml");
  EXPECT_EQ(f.problem.mesh.num_tets(), expected.num_tets());
  ASSERT_EQ(f.problem.mesh.num_nodes(), expected.num_nodes());
  EXPECT_TRUE(f.problem.mesh.nodes == expected.nodes);
  o.profile = SpindleProfile::fusiform;
  EXPECT_EQ(parse_problem(replace(spindle, "profile = \"kept-belly\"\n", ""), "p.toml").problem.mesh.num_tets(),
            spindle_mesh(o).num_tets());
  EXPECT_NE(error_of(replace(spindle, "profile = \"kept-belly\"", "profile = \"round\""))
                .find("p.toml:4: [mesh].profile must be \"fusiform\" or \"kept-belly\", not \"round\""),
            std::string::npos);
}
