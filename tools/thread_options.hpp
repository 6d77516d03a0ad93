#pragma once
/// @brief The `--threads N` option of the commands that run long, and the limit it sets.
#include <cstddef>
#include <memory>
#include <string>

#include <tbb/global_control.h>
#include <CLI/CLI.hpp>

namespace vscan::cli {

inline void add_threads_option(CLI::App* c, int& threads) {
    c->add_option("--threads", threads, "Worker threads (0: all cores)")
        ->check(CLI::NonNegativeNumber);
}

/// At most `threads` worker threads while the returned object lives (nothing for 0: all cores).
[[nodiscard]] inline std::unique_ptr<tbb::global_control> limit_threads(int threads) {
    if (threads <= 0) return nullptr;
    return std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                 size_t(threads));
}

}  // namespace vscan::cli
