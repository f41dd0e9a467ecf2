#include "semvis/core/log.h"

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <mutex>

namespace semvis {
namespace {

std::atomic<int> g_level{static_cast<int>(LogLevel::kInfo)};
std::mutex g_mutex;
bool g_progress_open = false;

void Write(LogLevel level, const char* tag, std::string_view message) {
  if (static_cast<int>(level) < g_level.load()) return;
  std::lock_guard<std::mutex> lock(g_mutex);
  if (g_progress_open) {
    std::fputc('\n', stderr);
    g_progress_open = false;
  }
  std::fprintf(stderr, "%s%.*s\n", tag, static_cast<int>(message.size()), message.data());
  std::fflush(stderr);
}

}  // namespace

void SetLogLevel(LogLevel level) { g_level.store(static_cast<int>(level)); }
LogLevel GetLogLevel() { return static_cast<LogLevel>(g_level.load()); }

void LogDebug(std::string_view message) { Write(LogLevel::kDebug, "debug: ", message); }
void LogInfo(std::string_view message) { Write(LogLevel::kInfo, "", message); }
void LogWarning(std::string_view message) { Write(LogLevel::kWarning, "warning: ", message); }
void LogError(std::string_view message) { Write(LogLevel::kError, "error: ", message); }

void LogProgress(std::string_view stage, long done, long total) {
  if (g_level.load() > static_cast<int>(LogLevel::kInfo) || !isatty(fileno(stderr))) return;
  std::lock_guard<std::mutex> lock(g_mutex);
  std::fprintf(stderr, "\r%.*s: %ld/%ld", static_cast<int>(stage.size()), stage.data(), done,
               total);
  std::fflush(stderr);
  g_progress_open = true;
}

void EndProgress() {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (g_progress_open) {
    std::fputc('\n', stderr);
    std::fflush(stderr);
    g_progress_open = false;
  }
}

}  // namespace semvis
