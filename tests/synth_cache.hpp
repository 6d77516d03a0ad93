#pragma once
// Synthetic sequences that tests scan, generated once and then cached. The cache is
// $VSCAN_TEST_DATA when that is set (tools/sanitize.sh points it at the release build's cache,
// so the sanitizer run scans the same sequences without generating them again under ASan; the
// generator itself is sanitized by the datasets tests), else the build directory's test_data/.
// A sequence is generated into a private directory and renamed into place, so test processes
// that ctest runs at once never see a half-written one.
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "datasets/synth.hpp"
#include "short_run.hpp"

namespace vscan::test_util {

namespace fs = std::filesystem;

inline fs::path test_data_dir() {
    const char* env = std::getenv("VSCAN_TEST_DATA");
    if (env != nullptr && *env != '\0') return fs::path(env);
    return fs::path(VSCAN_BINARY_DIR) / "test_data";
}

/// Moves a finished directory `tmp` to `dir` unless another process got there first (then
/// `tmp` is removed). A `dir` left incomplete by an older, non-atomic writer is replaced.
inline void publish_dir(const fs::path& tmp, const fs::path& dir, const fs::path& marker) {
    std::error_code ec;
    if (fs::exists(dir) && !fs::exists(dir / marker)) fs::remove_all(dir, ec);
    fs::rename(tmp, dir, ec);
    if (ec) fs::remove_all(tmp, ec);
}

/// Copies the TUM file list `from` (rgb.txt, depth.txt) to `to`: its comment and blank lines,
/// and the entries whose index (0 for the first entry) `keep` accepts.
template <class Keep>
inline void copy_file_list(const fs::path& from, const fs::path& to, const Keep& keep) {
    std::ifstream in(from);
    std::ofstream out(to);
    std::string line;
    int entry = 0;
    while (std::getline(in, line)) {
        if (line.empty() || line[0] == '#')
            out << line << "\n";
        else if (keep(entry++))
            out << line << "\n";
    }
}

inline fs::path private_tmp(const fs::path& dir) {
    return fs::path(dir.string() + ".tmp." + std::to_string(::getpid()));
}

/// The sequence `name` of the cache, generated from `config` when it is not there yet. The name
/// must change whenever the config does.
inline fs::path cached_synthetic_sequence(const std::string& name,
                                          const datasets::SynthConfig& config) {
    const fs::path dir = test_data_dir() / name;
    if (fs::exists(dir / "groundtruth.txt")) return dir;
    fs::create_directories(test_data_dir());
    const fs::path tmp = private_tmp(dir);
    fs::remove_all(tmp);
    datasets::write_synthetic_sequence(tmp.string(), config);
    publish_dir(tmp, dir, "groundtruth.txt");
    return dir;
}

}  // namespace vscan::test_util
