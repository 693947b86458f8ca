// Atomic files, JSON, folder locks and CSV time series.
#include <frmdem/io/files.hpp>

#include "io/io_internal.hpp"

#include <nlohmann/json.hpp>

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

std::string what_of(const fs::path& path, int line, const std::string& message) {
  return line > 0 ? fmt::format("{}:{}: {}", path.string(), line, message)
                  : fmt::format("{}: {}", path.string(), message);
}


std::string csv_quote(std::string_view s) {
  if (s.find_first_of(",\"\r\n") == std::string_view::npos) return std::string(s);
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';  // RFC 4180: a quote inside a quoted field is doubled
    q += c;
  }
  q += '"';
  return q;
}

std::string header_line(const std::vector<std::string>& columns) {
  std::string line;
  for (std::size_t k = 0; k < columns.size(); ++k) {
    if (k) line += ',';
    line += csv_quote(columns[k]);
  }
  return line;
}


}  // namespace

FileError::FileError(fs::path path, int line, const std::string& message)
    : std::runtime_error(what_of(path, line, message)), path_(std::move(path)), line_(line), message_(message) {}

namespace detail {

std::string errno_text() { return std::strerror(errno); }

std::string_view trim(std::string_view s) {
  const auto blank = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; };
  while (!s.empty() && blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && blank(s.back())) s.remove_suffix(1);
  return s;
}

void commit_temp(const fs::path& tmp, const fs::path& path) {
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string reason = errno_text();
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw FileError(path, 0, fmt::format("cannot rename '{}' into place: {}", tmp.string(), reason));
  }
}

}  // namespace detail

// ---- Atomic files ------------------------------------------------------

fs::path temp_path_for(const fs::path& path) {
  // The pid keeps two runs writing into the same folder from sharing a temporary.
  return fs::path(fmt::format("{}.tmp-{}", path.string(), ::getpid()));
}

// No fsync: the rename already protects against an interrupted or crashed
// process, and syncing every output would stall a run on slow disks.
void write_file_atomic(const fs::path& path, std::string_view content) {
  const fs::path tmp = temp_path_for(path);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0)
    throw FileError(path, 0, fmt::format("cannot create temporary file '{}': {}", tmp.string(), detail::errno_text()));
  const char* data = content.data();
  std::size_t left = content.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, data, left);
    if (n < 0) {
      if (errno == EINTR) continue;  // a signal (SIGINT flush) arrived mid-write: carry on
      const std::string reason = detail::errno_text();
      ::close(fd);
      ::unlink(tmp.c_str());
      throw FileError(path, 0, fmt::format("cannot write '{}': {}", tmp.string(), reason));
    }
    data += n;
    left -= static_cast<std::size_t>(n);
  }
  if (::close(fd) != 0) {
    const std::string reason = detail::errno_text();
    ::unlink(tmp.c_str());
    throw FileError(path, 0, fmt::format("cannot close '{}': {}", tmp.string(), reason));
  }
  detail::commit_temp(tmp, path);
}

void write_json_atomic(const fs::path& path, const nlohmann::json& j) {
  write_file_atomic(path, j.dump(2) + "\n");
}

FolderLock::FolderLock(const fs::path& dir, std::string_view what) {
  fd_ = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd_ < 0) throw FileError(dir, 0, fmt::format("cannot open the {} to lock it: {}", what, detail::errno_text()));
  while (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    if (errno == EINTR) continue;
    const int err = errno;
    ::close(fd_);
    fd_ = -1;
    if (err == EWOULDBLOCK)
      throw FileError(dir, 0,
                      fmt::format("the {} is in use by another frmdem process (a run or a campaign); nothing was "
                                  "changed in it: wait for that process to end, or stop it (Ctrl-C or SIGTERM "
                                  "leaves a checkpoint to resume from)",
                                  what));
    // No flock here (NFS emulates it with fcntl locks, which a directory
    // cannot take): said, and the folder is not locked.
    fmt::print(stderr, "warning: {}: the {} cannot be locked ({}); do not run two frmdem processes in it at once\n",
               dir.string(), what, std::strerror(err));
    return;
  }
}

FolderLock::~FolderLock() {
  if (fd_ >= 0) ::close(fd_);  // closing drops the lock
}

std::string format_double(double v) { return fmt::format("{}", v); }

// ---- CSV ---------------------------------------------------------------

std::string CsvCell::str() const {
  return std::visit(
      [](const auto& v) -> std::string {
        using T = std::decay_t<decltype(v)>;
        if constexpr (std::is_same_v<T, std::string>) return csv_quote(v);
        else return fmt::format("{}", v);
      },
      v_);
}

CsvWriter::CsvWriter(const fs::path& path, std::vector<std::string> columns, Mode mode)
    : path_(path), columns_(std::move(columns)) {
  if (columns_.empty()) throw std::invalid_argument("CsvWriter for " + path.string() + ": no columns given");
  const std::string header = header_line(columns_);

  bool have_header = false;
  std::error_code ec;
  if (mode == Mode::append && fs::exists(path_, ec) && fs::file_size(path_, ec) > 0) {
    std::string text;
    {
      std::ifstream in(path_, std::ios::binary);
      if (!in) throw FileError(path_, 0, "cannot open to append: " + detail::errno_text());
      text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
    const std::string first(trim(std::string_view(text).substr(0, text.find('\n'))));
    if (first != header)
      throw FileError(path_, 1, fmt::format("cannot append: the file's header '{}' differs from '{}'", first, header));
    // A row cut off by a crash has no line break: drop it rather than glue the next row to it.
    const std::size_t end = text.rfind('\n');
    if (end + 1 != text.size()) fs::resize_file(path_, end == std::string::npos ? 0 : end + 1);
    have_header = end != std::string::npos;
  }
  out_.open(path_, mode == Mode::append ? std::ios::app : std::ios::trunc);
  if (!out_) throw FileError(path_, 0, "cannot open for writing: " + detail::errno_text());
  if (!have_header) put_line(header);
}

void CsvWriter::check_width(std::size_t n) const {
  if (n != columns_.size())
    throw std::invalid_argument(fmt::format("{}: row {} has {} cells but the header has {} columns ({})",
                                            path_.string(), rows_ + 1, n, columns_.size(),
                                            header_line(columns_)));
}

void CsvWriter::put_line(const std::string& line) {
  out_ << line << '\n';
  out_.flush();  // a crash then loses at most the row being written
  if (!out_) throw FileError(path_, 0, "write failed: " + detail::errno_text());
}

void CsvWriter::row(std::span<const double> values) {
  check_width(values.size());
  fmt::memory_buffer buf;
  for (std::size_t k = 0; k < values.size(); ++k) {
    if (k) buf.push_back(',');
    fmt::format_to(std::back_inserter(buf), "{}", values[k]);
  }
  put_line(fmt::to_string(buf));
  ++rows_;
}

void CsvWriter::row(std::span<const CsvCell> cells) {
  check_width(cells.size());
  std::string line;
  for (std::size_t k = 0; k < cells.size(); ++k) {
    if (k) line += ',';
    line += cells[k].str();
  }
  put_line(line);
  ++rows_;
}

}  // namespace frmdem::io
