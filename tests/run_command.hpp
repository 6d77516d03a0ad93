#pragma once
// Runs a shell command for the end-to-end CLI tests: its exit code and what it printed.
#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace vscan::test_util {

/// Runs `cmd` through the shell; returns its exit code (-1 when it could not run or did not
/// exit) and stores its stdout in `out` (append " 2>&1" to `cmd` for stderr too).
inline int run_command(const std::string& cmd, std::string* out = nullptr) {
    FILE* pipe = popen(cmd.c_str(), "r");
    if (!pipe) return -1;
    std::string text;
    char buf[4096];
    while (size_t n = fread(buf, 1, sizeof buf, pipe)) text.append(buf, n);
    const int status = pclose(pipe);
    if (out) *out = text;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace vscan::test_util
