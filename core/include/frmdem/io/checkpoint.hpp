// Binary records of a checkpoint: raw little-endian values in a fixed order,
// so doubles come back bit for bit. A record starts with a magic word and a
// version and ends with an end mark, so a truncated or foreign file is an
// error naming it, never a silently wrong state.
#pragma once

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace frmdem {
class SavedState;
}

namespace frmdem::ckpt {

class Writer {
 public:
  template <class T>
    requires std::is_arithmetic_v<T>
  void put(T v) { raw(&v, sizeof v); }
  void put(const std::string& s) {
    put<std::uint64_t>(s.size());
    raw(s.data(), s.size());
  }
  // Vectors of numbers or of Vec3 (three packed doubles).
  template <class T>
  void put(const std::vector<T>& v) {
    static_assert(std::is_arithmetic_v<T> || sizeof(T) == 3 * sizeof(double));
    put<std::uint64_t>(v.size());
    raw(v.data(), v.size() * sizeof(T));
  }
  const std::string& bytes() const { return bytes_; }

 private:
  void raw(const void* p, std::size_t n) { bytes_.append(static_cast<const char*>(p), n); }
  std::string bytes_;
};

class Reader {
 public:
  // Reads the whole file; io::FileError if it cannot be read.
  explicit Reader(const std::filesystem::path& file);
  template <class T>
    requires std::is_arithmetic_v<T>
  T get() {
    T v;
    raw(&v, sizeof v);
    return v;
  }
  std::string get_string() {
    std::string s(count(1), '\0');
    raw(s.data(), s.size());
    return s;
  }
  template <class T>
  void get(std::vector<T>& v) {
    static_assert(std::is_arithmetic_v<T> || sizeof(T) == 3 * sizeof(double));
    v.resize(count(sizeof(T)));
    raw(v.data(), v.size() * sizeof(T));
  }
  // The next word must be `expected` (a magic or end mark), else an io::FileError naming `what`.
  void expect(std::uint64_t expected, const char* what);
  [[noreturn]] void fail(const std::string& message) const;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::size_t count(std::size_t element);
  void raw(void* p, std::size_t n);
  std::filesystem::path path_;
  std::string bytes_;
  std::size_t at_ = 0;
};

// A plugin's saved state as one record, each value with its kind, exactly.
void put_state(Writer& w, const SavedState& s);
SavedState get_state(Reader& r);

}  // namespace frmdem::ckpt
