// Building the synthetic elbow mesh: time per level (geometry, tube meshes, Laplace fibre
// solves, checks) and the tet counts, against paper Table 1 at the fine level.
// Usage: bench_arm_mesh [coarse|medium|fine ...]   (default: all three)
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "fe_backend/arm/arm_files.hpp"
#include "fe_backend/arm/arm_model.hpp"

int main(int argc, char** argv) {
  namespace arm = prestretch::arm;
  std::vector<std::string> levels;
  for (int i = 1; i < argc; ++i) levels.emplace_back(argv[i]);
  if (levels.empty()) levels = {"coarse", "medium", "fine"};
  std::printf("%-8s %9s %9s %6s %12s\n", "level", "tets", "nodes", "runs", "median_s");
  for (const auto& name : levels) {
    const arm::MeshLevel level = arm::parse_mesh_level(name);
    const int runs = level == arm::MeshLevel::coarse ? 9 : level == arm::MeshLevel::medium ? 5 : 1;
    std::vector<double> seconds;
    arm::ArmModel model;
    for (int r = 0; r < runs; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      model = arm::build_arm({level});
      seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    std::sort(seconds.begin(), seconds.end());
    std::printf("%-8s %9d %9d %6d %12.3f\n", name.c_str(), model.mesh.num_tets(), model.mesh.num_nodes(), runs,
                seconds[seconds.size() / 2]);
    std::printf("%s", arm::tet_count_table(model).c_str());
  }
  std::printf("paper Table 1 (fine scale): anconeus 52188, biceps 68292, brachialis 184673, "
              "brachioradialis 61271, triceps 272313 (638737)\n");
  return 0;
}
