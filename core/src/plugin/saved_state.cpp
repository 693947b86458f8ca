#include <frmdem/plugin/state.hpp>

#include <fmt/format.h>

#include <stdexcept>

namespace frmdem {

namespace {

const char* kind_of(const SavedState::Value& v) {
  static constexpr const char* kNames[] = {"a flag", "an integer", "a number", "a text", "a list of numbers"};
  return kNames[v.index()];
}

template <class T>
const T& get_as(const SavedState::Value& v, const std::string& key, const char* wanted) {
  if (const T* x = std::get_if<T>(&v)) return *x;
  throw std::runtime_error(fmt::format("saved state: '{}' is {}, not {}", key, kind_of(v), wanted));
}

}  // namespace

void SavedState::put(const std::string& key, Value v) {
  for (auto& [k, old] : entries_)
    if (k == key) {
      old = std::move(v);
      return;
    }
  entries_.emplace_back(key, std::move(v));
}

bool SavedState::has(const std::string& key) const {
  for (const auto& [k, v] : entries_)
    if (k == key) return true;
  return false;
}

const SavedState::Value& SavedState::at(const std::string& key) const {
  for (const auto& [k, v] : entries_)
    if (k == key) return v;
  throw std::runtime_error(fmt::format("saved state: no '{}'", key));
}

bool SavedState::flag(const std::string& key) const { return get_as<bool>(at(key), key, "a flag"); }
std::int64_t SavedState::integer(const std::string& key) const {
  return get_as<std::int64_t>(at(key), key, "an integer");
}
double SavedState::number(const std::string& key) const { return get_as<double>(at(key), key, "a number"); }
const std::string& SavedState::text(const std::string& key) const {
  return get_as<std::string>(at(key), key, "a text");
}
const std::vector<double>& SavedState::numbers(const std::string& key) const {
  return get_as<std::vector<double>>(at(key), key, "a list of numbers");
}
Vec3 SavedState::vec3(const std::string& key) const {
  const auto& v = numbers(key);
  if (v.size() != 3) throw std::runtime_error(fmt::format("saved state: '{}' has {} numbers, not 3", key, v.size()));
  return Vec3(v[0], v[1], v[2]);
}

}  // namespace frmdem
