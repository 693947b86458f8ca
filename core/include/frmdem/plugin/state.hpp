// What a plugin saves for a restart: named values, read back by name and
// kind. The run layer writes them into the checkpoint exactly (bit for bit)
// and shows them in state.yaml for reading by eye.
#pragma once
#include <frmdem/kernel/types.hpp>

#include <cstdint>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace frmdem {

class SavedState {
 public:
  using Value = std::variant<bool, std::int64_t, double, std::string, std::vector<double>>;

  // Adds or replaces a value; entries keep the order they were first set in.
  // One overload per kind, so that no number is silently converted.
  void set(const std::string& key, bool v) { put(key, Value(std::in_place_index<0>, v)); }
  void set(const std::string& key, std::int64_t v) { put(key, Value(std::in_place_index<1>, v)); }
  void set(const std::string& key, std::uint64_t v) { set(key, static_cast<std::int64_t>(v)); }
  void set(const std::string& key, int v) { set(key, static_cast<std::int64_t>(v)); }
  void set(const std::string& key, double v) { put(key, Value(std::in_place_index<2>, v)); }
  void set(const std::string& key, std::string v) { put(key, Value(std::in_place_index<3>, std::move(v))); }
  void set(const std::string& key, const char* v) { set(key, std::string(v)); }
  void set(const std::string& key, std::vector<double> v) { put(key, Value(std::in_place_index<4>, std::move(v))); }
  void set(const std::string& key, const Vec3& v) { set(key, std::vector<double>{v.x(), v.y(), v.z()}); }
  // A value as read back from a checkpoint.
  void put(const std::string& key, Value v);

  bool has(const std::string& key) const;
  bool empty() const { return entries_.empty(); }
  // Each throws std::runtime_error naming the key when it is missing or of another kind.
  bool flag(const std::string& key) const;
  std::int64_t integer(const std::string& key) const;
  double number(const std::string& key) const;
  const std::string& text(const std::string& key) const;
  const std::vector<double>& numbers(const std::string& key) const;
  Vec3 vec3(const std::string& key) const;

  const std::vector<std::pair<std::string, Value>>& entries() const { return entries_; }

 private:
  const Value& at(const std::string& key) const;
  std::vector<std::pair<std::string, Value>> entries_;
};

}  // namespace frmdem
