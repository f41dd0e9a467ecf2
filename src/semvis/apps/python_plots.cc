#include "semvis/apps/python_plots.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <algorithm>

#include "semvis/core/log.h"

extern char** environ;

namespace semvis::apps {
namespace {

#ifndef SEMVIS_PLOTS_PY
#define SEMVIS_PLOTS_PY ""
#endif

std::string EnvOr(const char* name, const std::string& fallback) {
  const char* value = std::getenv(name);
  return value != nullptr && *value != '\0' ? std::string(value) : fallback;
}

// The one line to show of a child's stderr: the first, or the last of a Python traceback.
std::string Reason(const std::string& text) {
  std::vector<std::string> lines;
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = std::min(text.find('\n', start), text.size());
    if (end > start) lines.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  if (lines.empty()) return "";
  return lines.front().rfind("Traceback", 0) == 0 ? lines.back() : lines.front();
}

// Reads `fd` to its end or the deadline; false when the deadline passed first.
bool ReadUntilEof(int fd, std::chrono::steady_clock::time_point deadline, std::string* out) {
  char buffer[4096];
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return false;
    pollfd p{fd, POLLIN, 0};
    const int ready = ::poll(&p, 1, static_cast<int>(std::min<long long>(left.count(), 1000)));
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    const ssize_t n = ::read(fd, buffer, sizeof(buffer));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return true;  // EOF (or an error: the child's exit status tells)
    if (out->size() < 65536) out->append(buffer, static_cast<std::size_t>(n));
  }
}

}  // namespace

ProcessResult RunProcess(const std::vector<std::string>& argv, double timeout_s) {
  ProcessResult result;
  if (argv.empty()) {
    result.problem = "no program";
    return result;
  }
  int pipe_fds[2];
  if (::pipe2(pipe_fds, O_CLOEXEC) != 0) {
    result.problem = std::string("pipe: ") + std::strerror(errno);
    return result;
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, pipe_fds[1], 2);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int spawned = ::posix_spawn(&pid, argv[0].c_str(), &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(pipe_fds[1]);
  if (spawned != 0) {
    ::close(pipe_fds[0]);
    result.problem = argv[0] + ": cannot run (" + std::strerror(spawned) + ")";
    return result;
  }
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<long long>(timeout_s * 1000.0));
  const bool finished = ReadUntilEof(pipe_fds[0], deadline, &result.stderr_text);
  ::close(pipe_fds[0]);
  if (!finished) {
    ::kill(pid, SIGKILL);
    char seconds[32];
    std::snprintf(seconds, sizeof(seconds), "%g", timeout_s);
    result.problem = argv[0] + ": killed after " + seconds + " s";
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (finished && WIFEXITED(status)) result.exit_code = WEXITSTATUS(status);
  if (finished && WIFSIGNALED(status)) result.problem = argv[0] + ": killed by signal " + std::to_string(WTERMSIG(status));
  return result;
}

bool DrawWithPython(const PythonPlotRequest& request) {
  const std::string python = EnvOr("SEMVIS_PYTHON", "/usr/bin/python3");
  const std::string script = EnvOr("SEMVIS_PLOTS_PY", SEMVIS_PLOTS_PY);
  const std::string fallback = (request.name.empty() ? request.output.string() : request.name) +
                               ": drawn without matplotlib (plain raster figure): ";
  double timeout_s = request.timeout_s;
  if (const char* text = std::getenv("SEMVIS_PLOTS_TIMEOUT_S"); text != nullptr && *text != '\0') {
    char* end = nullptr;
    const double value = std::strtod(text, &end);
    if (*end != '\0' || !(value > 0) || !std::isfinite(value)) {
      LogWarning(fallback + "SEMVIS_PLOTS_TIMEOUT_S must be a positive number of seconds, got \"" + text + "\"");
      return false;
    }
    timeout_s = value;
  }
  if (::access(python.c_str(), X_OK) != 0) {
    LogWarning(fallback + python + " not found (set SEMVIS_PYTHON)");
    return false;
  }
  if (script.empty() || ::access(script.c_str(), R_OK) != 0) {
    LogWarning(fallback + (script.empty() ? std::string("no plots.py") : script + " not found") +
               " (set SEMVIS_PLOTS_PY)");
    return false;
  }
  std::vector<std::string> argv = {python, script, "--kind", request.kind};
  for (const std::filesystem::path& input : request.inputs) argv.push_back(input.string());
  argv.insert(argv.end(), request.extra_args.begin(), request.extra_args.end());
  argv.push_back("-o");
  argv.push_back(request.output.string());
  const ProcessResult run = RunProcess(argv, timeout_s);
  if (run.exit_code == 0) return true;
  std::string why = !run.problem.empty() ? run.problem : Reason(run.stderr_text);
  if (why.empty()) why = script + " exited with " + std::to_string(run.exit_code);
  LogWarning(fallback + why);
  return false;
}

}  // namespace semvis::apps
