#include "campaign_exec.hpp"

#include <frmdem/io/files.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <mutex>
#include <thread>

#include <spawn.h>
#include <sys/wait.h>

extern char** environ;

namespace fs = std::filesystem;

namespace frmdem::app {

namespace {

// A shell command as a child process, waited for. Unlike std::system this
// leaves the signal dispositions alone, so several workers can wait at once
// and the campaign's own SIGINT handler stays in place.
int shell(const std::string& cmd) {
  pid_t pid;
  const char* argv[] = {"/bin/sh", "-c", cmd.c_str(), nullptr};
  if (posix_spawn(&pid, "/bin/sh", nullptr, nullptr, const_cast<char**>(argv), environ) != 0) return -1;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return status;
}

std::atomic<bool> g_interrupted{false};
extern "C" void on_interrupt(int) { g_interrupted = true; }

// comparison/ from whatever completed, then the figures by the Python tool,
// when it and matplotlib are there; a run's numbers never depend on them, so
// a failure of the figures is only a warning.
void compare(const CampaignSpec& spec, const fs::path& dir, const fs::path& exe) {
  write_campaign_comparison(spec, dir);
  const fs::path tool = tools_dir(exe) / "campaign_plots.py";
  if (!fs::exists(tool)) return;
  const std::string cmd = fmt::format("/usr/bin/python3 '{}' '{}' --p-a {:.17g} --xi {:.17g} > '{}' 2>&1",
                                      tool.string(), dir.string(), spec.p_a, spec.xi,
                                      (dir / "comparison" / "plots.log").string());
  if (shell(cmd) != 0)
    fmt::print(stderr, "warning: figures not made: see {}\n", (dir / "comparison" / "plots.log").string());
}

struct Outcome {
  int code = 0;
  bool interrupted = false;
  double seconds = 0;
};

Outcome run_one(const CampaignJob& j, const CampaignSpec& spec, const CampaignOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::string cmd =
      fmt::format("'{}' run '{}' --out '{}' --threads {} --checkpoint-every {:.17g} --quiet{}{} > '{}' 2>&1",
                  options.frmdem_exe.string(), j.file.string(), j.folder.string(), spec.threads,
                  options.checkpoint_every, j.resume ? " --resume" : "",
                  options.max_particles > 0 ? fmt::format(" --max-particles {}", options.max_particles) : "",
                  (j.folder / "stdout.txt").string());
  const int rc = shell(cmd);
  Outcome o;
  o.code = WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
  o.interrupted = o.code == 130 || (WIFSIGNALED(rc) && (WTERMSIG(rc) == SIGINT || WTERMSIG(rc) == SIGTERM));
  o.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return o;
}

void print_outcome(const CampaignJob& j, const Outcome& o) {
  const std::string log = (j.folder / "log.txt").string();
  if (o.code == 0)
    fmt::print("  {:<24} completed ({:.0f} s)\n", j.run->label, o.seconds);
  else if (o.interrupted)  // a checkpoint was written: the next invocation resumes it
    fmt::print("  {:<24} interrupted ({:.0f} s), resumable: see {}\n", j.run->label, o.seconds, log);
  else
    fmt::print("  {:<24} FAILED ({:.0f} s), exit {}: see {}\n", j.run->label, o.seconds, o.code, log);
  std::fflush(stdout);
}

// The runs not yet completed, `width` at a time; none starts after one was interrupted.
void run_all(const std::vector<CampaignJob>& jobs, const CampaignSpec& spec, const CampaignOptions& options,
             int width) {
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};  // a run was interrupted (Ctrl-C reaches the whole group): start no more
  std::mutex print;
  auto worker = [&] {
    for (;;) {
      if (stop) return;
      const std::size_t k = next.fetch_add(1);
      if (k >= jobs.size()) return;
      const CampaignJob& j = jobs[k];
      if (j.skip) continue;
      if (stop || g_interrupted) return;
      const Outcome o = run_one(j, spec, options);
      if (o.interrupted) stop = true;
      if (!options.quiet) {
        std::lock_guard<std::mutex> lock(print);
        print_outcome(j, o);
      }
    }
  };
  // Ctrl-C reaches the runs (same process group) and this process: the runs
  // checkpoint and stop, and no new run starts.
  g_interrupted = false;
  auto old_int = std::signal(SIGINT, on_interrupt);
  auto old_term = std::signal(SIGTERM, on_interrupt);
  std::vector<std::thread> pool;
  for (int t = 0; t < width; ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  std::signal(SIGINT, old_int);
  std::signal(SIGTERM, old_term);
  if (g_interrupted && !options.quiet) fmt::print("interrupted: no further run started\n");
}

void print_dry_run(const std::vector<CampaignJob>& jobs) {
  for (const CampaignJob& j : jobs)
    fmt::print("{:<24} {} ({})\n", j.run->label, j.new_file.string(),
               j.skip ? "completed"
                      : (j.resume ? "to resume from its checkpoint"
                                  : (j.new_file != j.file ? "to run again: its run file changes" : "to run")));
}

}  // namespace

fs::path tools_dir(const fs::path& exe) { return exe.parent_path().parent_path() / "share" / "frmdem" / "tools"; }

int run_campaign(const CampaignSpec& spec, PluginRegistry& registry, const CampaignOptions& options) {
  const fs::path dir = options.out_dir.empty() ? fs::path("runs") / spec.file.stem() : options.out_dir;
  if (options.compare_only) {
    if (!fs::is_directory(dir / "runs"))
      throw std::runtime_error("campaign folder " + dir.string() + " has no runs/ to compare");
    compare(spec, dir, options.frmdem_exe);
    if (!options.quiet) fmt::print("comparison written to {}\n", (dir / "comparison").string());
    return 0;
  }
  fs::create_directories(dir / "runs");
  // Two campaigns on one folder would start the same runs twice.
  const io::FolderLock lock(dir, "campaign folder");
  // Every run file is written and validated before anything runs.
  const std::vector<CampaignJob> jobs = prepare_campaign_runs(spec, registry, dir, options.dry_run);
  if (options.dry_run) {
    if (!options.quiet) print_dry_run(jobs);
    return 0;
  }
  commit_campaign_files(jobs);
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int width = std::max(1, options.jobs > 0 ? options.jobs : cores / spec.threads);
  std::size_t to_run = 0;
  for (const CampaignJob& j : jobs) to_run += !j.skip;
  if (!options.quiet)
    fmt::print("campaign '{}': {} runs ({} already completed), {} at once, {} thread(s) each, folder {}\n", spec.name,
               jobs.size(), jobs.size() - to_run, width, spec.threads, dir.string());
  run_all(jobs, spec, options, width);
  compare(spec, dir, options.frmdem_exe);
  bool all = true;
  for (const CampaignJob& j : jobs) all &= campaign_run_completed(j.folder);
  if (!options.quiet) fmt::print("comparison written to {}\n", (dir / "comparison").string());
  return all ? 0 : 3;
}

}  // namespace frmdem::app
