// Mutated run and campaign files (types, units, keys, values, indentation,
// truncation, stray bytes): loading one either succeeds or throws a
// ConfigError that names the file, a line and a column. Never a crash, a
// hang, or another exception type. FRMDEM_FUZZ_MUTANTS sets the count per
// file (default 150; the `stress` ctest runs 4000).
#include "../cli_support.hpp"
#include "frmdem_test/support.hpp"

#include <frmdem/run/campaign.hpp>
#include <frmdem/run/run.hpp>

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace frmdem;
using frmdem::test::slurp;

namespace {

std::vector<std::string> split_lines(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  for (std::string l; std::getline(ss, l);) out.push_back(l);
  return out;
}

std::string join_lines(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l + "\n";
  return s;
}

// Replaces the match number `which` (mod the count) of `re` in `line`.
bool replace_nth(std::string& line, const std::regex& re, std::size_t which, const std::string& by) {
  std::vector<std::pair<std::size_t, std::size_t>> hits;
  for (auto it = std::sregex_iterator(line.begin(), line.end(), re); it != std::sregex_iterator(); ++it)
    hits.emplace_back(static_cast<std::size_t>(it->position()), static_cast<std::size_t>(it->length()));
  if (hits.empty()) return false;
  const auto [at, len] = hits[which % hits.size()];
  line.replace(at, len, by);
  return true;
}

class Mutator {
 public:
  explicit Mutator(std::uint64_t seed) : rng_(seed) {}

  std::string operator()(const std::string& text, std::string& what) {
    auto lines = split_lines(text);
    const std::size_t k = pick(lines.size());
    std::string& line = lines[k];
    static const std::vector<std::string> values = {
        "", "-1", "0", "1e400", "-1e400", "nan", ".nan", "inf", ".inf", "abc", "[1, 2]", "{a: 1}", "\"\"", "[]",
        "{}", "1 parsec", "3 kg", "5 mm", "true", "~", "0x10", "1e-300", "99999999999999999999", "-0", "[", "{",
        "'", "&a", "*a", "!!binary x", "1 mm/s", "%", "1e9", "-2929", "2.5", "1 1", "1 MPa", "0 deg", "90 deg",
        "1e30 m", "[0, 0]", "[a, b, c]", "1/0", "mm", "NaN kPa", "- x"};
    static const std::vector<std::string> units = {"mm", "m", "kPa", "MPa", "GPa", "deg", "s", "ms", "kg", "%",
                                                   "kg/m^3", "J", "N", "m/s", "1/s", "rad", "parsec", ""};
    static const std::regex number(R"([-+]?[0-9]*\.?[0-9]+(e[-+]?[0-9]+)?)");
    static const std::regex unit(R"(\b(mm|m|kPa|MPa|GPa|deg|s|ms|kg/m\^3|%|J)\b)");
    static const std::regex value(R"(:\s*[^,}\]#]+)");
    static const std::regex key(R"([A-Za-z_][A-Za-z_0-9]*(?=:))");
    switch (pick(12)) {
      case 0:
        what = "delete line";
        lines.erase(lines.begin() + static_cast<std::ptrdiff_t>(k));
        break;
      case 1:
        what = "duplicate line";
        lines.insert(lines.begin() + static_cast<std::ptrdiff_t>(k), line);
        break;
      case 2: {
        what = "truncate";
        const std::string all = join_lines(lines);
        return all.substr(0, pick(all.size() + 1));
      }
      case 3:
        what = "value";
        if (!replace_nth(line, value, pick(8), ": " + values[pick(values.size())])) line += " " + values[pick(values.size())];
        break;
      case 4:
        what = "number";
        replace_nth(line, number, pick(8), values[pick(values.size())]);
        break;
      case 5:
        what = "unit";
        replace_nth(line, unit, pick(8), units[pick(units.size())]);
        break;
      case 6: {
        what = "key";
        std::smatch m;
        std::string copy = line;
        if (std::regex_search(copy, m, key)) {
          std::string name = m.str();
          if (pick(2) == 0 && name.size() > 1) name.erase(pick(name.size()), 1);
          else name.insert(pick(name.size() + 1), 1, static_cast<char>('a' + pick(26)));
          line.replace(static_cast<std::size_t>(m.position()), static_cast<std::size_t>(m.length()), name);
        }
        break;
      }
      case 7:
        what = "indent";
        if (pick(3) == 0) line.insert(0, "\t");
        else if (pick(2) == 0) line.insert(0, "  ");
        else if (line.rfind("  ", 0) == 0) line.erase(0, 2);
        break;
      case 8: {
        what = "stray byte";
        static const std::string bytes = std::string("\t\r:{}[],&*!|>'\"%@`#-?\x01\x7f\xff\xc3", 23);
        line.insert(pick(line.size() + 1), 1, bytes[pick(bytes.size())]);
        break;
      }
      case 9:
        what = "swap lines";
        std::swap(line, lines[pick(lines.size())]);
        break;
      case 10:
        what = "value becomes a map";
        replace_nth(line, value, pick(8), ":\n" + std::string(2 + pick(6), ' ') + "x: " + values[pick(values.size())]);
        break;
      default:
        what = "two mutations";
        {
          std::string w1, w2;
          return (*this)((*this)(join_lines(lines), w1), w2);
        }
    }
    return join_lines(lines);
  }

 private:
  std::size_t pick(std::size_t n) { return n == 0 ? 0 : std::uniform_int_distribution<std::size_t>(0, n - 1)(rng_); }
  std::mt19937_64 rng_;
};

int mutants_per_file() {
  const char* e = std::getenv("FRMDEM_FUZZ_MUTANTS");
  return e ? std::max(1, std::atoi(e)) : 150;
}

}  // namespace

TEST(ConfigFuzz, MutatedFilesLoadOrFailAtALine) {
  // A copy of examples/ (the files some of them read come along).
  const fs::path dir = fs::temp_directory_path() / ("frmdem_fuzz_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::copy(FRMDEM_SOURCE_DIR "/examples", dir, fs::copy_options::recursive);
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".yaml") files.push_back(e.path());
  for (const char* t : {"/tests/data/campaign/tiny_run.yaml"}) {
    fs::copy_file(std::string(FRMDEM_SOURCE_DIR) + t, dir / fs::path(t).filename());
    files.push_back(dir / fs::path(t).filename());
  }
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 8u);

  const int n = mutants_per_file();
  int loaded = 0, refused = 0;
  std::vector<std::string> bad;
  std::size_t kept = 0;
  const std::regex where(R"(^[^:]+:[0-9]+:[0-9]+: .+)");
  for (std::size_t f = 0; f < files.size(); ++f) {
    const std::string original = slurp(files[f]);
    const bool campaign = original.find("\npressures:") != std::string::npos;
    const fs::path mutant = dir / (campaign ? "mutant_campaign.yaml" : "mutant.yaml");
    Mutator mutate(0x5eed0000 + f);
    for (int m = 0; m < n; ++m) {
      std::string what;
      const std::string text = mutate(original, what);
      std::ofstream(mutant, std::ios::binary | std::ios::trunc) << text;
      const std::string tag = fmt::format("{} #{} ({})", files[f].filename().string(), m, what);
      try {
        if (campaign) load_campaign(mutant, test::registry());
        else load_run_spec(mutant, test::registry());
        ++loaded;
      } catch (const config::ConfigError& e) {
        ++refused;
        const std::string msg = e.what();
        // The location is in the mutant or in a file it names (a campaign's run file).
        if (e.where().line <= 0 || e.where().column <= 0 || e.where().file.empty() || !std::regex_search(msg, where))
          bad.push_back(tag + ": no file:line:column in \"" + msg + "\"");
      } catch (const std::exception& e) {
        bad.push_back(tag + ": " + typeid(e).name() + ": " + e.what());
      }
      if (bad.size() > kept) {  // keep the file for the failure message
        const fs::path copy = fs::temp_directory_path() / fmt::format("frmdem_fuzz_failure_{}.yaml", kept);
        fs::copy_file(mutant, copy, fs::copy_options::overwrite_existing);
        bad.back() += " (kept as " + copy.string() + ")";
        kept = bad.size();
      }
      if (bad.size() > 20) break;
    }
  }
  for (const auto& b : bad) ADD_FAILURE() << b;
  // The mutations must reach both outcomes, or the test proves nothing.
  EXPECT_GT(refused, n * static_cast<int>(files.size()) / 3);
  EXPECT_GT(loaded, n * static_cast<int>(files.size()) / 20);
  RecordProperty("loaded", loaded);
  RecordProperty("refused", refused);
  fs::remove_all(dir);
}
