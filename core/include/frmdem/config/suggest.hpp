// "Did you mean": the one rule frmdem uses to suggest a name for a typo
// (keys, choices, plugin names, campaign keys).
#pragma once
#include <optional>
#include <string>
#include <vector>

namespace frmdem::config {

// The closest of `options` when it is plausibly a typo of `word`: at most a
// third of the longer word's letters wrong (at least one), case ignored, an
// adjacent transposition counting as one.
std::optional<std::string> closest(const std::string& word, const std::vector<std::string>& options);

// "a, b, c".
std::string join(const std::vector<std::string>& items, const char* separator = ", ");

}  // namespace frmdem::config
