// Line-by-line logging to stderr. Each call writes and flushes one whole line, so logs
// stream as the work goes and interleave cleanly with progress output.
#pragma once

#include <string>
#include <string_view>

namespace semvis {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3, kQuiet = 4 };

void SetLogLevel(LogLevel level);
LogLevel GetLogLevel();

void LogDebug(std::string_view message);
void LogInfo(std::string_view message);
void LogWarning(std::string_view message);
void LogError(std::string_view message);

// A progress line for long steps: on a terminal it redraws in place ("\r"), otherwise it is
// silent, so that logs written to files stay free of progress noise.
void LogProgress(std::string_view stage, long done, long total);
void EndProgress();

}  // namespace semvis
