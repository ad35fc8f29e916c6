#pragma once
// ParaView output: VTK XML UnstructuredGrid (.vtu) files of a Tet4 mesh (VTK_TETRA = 10) with
// named point and cell arrays, and a .pvd collection listing one file per step with its time.
// The writer knows nothing of the solver: callers fill generic arrays (displacement, fibre
// direction, λ_C, λ_s, fibre stresses, Green strain, J, region, ...). Files are written
// atomically (temporary file + rename): a reader never sees half a file.
#include <Eigen/Dense>
#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace prestretch::fe {

// One named array: `values` holds num_tuples * components numbers, tuple after tuple.
// integer arrays (e.g. region) are written as Int32, the others as Float64.
struct VtuArray {
  std::string name;
  int components = 1;
  std::vector<double> values;
  bool integer = false;
};

struct VtuData {
  std::vector<VtuArray> point_data;   // one tuple per node
  std::vector<VtuArray> cell_data;    // one tuple per tet
};

enum class VtuEncoding { ascii, base64 };   // base64: inline binary, UInt64 headers, raw (no zlib)

struct VtuOptions {
  VtuEncoding encoding = VtuEncoding::base64;
};

// Writes `points` (one column per node, usually the reference or the deformed coordinates) and the
// tets with the arrays. Throws std::invalid_argument naming the array whose size does not match,
// std::runtime_error naming the file when it cannot be written.
void write_vtu(const std::filesystem::path& path, const Eigen::Matrix3Xd& points,
               const std::vector<std::array<int, 4>>& tets, const VtuData& data,
               const VtuOptions& options = {});

struct PvdEntry {
  double time = 0.0;   // e.g. the load step (and increment fraction)
  std::filesystem::path file;   // relative to the .pvd's directory
};

// A .pvd collection (ParaView "time series") of the given files.
void write_pvd(const std::filesystem::path& path, const std::vector<PvdEntry>& entries);

// Convenience for step-by-step output: writes <directory>/<prefix>_<NNNN>.vtu per call and
// rewrites <directory>/<prefix>.pvd after each, so the series is valid after every step.
class VtuSeries {
 public:
  VtuSeries(std::filesystem::path directory, std::string prefix = "step", VtuOptions options = {});
  // Returns the path of the file written.
  std::filesystem::path write(double time, const Eigen::Matrix3Xd& points,
                              const std::vector<std::array<int, 4>>& tets, const VtuData& data);
  const std::vector<PvdEntry>& entries() const { return entries_; }
  std::filesystem::path pvd_path() const { return directory_ / (prefix_ + ".pvd"); }

 private:
  std::filesystem::path directory_;
  std::string prefix_;
  VtuOptions options_;
  std::vector<PvdEntry> entries_;
};

}  // namespace prestretch::fe
