// The files of a run: atomic writes, folder locks, CSV time series and JSON.
//
// Everything a run leaves behind is either written whole and renamed into
// place (VTK, PVD, JSON, packings) or appended and flushed row by row (CSV),
// so an interrupted run never leaves a half-written file.
#pragma once
#include <nlohmann/json_fwd.hpp>

#include <concepts>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

namespace frmdem::io {

// Every failure to read or write a file. what() is "path:line: message" when
// a line is known, "path: message" otherwise.
class FileError : public std::runtime_error {
 public:
  FileError(std::filesystem::path path, int line, const std::string& message);
  const std::filesystem::path& path() const { return path_; }
  int line() const { return line_; }  // 1-based; 0 when not about a line
  const std::string& message() const { return message_; }

 private:
  std::filesystem::path path_;
  int line_;
  std::string message_;
};

// ---- Atomic files ------------------------------------------------------

// Name of the temporary file a write goes to before the rename: "path.tmp-<pid>".
std::filesystem::path temp_path_for(const std::filesystem::path& path);

// Writes content to temp_path_for(path), then renames it over path, so a
// reader sees either the old file or the new one. Throws FileError (a
// std::runtime_error) naming the path and the system's reason.
void write_file_atomic(const std::filesystem::path& path, std::string_view content);

// Pretty-printed (2-space indent) JSON, written atomically.
void write_json_atomic(const std::filesystem::path& path, const nlohmann::json& j);

// ---- Folder locks ------------------------------------------------------

// An exclusive lock (flock) on a folder, held while the object lives, so that
// two processes never write one run or campaign folder at once. The kernel
// drops it when the process ends, however it ends; nothing is left in the
// folder. Throws FileError naming the folder when another process holds it.
// On a file system without flock the folder is simply not locked.
class FolderLock {
 public:
  FolderLock(const std::filesystem::path& dir, std::string_view what);
  ~FolderLock();
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

 private:
  int fd_ = -1;
};

// Shortest text that reads back to exactly the same double ("0.1", "1e-07").
std::string format_double(double v);

// ---- CSV time series ---------------------------------------------------

// One CSV cell: a number (written in round-trip precision), an integer, or
// text (quoted per RFC 4180 when it holds a comma, quote or line break).
class CsvCell {
 public:
  CsvCell(double v) : v_(v) {}
  template <std::integral T>
  CsvCell(T v) {
    if constexpr (std::is_signed_v<T>) v_ = static_cast<std::int64_t>(v);
    else v_ = static_cast<std::uint64_t>(v);
  }
  CsvCell(std::string s) : v_(std::move(s)) {}
  CsvCell(const char* s) : v_(std::string(s)) {}
  CsvCell(std::string_view s) : v_(std::string(s)) {}

  const std::variant<double, std::int64_t, std::uint64_t, std::string>& value() const { return v_; }
  std::string str() const;  // the text written to the file

 private:
  std::variant<double, std::int64_t, std::uint64_t, std::string> v_;
};

// Appends rows to a CSV file: a header row of column names, then one row per
// call, each flushed at once so a crash loses at most the row being written.
class CsvWriter {
 public:
  enum class Mode {
    truncate,  // start a new file
    append,    // continue an existing file (restart); its header must equal columns
  };

  CsvWriter(const std::filesystem::path& path, std::vector<std::string> columns,
            Mode mode = Mode::truncate);

  // A row must have exactly one cell per column, else std::invalid_argument.
  void row(std::span<const double> values);
  void row(std::span<const CsvCell> cells);
  void row(std::initializer_list<CsvCell> cells) { row(std::span<const CsvCell>(cells.begin(), cells.size())); }

  const std::vector<std::string>& columns() const { return columns_; }
  const std::filesystem::path& path() const { return path_; }
  std::size_t rows_written() const { return rows_; }  // rows written by this writer (not earlier runs)

 private:
  void check_width(std::size_t n) const;
  void put_line(const std::string& line);

  std::filesystem::path path_;
  std::vector<std::string> columns_;
  std::ofstream out_;
  std::size_t rows_ = 0;
};

}  // namespace frmdem::io
