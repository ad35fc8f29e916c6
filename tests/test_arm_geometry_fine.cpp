// The fine (paper-scale) level of the synthetic elbow mesh: about 15 s to build, label slow.
#include <gtest/gtest.h>

#include <map>
#include <set>

#include "fe_backend/arm/arm_model.hpp"
#include "fe_backend/arm/geometry.hpp"
#include "fe_backend/fe/mesh.hpp"

namespace arm = prestretch::arm;
namespace fe = prestretch::fe;

namespace {
std::vector<int> muscle_tets(const arm::ArmModel& model, std::size_t m) {
  std::set<int> regions;
  for (const auto& part : arm::region_parts()) regions.insert(model.mesh.region(model.muscles[m].region(part)));
  std::vector<int> out;
  for (int e = 0; e < model.mesh.num_tets(); ++e)
    if (regions.count(model.mesh.tet_region[e])) out.push_back(e);
  return out;
}
}  // namespace

TEST(ArmGeometrySlow, FineMeshHasThePaperScale) {
  const auto fine = arm::build_arm({arm::MeshLevel::fine});
  fe::check_mesh(fine.mesh);
  EXPECT_GE(fine.mesh.num_tets(), 640000);
  // Shared among the muscles as in paper Table 1 (within 10 % of each count).
  const std::map<std::string, int> table1{{"anconeus", 52188}, {"biceps", 68292}, {"brachialis", 184673},
                                          {"brachioradialis", 61271}, {"triceps", 272313}};
  for (std::size_t k = 0; k < fine.muscles.size(); ++k) {
    const int n = static_cast<int>(muscle_tets(fine, k).size());
    EXPECT_NEAR(n, table1.at(fine.muscles[k].name), 0.1 * table1.at(fine.muscles[k].name)) << fine.muscles[k].name;
  }
  for (const auto& f : fine.tet_fibre) ASSERT_NEAR(f.norm(), 1.0, 1e-12);
}

