// Options of the `arm` backend spec: every key reaches the protocol options, and malformed specs
// are rejected with a message naming the item.
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "fe_backend/arm/arm_backend.hpp"

using namespace prestretch::arm;

namespace {

std::string error_of(const std::string& spec) {
  try {
    parse_arm_backend_options(spec);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(ArmBackendOptions, EveryKeyReachesTheProtocol) {
  const ArmBackendOptions o =
      parse_arm_backend_options(
          "medium,rtol=1e-7,atol=0.05,pieces=4,increments=6,contact_k=250,no-bands,no-muscle-contact,"
          "max_hinge_step_deg=3,max_turn_deg=0,contact_smoothing=0.1,pt_decay=0.7,crawl=7,volumes=patch,ls5-path,no-predictor,"
          "muscle_contact_k=150,slave-contact-tangent,regularized-pivots,follow_mm=45,energy_ls=0.5,gravity_increments=12,"
          "follow_past_elbow_mm=30,stall_acceptance=3,moment_lever=5");
  EXPECT_EQ(o.level, MeshLevel::medium);
  EXPECT_DOUBLE_EQ(o.protocol.solver.residual_tolerance, 1e-7);
  EXPECT_DOUBLE_EQ(o.protocol.solver.absolute_residual_tolerance, 0.05);
  EXPECT_NEAR(o.protocol.solver.max_hinge_step, 3.0 * M_PI / 180.0, 1e-15);
  EXPECT_EQ(o.protocol.solver.max_turn_per_increment, 0.0);
  EXPECT_NEAR(parse_arm_backend_options("coarse,max_turn_deg=2").protocol.solver.max_turn_per_increment,
              2.0 * M_PI / 180.0, 1e-15);
  EXPECT_NEAR(parse_arm_backend_options("coarse").protocol.solver.max_turn_per_increment,
              1.5 * M_PI / 180.0, 1e-15);
  EXPECT_DOUBLE_EQ(o.protocol.contact_smoothing, 0.1);
  EXPECT_DOUBLE_EQ(o.protocol.solver.pseudo_transient_decay, 0.7);
  EXPECT_EQ(o.protocol.solver.crawl_window, 7);
  EXPECT_EQ(o.protocol.volume_averaging, prestretch::fe::VolumeAveraging::patch);
  EXPECT_FALSE(o.protocol.ls5_from_ls3);
  EXPECT_FALSE(o.protocol.solver.tangent_predictor);
  EXPECT_TRUE(parse_arm_backend_options("coarse").protocol.ls5_from_ls3);
  EXPECT_EQ(o.protocol.activation_pieces, 4);
  EXPECT_EQ(o.protocol.increments, 6);
  EXPECT_DOUBLE_EQ(o.protocol.contact_stiffness, 250.0);
  EXPECT_DOUBLE_EQ(o.protocol.muscle_contact_stiffness, 150.0);
  EXPECT_FALSE(o.protocol.exact_contact_tangent);
  EXPECT_TRUE(o.protocol.solver.regularize_pivots);
  EXPECT_FALSE(parse_arm_backend_options("coarse,regularized-pivots,uniform-shift").protocol.solver.regularize_pivots);
  EXPECT_DOUBLE_EQ(o.protocol.follow_length_mm, 45.0);
  EXPECT_DOUBLE_EQ(o.protocol.follow_past_elbow_mm, 30.0);
  EXPECT_DOUBLE_EQ(o.protocol.solver.energy_line_search, 0.5);
  EXPECT_EQ(o.protocol.gravity_increments, 12);
  EXPECT_DOUBLE_EQ(o.protocol.solver.stall_acceptance, 3.0);
  EXPECT_DOUBLE_EQ(o.protocol.solver.moment_lever, 5.0);
  EXPECT_FALSE(o.protocol.bands);
  EXPECT_FALSE(o.protocol.muscle_contact);
  EXPECT_TRUE(o.protocol.contact);
}

TEST(ArmBackendOptions, ExactSectionsAreAMeshOption) {
  EXPECT_FALSE(parse_arm_backend_options("coarse").exact_sections);
  EXPECT_TRUE(parse_arm_backend_options("coarse,exact-sections").exact_sections);
  EXPECT_NE(error_of("mesh=arm.msh,exact-sections").find("exact-sections applies to the built-in meshes"),
            std::string::npos);
}

TEST(ArmBackendOptions, DefaultsAreTheProtocolDefaults) {
  const ArmBackendOptions o = parse_arm_backend_options("");
  const ProtocolOptions defaults;
  EXPECT_EQ(o.level, MeshLevel::coarse);
  EXPECT_EQ(o.protocol.activation_pieces, defaults.activation_pieces);
  EXPECT_EQ(o.protocol.volume_averaging, defaults.volume_averaging);
  EXPECT_DOUBLE_EQ(o.protocol.solver.absolute_residual_tolerance,
                   defaults.solver.absolute_residual_tolerance);
  // Model revision 2 (arm_model_revision).
  EXPECT_EQ(o.protocol.fibre_frame, prestretch::fe::FibreStressFrame::unstretched);
  EXPECT_DOUBLE_EQ(o.protocol.contact_stiffness, 400.0);
  EXPECT_TRUE(o.protocol.exact_contact_tangent);
  EXPECT_TRUE(o.protocol.solver.regularize_pivots);   // the arm's default since 2026-12-21
  EXPECT_DOUBLE_EQ(o.protocol.follow_length_mm, 60.0);
  EXPECT_EQ(parse_arm_backend_options("follow_mm=0").protocol.follow_length_mm, 0.0);
  EXPECT_DOUBLE_EQ(o.protocol.follow_past_elbow_mm, 60.0);   // since the evening of 2026-12-21
  EXPECT_EQ(parse_arm_backend_options("follow_past_elbow_mm=0").protocol.follow_past_elbow_mm, 0.0);
  EXPECT_DOUBLE_EQ(o.protocol.solver.energy_line_search, 0.25);   // since 2026-12-21, docs/fe.md §4
  EXPECT_EQ(parse_arm_backend_options("energy_ls=0").protocol.solver.energy_line_search, 0.0);
  EXPECT_EQ(o.protocol.gravity_increments, 8);   // LS-3's first increments, since 2026-12-21
  EXPECT_DOUBLE_EQ(o.protocol.solver.stall_acceptance, 2.0);   // since the night of 2026-12-21
  EXPECT_EQ(parse_arm_backend_options("stall_acceptance=0").protocol.solver.stall_acceptance, 0.0);
  EXPECT_DOUBLE_EQ(o.protocol.solver.moment_lever, 10.0);   // since 2026-12-22 (FE core: 1)
  EXPECT_DOUBLE_EQ(prestretch::fe::SolverOptions{}.moment_lever, 1.0);
  EXPECT_EQ(arm_model_revision("coarse"),
            "arm model revision 2: fibre-frame=unstretched (was mesh), contact_k=400 (was 200)");
  EXPECT_EQ(arm_model_revision("fibre-frame=mesh,medium"), "arm model revision 2: contact_k=400 (was 200)");
  EXPECT_EQ(arm_model_revision("coarse,contact_k=400,fibre-frame=unstretched"), "");
}

TEST(ArmBackendOptions, BadItemsAreNamed) {
  EXPECT_NE(error_of("coarse,atol=0").find("atol must be > 0"), std::string::npos);
  EXPECT_NE(error_of("pieces=0").find("pieces must be >= 1"), std::string::npos);
  EXPECT_NE(error_of("muscle_contact_k=0").find("muscle_contact_k must be > 0"), std::string::npos);
  EXPECT_NE(error_of("contact_smoothing=-1").find("contact_smoothing must be >= 0"), std::string::npos);
  EXPECT_NE(error_of("max_hinge_step_deg=-2").find("max_hinge_step_deg must be >= 0"), std::string::npos);
  EXPECT_NE(error_of("max_turn_deg=-1").find("max_turn_deg must be >= 0"), std::string::npos);
  EXPECT_NE(error_of("pt_decay=1.5").find("pt_decay must be in (0, 1]"), std::string::npos);
  EXPECT_NE(error_of("follow_mm=-5").find("follow_mm must be >= 0"), std::string::npos);
  EXPECT_NE(error_of("follow_past_elbow_mm=-1").find("follow_past_elbow_mm must be >= 0"), std::string::npos);
  EXPECT_NE(error_of("energy_ls=-0.1").find("energy_ls must be >= 0"), std::string::npos);
  EXPECT_NE(error_of("stall_acceptance=0.5").find("stall_acceptance must be >= 1 (0: off)"), std::string::npos);
  EXPECT_NE(error_of("moment_lever=0").find("moment_lever must be > 0 (mm)"), std::string::npos);
  EXPECT_NE(error_of("gravity_increments=0").find("gravity_increments must be >= 1"), std::string::npos);
  EXPECT_NE(error_of("crawl=2.5").find("crawl must be a whole number >= 0"), std::string::npos);
  EXPECT_NE(error_of("volumes=hex").find("volumes must be nodal or patch, not 'hex'"), std::string::npos);
  EXPECT_NE(error_of("rtol=-1").find("rtol must be >= 0"), std::string::npos);
  EXPECT_NE(error_of("rtol=abc").find("option 'rtol' needs a number, got 'abc'"), std::string::npos);
  EXPECT_NE(error_of("speed=3").find("unknown option 'speed=3'"), std::string::npos);
  EXPECT_NE(error_of("huge").find("huge"), std::string::npos);
}

TEST(ArmBackendOptions, FibreFrameReachesEveryRegionAndTheName) {
  namespace fe = prestretch::fe;
  // Unstretched by default since model revision 2.
  EXPECT_EQ(parse_arm_backend_options("coarse").protocol.fibre_frame, fe::FibreStressFrame::unstretched);
  const ArmBackendOptions o = parse_arm_backend_options("coarse,fibre-frame=mesh");
  EXPECT_EQ(o.protocol.fibre_frame, fe::FibreStressFrame::mesh);
  const fe::Problem p = arm_problem(load_arm(o), o.protocol);
  ASSERT_EQ(p.regions.size(), 25u);   // five muscles, five parts each
  for (const auto& r : p.regions) EXPECT_EQ(r.material.fibre_frame, fe::FibreStressFrame::mesh) << r.name;
  const ArmBackendOptions u = parse_arm_backend_options("coarse");
  for (const auto& r : arm_problem(load_arm(u), u.protocol).regions)
    EXPECT_EQ(r.material.fibre_frame, fe::FibreStressFrame::unstretched) << r.name;
  // A frame other than the default changes the model, so it is part of the backend's name.
  EXPECT_EQ(ArmBackend(o).name(), "arm:coarse,fibre-frame=mesh");
  EXPECT_EQ(ArmBackend(parse_arm_backend_options("coarse,fibre-frame=unstretched")).name(), "arm:coarse");
  EXPECT_NE(error_of("fibre-frame=cauchy").find("fibre-frame must be mesh or unstretched, not 'cauchy'"),
            std::string::npos);
}
