// The one "did you mean" of frmdem.
#include <frmdem/config/suggest.hpp>

#include <algorithm>
#include <cctype>

namespace frmdem::config {

namespace {

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Optimal string alignment distance (Levenshtein plus adjacent transpositions).
std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::vector<std::size_t>> d(a.size() + 1, std::vector<std::size_t>(b.size() + 1));
  for (std::size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  }
  return d[a.size()][b.size()];
}

}  // namespace

// The closest option when it is plausibly a typo of `word`.
std::optional<std::string> closest(const std::string& word, const std::vector<std::string>& options) {
  std::optional<std::string> best;
  std::size_t best_d = 0;
  const std::string w = lower(word);
  for (const auto& o : options) {
    const std::size_t d = edit_distance(w, lower(o));
    const std::size_t limit = std::max<std::size_t>(1, std::max(w.size(), o.size()) / 3);
    if (d > limit || d >= o.size()) continue;
    if (!best || d < best_d) {
      best = o;
      best_d = d;
    }
  }
  return best;
}

std::string join(const std::vector<std::string>& items, const char* separator) {
  std::string out;
  for (const auto& i : items) {
    if (!out.empty()) out += separator;
    out += i;
  }
  return out;
}

}  // namespace frmdem::config
