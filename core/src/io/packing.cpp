// Packing files and bench scenes.
#include <frmdem/io/files.hpp>
#include <frmdem/io/packing.hpp>

#include "io/io_internal.hpp"

#include <fmt/format.h>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <system_error>

namespace fs = std::filesystem;

namespace frmdem::io {

using detail::trim;

namespace {

std::vector<std::string_view> split(std::string_view s, char sep) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t k = s.find(sep, start);
    out.push_back(trim(s.substr(start, k == std::string_view::npos ? std::string_view::npos : k - start)));
    if (k == std::string_view::npos) return out;
    start = k + 1;
  }
}

// A whole field as a number of type T (no trailing text), or a FileError
// saying which column held what.
template <class T>
T parse_field(std::string_view s, const fs::path& path, int line, std::string_view column) {
  T v{};
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec == std::errc::result_out_of_range)
    throw FileError(path, line, fmt::format("{}: '{}' is out of range", column, s));
  if (ec != std::errc{} || ptr != s.data() + s.size() || s.empty())
    throw FileError(path, line,
                    fmt::format("{}: expected {}, got '{}'", column,
                                std::is_floating_point_v<T> ? "a number" : "a non-negative integer", s));
  return v;
}

template <class Small>
Small parse_bounded(std::string_view s, const fs::path& path, int line, std::string_view column) {
  const auto v = parse_field<std::uint64_t>(s, path, line, column);
  if (v > std::numeric_limits<Small>::max())
    throw FileError(path, line,
                    fmt::format("{}: {} is above the largest allowed value {}", column, v,
                                static_cast<std::uint64_t>(std::numeric_limits<Small>::max())));
  return static_cast<Small>(v);
}

constexpr std::string_view kPackingFormat = "frmdem-packing 1";
constexpr std::size_t kPackingColumns = 17;

}  // namespace

// ---- Packing files -----------------------------------------------------

void write_packing(const fs::path& path, const Particles& p, const std::map<std::string, std::string>& meta) {
  std::map<std::string, std::string> all = meta;
  for (const char* reserved : {"format", "particles", "next_id"})
    if (meta.count(reserved))
      throw std::invalid_argument(fmt::format("write_packing {}: meta key '{}' is reserved", path.string(), reserved));
  for (const auto& [k, v] : meta) {
    if (k.empty() || k != trim(k) || k.find_first_of(":\r\n") != std::string::npos)
      throw std::invalid_argument(fmt::format(
          "write_packing {}: meta key '{}' must be non-empty, without ':', line breaks or surrounding blanks",
          path.string(), k));
    if (v != trim(v) || v.find_first_of("\r\n") != std::string::npos)
      throw std::invalid_argument(fmt::format(
          "write_packing {}: meta value of '{}' must have no line breaks or surrounding blanks", path.string(), k));
  }
  all["format"] = std::string(kPackingFormat);
  all["particles"] = std::to_string(p.size());
  all["next_id"] = std::to_string(p.next_id());
  all.try_emplace("frmdem_version", FRMDEM_VERSION);

  fmt::memory_buffer buf;
  auto out = std::back_inserter(buf);
  // The format line goes first so a reader can tell the file at a glance.
  fmt::format_to(out, "# format: {}\n", kPackingFormat);
  for (const auto& [k, v] : all)
    if (k != "format") fmt::format_to(out, "# {}: {}\n", k, v);
  fmt::format_to(out, "{}\n", kPackingHeader);
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3 &x = p.pos[i], &v = p.vel[i], &w = p.omega[i];
    const long long parent = p.parent[i] == kNoId ? -1 : static_cast<long long>(p.parent[i]);
    fmt::format_to(out, "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n", p.id[i], x.x(), x.y(), x.z(),
                   p.radius[i], p.density[i], p.material[i], v.x(), v.y(), v.z(), w.x(), w.y(), w.z(), parent,
                   p.generation[i], p.strength[i], p.flags[i]);
  }
  write_file_atomic(path, std::string_view(buf.data(), buf.size()));
}

Particles read_packing(const fs::path& path, std::map<std::string, std::string>* meta_out) {
  std::ifstream in(path);
  if (!in) throw FileError(path, 0, "cannot open packing file: " + detail::errno_text());

  static const std::vector<std::string_view> names = split(kPackingHeader, ',');
  std::map<std::string, std::string> meta;
  Particles p;
  bool header_seen = false;
  std::string raw;
  int line = 0;
  while (std::getline(in, raw)) {
    ++line;
    const std::string_view s = trim(raw);
    if (s.empty()) continue;
    if (s.front() == '#') {
      // Before the header, "# key: value" is meta; other comments are kept out of it.
      const std::string_view body = trim(s.substr(1));
      const std::size_t colon = body.find(':');
      if (!header_seen && colon != std::string_view::npos && colon > 0)
        meta[std::string(trim(body.substr(0, colon)))] = std::string(trim(body.substr(colon + 1)));
      continue;
    }
    if (!header_seen) {
      if (s != kPackingHeader) throw FileError(path, line, fmt::format("expected the header '{}', got '{}'", kPackingHeader, s));
      if (auto f = meta.find("format"); f != meta.end() && f->second != kPackingFormat)
        throw FileError(path, 0, fmt::format("unsupported format '{}' (this frmdem reads '{}')", f->second, kPackingFormat));
      header_seen = true;
      continue;
    }
    const auto f = split(s, ',');
    if (f.size() != kPackingColumns)
      throw FileError(path, line, fmt::format("expected {} columns, got {}", kPackingColumns, f.size()));
    ParticleInit q;
    auto num = [&](int k) { return parse_field<double>(f[k], path, line, names[k]); };
    q.id = parse_field<std::uint64_t>(f[0], path, line, names[0]);
    q.pos = Vec3(num(1), num(2), num(3));
    q.radius = num(4);
    q.density = num(5);
    q.material = parse_bounded<std::uint16_t>(f[6], path, line, names[6]);
    q.vel = Vec3(num(7), num(8), num(9));
    q.omega = Vec3(num(10), num(11), num(12));
    q.parent = f[13] == "-1" ? kNoId : parse_field<std::uint64_t>(f[13], path, line, names[13]);
    q.generation = parse_bounded<std::uint16_t>(f[14], path, line, names[14]);
    q.strength = num(15);
    q.flags = parse_bounded<std::uint32_t>(f[16], path, line, names[16]);
    if (q.id == kNoId) throw FileError(path, line, fmt::format("id {} is reserved for 'no particle'", q.id));
    try {
      p.add(q);
    } catch (const std::invalid_argument& e) {
      throw FileError(path, line, e.what());
    }
  }
  if (in.bad()) throw FileError(path, line, "read failed: " + detail::errno_text());
  if (!header_seen) throw FileError(path, 0, fmt::format("no header line '{}' found", kPackingHeader));

  if (auto c = meta.find("particles"); c != meta.end()) {
    const auto n = parse_field<std::uint64_t>(c->second, path, 0, "meta 'particles'");
    if (n != p.size())
      throw FileError(path, 0, fmt::format("the file says {} particles but has {} rows (truncated or edited?)", n, p.size()));
  }
  if (auto c = meta.find("next_id"); c != meta.end()) {
    const auto next = parse_field<std::uint64_t>(c->second, path, 0, "meta 'next_id'");
    if (next < p.next_id())
      throw FileError(path, 0, fmt::format("next_id {} is not above the largest id {}", next, p.next_id() - 1));
    p.set_next_id(next);  // ids of particles removed before the save stay retired
  }
  if (meta_out) *meta_out = std::move(meta);
  return p;
}

Particles read_xyzr(const fs::path& path, double density) {
  if (!(density > 0)) throw std::invalid_argument(fmt::format("read_xyzr {}: density must be positive, got {}", path.string(), density));
  std::ifstream in(path);
  if (!in) throw FileError(path, 0, "cannot open scene file: " + detail::errno_text());
  Particles p;
  std::string raw;
  int line = 0;
  std::vector<std::string_view> tok;
  while (std::getline(in, raw)) {
    ++line;
    std::string_view s(raw);
    s = s.substr(0, s.find('#'));
    tok.clear();
    for (std::size_t k = 0; k < s.size();) {
      const std::size_t b = s.find_first_not_of(" \t\r", k);
      if (b == std::string_view::npos) break;
      const std::size_t e = std::min(s.find_first_of(" \t\r", b), s.size());
      tok.push_back(s.substr(b, e - b));
      k = e;
    }
    if (tok.empty()) continue;
    if (tok.size() != 4) throw FileError(path, line, fmt::format("expected 4 values (x y z r), got {}", tok.size()));
    static constexpr std::string_view col[4] = {"x", "y", "z", "r"};
    double v[4];
    for (int k = 0; k < 4; ++k) v[k] = parse_field<double>(tok[k], path, line, col[k]);
    ParticleInit q;
    q.pos = Vec3(v[0], v[1], v[2]);
    q.radius = v[3];
    q.density = density;
    try {
      p.add(q);
    } catch (const std::invalid_argument& e) {
      throw FileError(path, line, e.what());
    }
  }
  if (in.bad()) throw FileError(path, line, "read failed: " + detail::errno_text());
  return p;
}

}  // namespace frmdem::io
