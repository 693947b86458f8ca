// Binary checkpoint records, and plugins' saved states as records.
#include <frmdem/io/checkpoint.hpp>
#include <frmdem/io/files.hpp>
#include <frmdem/plugin/state.hpp>

#include <fmt/format.h>

#include <fstream>
#include <variant>
#include <iterator>

namespace frmdem {

namespace ckpt {

Reader::Reader(const std::filesystem::path& file) : path_(file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw io::FileError(file, 0, "cannot open the checkpoint file");
  bytes_.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void Reader::fail(const std::string& message) const {
  throw io::FileError(path_, 0, fmt::format("corrupt checkpoint file ({} bytes): {}", bytes_.size(), message));
}

void Reader::expect(std::uint64_t expected, const char* what) {
  if (bytes_.size() - at_ < sizeof expected) fail(fmt::format("truncated before the {}", what));
  if (get<std::uint64_t>() != expected) fail(fmt::format("bad {} at byte {}", what, at_ - sizeof expected));
}

std::size_t Reader::count(std::size_t element) {
  const auto n = get<std::uint64_t>();
  if (n > (bytes_.size() - at_) / element) fail(fmt::format("a length of {} at byte {} runs past the end", n, at_ - 8));
  return static_cast<std::size_t>(n);
}

void Reader::raw(void* p, std::size_t n) {
  if (n > bytes_.size() - at_) fail(fmt::format("truncated at byte {} (wanted {} more)", at_, n));
  if (n) std::memcpy(p, bytes_.data() + at_, n);
  at_ += n;
}

namespace {
constexpr std::uint64_t kStateMagic = 0x3154415453474c50ULL;  // "PLGSTAT1"
constexpr std::uint64_t kStateEnd = 0x20444e4554415453ULL;    // "STATEND "
}  // namespace

void put_state(Writer& w, const SavedState& s) {
  w.put(kStateMagic);
  w.put<std::uint64_t>(s.entries().size());
  for (const auto& [key, value] : s.entries()) {
    w.put(key);
    w.put<std::uint8_t>(static_cast<std::uint8_t>(value.index()));
    std::visit([&w](const auto& v) { w.put(v); }, value);
  }
  w.put(kStateEnd);
}

SavedState get_state(Reader& r) {
  r.expect(kStateMagic, "saved state mark");
  SavedState s;
  const auto n = r.get<std::uint64_t>();
  for (std::uint64_t k = 0; k < n; ++k) {
    const std::string key = r.get_string();
    switch (r.get<std::uint8_t>()) {
      case 0: s.put(key, SavedState::Value(std::in_place_index<0>, r.get<bool>())); break;
      case 1: s.put(key, SavedState::Value(std::in_place_index<1>, r.get<std::int64_t>())); break;
      case 2: s.put(key, SavedState::Value(std::in_place_index<2>, r.get<double>())); break;
      case 3: s.put(key, SavedState::Value(std::in_place_index<3>, r.get_string())); break;
      case 4: {
        std::vector<double> v;
        r.get(v);
        s.put(key, SavedState::Value(std::in_place_index<4>, std::move(v)));
        break;
      }
      default: r.fail(fmt::format("unknown kind of saved value '{}'", key));
    }
  }
  r.expect(kStateEnd, "saved state end mark");
  return s;
}

}  // namespace ckpt

}  // namespace frmdem
