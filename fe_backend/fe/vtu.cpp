// VTK XML writers (file format: "VTK File Formats", Kitware, XML UnstructuredGrid / Collection).
#include "fe_backend/fe/vtu.hpp"

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <stdexcept>
#include <unistd.h>

namespace prestretch::fe {
namespace {

std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// RFC 4648 base64 of a byte buffer.
std::string base64(const std::vector<unsigned char>& bytes) {
  static const char* kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned v = (bytes[i] << 16) | (bytes[i + 1] << 8) | bytes[i + 2];
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i < bytes.size()) {
    const unsigned v = (bytes[i] << 16) | (i + 1 < bytes.size() ? bytes[i + 1] << 8 : 0);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

template <class T>
void append_raw(std::vector<unsigned char>& bytes, T v) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));   // x86-64 and aarch64 are little endian, as declared
  bytes.insert(bytes.end(), b, b + sizeof(T));
}

// One <DataArray>. `kind` is the VTK type name; values are converted to it.
void write_array(std::ostream& os, const std::string& kind, const std::string& name, int components,
                 const double* values, std::size_t count, VtuEncoding encoding) {
  os << "        <DataArray type=\"" << kind << "\"";
  if (!name.empty()) os << " Name=\"" << xml_escape(name) << "\"";
  if (components != 1) os << " NumberOfComponents=\"" << components << "\"";
  os << " format=\"" << (encoding == VtuEncoding::ascii ? "ascii" : "binary") << "\">\n";
  if (encoding == VtuEncoding::ascii) {
    char buf[32];
    for (std::size_t i = 0; i < count; ++i) {
      if (kind == "Float64")
        std::snprintf(buf, sizeof buf, "%.17g", values[i]);
      else
        std::snprintf(buf, sizeof buf, "%lld", static_cast<long long>(values[i]));
      os << (i % components == 0 ? (i == 0 ? "          " : "\n          ") : " ") << buf;
    }
    os << "\n";
  } else {
    // Uncompressed inline binary: base64 of [UInt64 byte count][data] in one stream.
    const std::size_t width = kind == "Float64" ? 8 : kind == "Int64" ? 8 : kind == "Int32" ? 4 : 1;
    std::vector<unsigned char> bytes;
    bytes.reserve(8 + width * count);
    append_raw<std::uint64_t>(bytes, width * count);
    for (std::size_t i = 0; i < count; ++i) {
      if (kind == "Float64") append_raw<double>(bytes, values[i]);
      else if (kind == "Int64") append_raw<std::int64_t>(bytes, static_cast<std::int64_t>(values[i]));
      else if (kind == "Int32") append_raw<std::int32_t>(bytes, static_cast<std::int32_t>(values[i]));
      else append_raw<std::uint8_t>(bytes, static_cast<std::uint8_t>(values[i]));
    }
    os << "          " << base64(bytes) << "\n";
  }
  os << "        </DataArray>\n";
}

void write_atomically(const std::filesystem::path& path, const std::string& text) {
  const std::filesystem::path tmp = path.string() + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error(path.string() + ": cannot open for writing");
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    out.flush();
    if (!out) {
      out.close();
      std::filesystem::remove(tmp);
      throw std::runtime_error(path.string() + ": write failed");
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp);
    throw std::runtime_error(path.string() + ": cannot replace file: " + ec.message());
  }
}

void check_array(const VtuArray& a, std::size_t tuples, const char* where) {
  if (a.name.empty()) throw std::invalid_argument(std::string("VTU ") + where + " array without a name");
  if (a.components < 1)
    throw std::invalid_argument("VTU " + std::string(where) + " array '" + a.name + "': components must be >= 1");
  if (a.values.size() != tuples * static_cast<std::size_t>(a.components))
    throw std::invalid_argument("VTU " + std::string(where) + " array '" + a.name + "' has " +
                                std::to_string(a.values.size()) + " values, expected " +
                                std::to_string(tuples) + " x " + std::to_string(a.components));
}

}  // namespace

void write_vtu(const std::filesystem::path& path, const Eigen::Matrix3Xd& points,
               const std::vector<std::array<int, 4>>& tets, const VtuData& data, const VtuOptions& options) {
  const std::size_t n = static_cast<std::size_t>(points.cols()), m = tets.size();
  for (const auto& a : data.point_data) check_array(a, n, "point");
  for (const auto& a : data.cell_data) check_array(a, m, "cell");
  for (std::size_t e = 0; e < m; ++e)
    for (int i : tets[e])
      if (i < 0 || static_cast<std::size_t>(i) >= n)
        throw std::invalid_argument("VTU: tet " + std::to_string(e) + " has node index " + std::to_string(i) +
                                    " outside [0, " + std::to_string(n) + ")");
  const VtuEncoding enc = options.encoding;
  std::ostringstream os;
  os << "<?xml version=\"1.0\"?>\n"
     << "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
     << "  <UnstructuredGrid>\n"
     << "    <Piece NumberOfPoints=\"" << n << "\" NumberOfCells=\"" << m << "\">\n";
  os << "      <PointData>\n";
  for (const auto& a : data.point_data)
    write_array(os, a.integer ? "Int32" : "Float64", a.name, a.components, a.values.data(), a.values.size(), enc);
  os << "      </PointData>\n      <CellData>\n";
  for (const auto& a : data.cell_data)
    write_array(os, a.integer ? "Int32" : "Float64", a.name, a.components, a.values.data(), a.values.size(), enc);
  os << "      </CellData>\n      <Points>\n";
  write_array(os, "Float64", "Points", 3, points.data(), 3 * n, enc);
  os << "      </Points>\n      <Cells>\n";
  std::vector<double> conn(4 * m), offsets(m), types(m, 10.0);   // VTK_TETRA = 10
  for (std::size_t e = 0; e < m; ++e) {
    for (int a = 0; a < 4; ++a) conn[4 * e + a] = tets[e][a];
    offsets[e] = static_cast<double>(4 * (e + 1));
  }
  write_array(os, "Int64", "connectivity", 1, conn.data(), conn.size(), enc);
  write_array(os, "Int64", "offsets", 1, offsets.data(), offsets.size(), enc);
  write_array(os, "UInt8", "types", 1, types.data(), types.size(), enc);
  os << "      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n";
  write_atomically(path, os.str());
}

void write_pvd(const std::filesystem::path& path, const std::vector<PvdEntry>& entries) {
  std::ostringstream os;
  os << "<?xml version=\"1.0\"?>\n"
     << "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n";
  char buf[32];
  for (const auto& e : entries) {
    std::snprintf(buf, sizeof buf, "%.17g", e.time);
    os << "    <DataSet timestep=\"" << buf << "\" group=\"\" part=\"0\" file=\""
       << xml_escape(e.file.generic_string()) << "\"/>\n";
  }
  os << "  </Collection>\n</VTKFile>\n";
  write_atomically(path, os.str());
}

VtuSeries::VtuSeries(std::filesystem::path directory, std::string prefix, VtuOptions options)
    : directory_(std::move(directory)), prefix_(std::move(prefix)), options_(options) {
  std::error_code ec;
  std::filesystem::create_directories(directory_, ec);
  if (ec) throw std::runtime_error(directory_.string() + ": cannot create directory: " + ec.message());
}

std::filesystem::path VtuSeries::write(double time, const Eigen::Matrix3Xd& points,
                                       const std::vector<std::array<int, 4>>& tets, const VtuData& data) {
  char name[64];
  std::snprintf(name, sizeof name, "_%04zu.vtu", entries_.size() + 1);
  const std::filesystem::path file = prefix_ + name;
  write_vtu(directory_ / file, points, tets, data, options_);
  entries_.push_back({time, file});
  write_pvd(pvd_path(), entries_);
  return directory_ / file;
}

}  // namespace prestretch::fe
