#pragma once
/// @brief Progress on stderr that suits where it goes: on a terminal one line redrawn in place
/// (`\r`), in a log or CI a plain line every few seconds and at the end, instead of thousands of
/// carriage returns.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

namespace vscan::cli {

class ProgressLine {
  public:
    explicit ProgressLine(double log_interval_s = 5.0)
        : tty_(isatty(fileno(stderr)) != 0), interval_(log_interval_s) {}

    /// @brief Shows `text`; off a terminal only every log interval, or when `last`.
    void show(const std::string& text, bool last = false) {
        const auto now = std::chrono::steady_clock::now();
        if (tty_) {
            std::fprintf(stderr, "\r%s", text.c_str());
            open_ = true;
        } else if (last || !shown_ ||
                   std::chrono::duration<double>(now - last_).count() >= interval_) {
            std::fprintf(stderr, "%s\n", text.c_str());
            last_ = now;
            shown_ = true;
        }
        std::fflush(stderr);
    }
    /// @brief Ends a line redrawn in place (before a warning or the summary).
    void break_line() {
        if (open_) std::fprintf(stderr, "\n");
        open_ = false;
    }
    [[nodiscard]] bool tty() const { return tty_; }

  private:
    bool tty_;
    double interval_;
    bool open_ = false, shown_ = false;
    std::chrono::steady_clock::time_point last_{};
};

}  // namespace vscan::cli
