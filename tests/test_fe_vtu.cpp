// VTU / PVD output read back by a small XML reader written here (tags balanced, attributes,
// ASCII and base64 arrays decoded independently of the writer), and, where python3 has VTK, by
// VTK's own vtkXMLUnstructuredGridReader.
#include "fe_backend/fe/vtu.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <unistd.h>

#include "fe_backend/fe/mesh.hpp"

namespace fe = prestretch::fe;

namespace {

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::map<std::string, std::string> attributes(const std::string& tag) {
  std::map<std::string, std::string> out;
  static const std::regex re(R"re(([A-Za-z_]+)="([^"]*)")re");
  for (auto it = std::sregex_iterator(tag.begin(), tag.end(), re); it != std::sregex_iterator(); ++it)
    out[(*it)[1]] = (*it)[2];
  return out;
}

// Every tag opened is closed in order; returns the element names in document order.
std::vector<std::string> check_balanced(const std::string& xml) {
  std::vector<std::string> stack, names;
  static const std::regex tag(R"(<(/?)([A-Za-z_?][A-Za-z_0-9]*)([^>]*)>)");
  for (auto it = std::sregex_iterator(xml.begin(), xml.end(), tag); it != std::sregex_iterator(); ++it) {
    const std::string close = (*it)[1], name = (*it)[2], rest = (*it)[3];
    if (name[0] == '?') continue;
    if (close.empty()) {
      names.push_back(name);
      if (rest.empty() || rest.back() != '/') stack.push_back(name);
    } else {
      EXPECT_FALSE(stack.empty()) << "close " << name << " without open";
      if (stack.empty()) return names;
      EXPECT_EQ(stack.back(), name);
      stack.pop_back();
    }
  }
  EXPECT_TRUE(stack.empty());
  return names;
}

std::vector<unsigned char> decode_base64(const std::string& s) {
  std::vector<unsigned char> out;
  int bits = 0;
  unsigned value = 0;
  for (char c : s) {
    int v;
    if (c >= 'A' && c <= 'Z') v = c - 'A';
    else if (c >= 'a' && c <= 'z') v = c - 'a' + 26;
    else if (c >= '0' && c <= '9') v = c - '0' + 52;
    else if (c == '+') v = 62;
    else if (c == '/') v = 63;
    else continue;   // '=' padding, whitespace
    value = (value << 6) | v;
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<unsigned char>((value >> bits) & 0xff));
    }
  }
  return out;
}

struct Array {
  std::map<std::string, std::string> attr;
  std::vector<double> values;
};

// All <DataArray>s by Name, decoded.
std::map<std::string, Array> read_arrays(const std::string& xml) {
  std::map<std::string, Array> out;
  // Plain searches, not std::regex: libstdc++'s regex recurses per character of a long body.
  for (std::size_t pos = xml.find("<DataArray"); pos != std::string::npos; pos = xml.find("<DataArray", pos)) {
    const std::size_t tag_end = xml.find('>', pos), close = xml.find("</DataArray>", pos);
    EXPECT_NE(tag_end, std::string::npos);
    EXPECT_NE(close, std::string::npos);
    if (tag_end == std::string::npos || close == std::string::npos || close < tag_end) break;
    Array a;
    a.attr = attributes(xml.substr(pos, tag_end - pos));
    const std::string body = xml.substr(tag_end + 1, close - tag_end - 1);
    pos = close;
    const std::string type = a.attr["type"];
    if (a.attr["format"] == "ascii") {
      std::istringstream is(body);
      double v;
      while (is >> v) a.values.push_back(v);
    } else {
      EXPECT_EQ(a.attr["format"], "binary");
      const auto bytes = decode_base64(body);
      std::uint64_t size = 0;
      EXPECT_GE(bytes.size(), 8u);
      std::memcpy(&size, bytes.data(), 8);
      EXPECT_EQ(size, bytes.size() - 8) << a.attr["Name"];
      const std::size_t width = type == "Float64" || type == "Int64" ? 8 : type == "Int32" ? 4 : 1;
      for (std::size_t p = 8; p + width <= bytes.size(); p += width) {
        if (type == "Float64") {
          double v;
          std::memcpy(&v, &bytes[p], 8);
          a.values.push_back(v);
        } else if (type == "Int64") {
          std::int64_t v;
          std::memcpy(&v, &bytes[p], 8);
          a.values.push_back(static_cast<double>(v));
        } else if (type == "Int32") {
          std::int32_t v;
          std::memcpy(&v, &bytes[p], 4);
          a.values.push_back(v);
        } else {
          a.values.push_back(bytes[p]);
        }
      }
    }
    out[a.attr["Name"]] = a;
  }
  return out;
}

struct TempDir {
  std::filesystem::path path =
      std::filesystem::temp_directory_path() / ("prestretch_vtu_" + std::to_string(::getpid()));
  TempDir() { std::filesystem::create_directories(path); }
  ~TempDir() { std::filesystem::remove_all(path); }
};

fe::VtuData sample_data(const fe::Mesh& m) {
  fe::VtuData d;
  fe::VtuArray u{"displacement", 3, {}, false};
  for (int i = 0; i < m.num_nodes(); ++i)
    for (int c = 0; c < 3; ++c) u.values.push_back(0.1 * m.nodes(c, i) * (c + 1) + 1e-17 * i);
  d.point_data.push_back(u);
  fe::VtuArray fibre{"fibre_direction", 3, {}, false}, lam{"lambda_C", 1, {}, false}, strain{"green_strain", 6, {}, false},
      region{"region", 1, {}, true};
  for (int e = 0; e < m.num_tets(); ++e) {
    fibre.values.insert(fibre.values.end(), {0.0, 0.6, 0.8});
    lam.values.push_back(1.0 + 1.0 / (3.0 + e));   // not exactly representable in decimal
    for (int c = 0; c < 6; ++c) strain.values.push_back(-0.5 + 0.01 * c + 1e-3 * e);
    region.values.push_back(e % 3);
  }
  d.cell_data = {fibre, lam, strain, region};
  return d;
}

void expect_file_matches(const std::filesystem::path& path, const fe::Mesh& m, const fe::VtuData& d) {
  const std::string xml = slurp(path);
  const auto names = check_balanced(xml);
  ASSERT_FALSE(names.empty());
  EXPECT_EQ(names.front(), "VTKFile");
  const std::smatch piece = [&] {
    std::smatch s;
    std::regex_search(xml, s, std::regex(R"(<Piece([^>]*)>)"));
    return s;
  }();
  const auto pa = attributes(piece[1]);
  EXPECT_EQ(pa.at("NumberOfPoints"), std::to_string(m.num_nodes()));
  EXPECT_EQ(pa.at("NumberOfCells"), std::to_string(m.num_tets()));
  auto arrays = read_arrays(xml);
  for (const auto& a : d.point_data) {
    ASSERT_TRUE(arrays.count(a.name)) << a.name;
    EXPECT_EQ(arrays[a.name].values, a.values) << a.name;   // full precision: bit-exact
    EXPECT_EQ(arrays[a.name].attr["NumberOfComponents"], std::to_string(a.components));
  }
  for (const auto& a : d.cell_data) {
    ASSERT_TRUE(arrays.count(a.name)) << a.name;
    EXPECT_EQ(arrays[a.name].values, a.values) << a.name;
    EXPECT_EQ(arrays[a.name].attr["type"], a.integer ? "Int32" : "Float64");
  }
  // Topology: connectivity, offsets 4, 8, ..., VTK_TETRA = 10; points.
  const auto& conn = arrays["connectivity"].values;
  ASSERT_EQ(conn.size(), 4u * m.num_tets());
  for (int e = 0; e < m.num_tets(); ++e)
    for (int a = 0; a < 4; ++a) EXPECT_EQ(conn[4 * e + a], m.tets[e][a]);
  const auto& offsets = arrays["offsets"].values;
  ASSERT_EQ(offsets.size(), static_cast<std::size_t>(m.num_tets()));
  for (int e = 0; e < m.num_tets(); ++e) EXPECT_EQ(offsets[e], 4.0 * (e + 1));
  for (double t : arrays["types"].values) EXPECT_EQ(t, 10.0);
  const auto& pts = arrays["Points"].values;
  ASSERT_EQ(pts.size(), 3u * m.num_nodes());
  for (int i = 0; i < m.num_nodes(); ++i)
    for (int c = 0; c < 3; ++c) EXPECT_EQ(pts[3 * i + c], m.nodes(c, i));
}

// A python3 that can import vtk (Debian's python3-vtk9 installs into /usr/bin/python3), or "".
std::string python_with_vtk() {
  for (const char* py : {"python3", "/usr/bin/python3"})
    if (std::system((std::string(py) + " -c 'import vtk' > /dev/null 2>&1").c_str()) == 0) return py;
  return "";
}

}  // namespace

TEST(FeVtu, AsciiAndBase64FilesReadBack) {
  TempDir dir;
  const fe::Mesh m = fe::box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d(2, 1, 1), 3, 2, 2);
  const fe::VtuData d = sample_data(m);
  for (auto enc : {fe::VtuEncoding::ascii, fe::VtuEncoding::base64}) {
    const auto path = dir.path / (enc == fe::VtuEncoding::ascii ? "a.vtu" : "b.vtu");
    fe::write_vtu(path, m.nodes, m.tets, d, {enc});
    SCOPED_TRACE(path.string());
    expect_file_matches(path, m, d);
  }
  // No temporary file is left behind.
  int files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir.path)) ++files;
  EXPECT_EQ(files, 2);
}

TEST(FeVtu, SeriesWritesStepsAndAValidPvd) {
  TempDir dir;
  const fe::Mesh m = fe::box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1, 1, 2);
  fe::VtuSeries series(dir.path / "out", "arm");
  const fe::VtuData d = sample_data(m);
  for (double t : {0.5, 1.0, 2.25}) series.write(t, m.nodes, m.tets, d);
  const std::string pvd = slurp(series.pvd_path());
  check_balanced(pvd);
  EXPECT_NE(pvd.find("type=\"Collection\""), std::string::npos);
  static const std::regex ds(R"(<DataSet([^>]*)/>)");
  std::vector<std::map<std::string, std::string>> sets;
  for (auto it = std::sregex_iterator(pvd.begin(), pvd.end(), ds); it != std::sregex_iterator(); ++it)
    sets.push_back(attributes((*it)[1]));
  ASSERT_EQ(sets.size(), 3u);
  EXPECT_EQ(sets[0]["file"], "arm_0001.vtu");
  EXPECT_EQ(sets[2]["file"], "arm_0003.vtu");
  EXPECT_EQ(std::stod(sets[1]["timestep"]), 1.0);
  EXPECT_EQ(std::stod(sets[2]["timestep"]), 2.25);
  for (const auto& s : sets) expect_file_matches(dir.path / "out" / s.at("file"), m, d);
}

TEST(FeVtu, BadArraySizesNameTheArray) {
  TempDir dir;
  const fe::Mesh m = fe::box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1, 1, 1);
  fe::VtuData d;
  d.cell_data.push_back({"J", 1, std::vector<double>(5, 1.0), false});
  try {
    fe::write_vtu(dir.path / "x.vtu", m.nodes, m.tets, d);
    ADD_FAILURE() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'J' has 5 values, expected 6 x 1"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(dir.path / "x.vtu"));
  EXPECT_THROW(fe::write_vtu(dir.path / "no_such_dir" / "x.vtu", m.nodes, m.tets, {}), std::runtime_error);
}

TEST(FeVtu, VtkReadsTheFiles) {
  const std::string python = python_with_vtk();
  if (python.empty()) GTEST_SKIP() << "python3 without the vtk module (Debian python3-vtk9)";
  TempDir dir;
  const fe::Mesh m = fe::box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d(2, 1, 1), 3, 2, 2);
  const fe::VtuData d = sample_data(m);
  fe::write_vtu(dir.path / "b.vtu", m.nodes, m.tets, d, {fe::VtuEncoding::base64});
  fe::write_vtu(dir.path / "a.vtu", m.nodes, m.tets, d, {fe::VtuEncoding::ascii});
  const std::string script = (dir.path / "check.py").string();
  std::ofstream(script) << R"(import sys, vtk
for f in sys.argv[1:]:
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(f)
    r.Update()
    g = r.GetOutput()
    assert g.GetNumberOfPoints() == )" << m.num_nodes() << R"(, g.GetNumberOfPoints()
    assert g.GetNumberOfCells() == )" << m.num_tets() << R"(
    assert all(g.GetCellType(i) == 10 for i in range(g.GetNumberOfCells()))
    # Positive volume of every cell as VTK sees it.
    for i in range(g.GetNumberOfCells()):
        c = g.GetCell(i)
        p = [g.GetPoint(c.GetPointId(k)) for k in range(4)]
        assert vtk.vtkTetra.ComputeVolume(*p) > 0
    u = g.GetPointData().GetArray('displacement')
    assert u.GetNumberOfComponents() == 3 and u.GetNumberOfTuples() == g.GetNumberOfPoints()
    e = g.GetCellData().GetArray('green_strain')
    assert e.GetNumberOfComponents() == 6
    assert abs(g.GetCellData().GetArray('lambda_C').GetValue(4) - (1 + 1 / 7.0)) < 1e-15
    assert g.GetCellData().GetArray('region').GetValue(5) == 2
print('ok')
)";
  const std::string cmd = python + " " + script + " " + (dir.path / "a.vtu").string() + " " +
                          (dir.path / "b.vtu").string() + " > " + (dir.path / "log").string() + " 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << slurp(dir.path / "log");
}
