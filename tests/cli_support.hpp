// Runs the frmdem binary of the build tree from the tests, output captured.
#pragma once
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace frmdem::test {

struct CliResult {
  int code;
  std::string out;  // stdout and stderr
};

// `frmdem ARGS` in folder `cwd`; the exit code (-1 if it did not exit).
inline CliResult run_cli(const std::string& args, const std::filesystem::path& cwd) {
  const std::string cmd = "cd '" + cwd.string() + "' && '" FRMDEM_BINARY_DIR "/bin/frmdem' " + args + " 2>&1";
  CliResult r{0, ""};
  FILE* p = popen(cmd.c_str(), "r");
  std::array<char, 4096> buf{};
  while (fgets(buf.data(), buf.size(), p)) r.out += buf.data();
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// Writes `text` to dir/run.yaml and runs it into dir/out on one thread, quiet.
// The run's exit code and output; its summary is dir/out/summary.json.
inline CliResult run_file(const std::filesystem::path& dir, const std::string& text) {
  std::ofstream(dir / "run.yaml") << text;
  return run_cli("run run.yaml --out out --quiet --threads 1", dir);
}

// A whole file as bytes (empty if it cannot be read).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace frmdem::test
