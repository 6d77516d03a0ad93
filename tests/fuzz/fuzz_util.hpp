#pragma once
// Shared by the libFuzzer targets: a per-process scratch directory and the rule every reader
// must keep on bad input (a std::runtime_error / std::invalid_argument naming its input; any
// other exception, a crash, a leak or undefined behaviour is a finding).
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

namespace vscan::fuzz {

/// A directory for this fuzzing process, removed at exit.
inline const std::filesystem::path& scratch() {
    static const std::filesystem::path dir = [] {
        auto p =
            std::filesystem::temp_directory_path() / ("vscan_fuzz_" + std::to_string(::getpid()));
        std::filesystem::create_directories(p);
        std::atexit([] {
            std::error_code ec;
            std::filesystem::remove_all(std::filesystem::temp_directory_path() /
                                            ("vscan_fuzz_" + std::to_string(::getpid())),
                                        ec);
        });
        return p;
    }();
    return dir;
}

inline void write_file(const std::filesystem::path& path, std::string_view bytes) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
}

/// An error message must name the input it is about.
inline void require_named(const std::string& message, const std::string& name) {
    if (message.find(name) == std::string::npos) {
        std::fprintf(stderr, "error message does not name '%s': %s\n", name.c_str(),
                     message.c_str());
        std::abort();
    }
}

[[noreturn]] inline void fail(const char* what) {
    std::fprintf(stderr, "invariant broken: %s\n", what);
    std::abort();
}

}  // namespace vscan::fuzz
