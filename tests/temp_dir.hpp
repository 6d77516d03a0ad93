#pragma once
// A scratch directory for one test process: created empty, removed on destruction. The pid keeps
// test processes that ctest runs in parallel apart.
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <iterator>
#include <string>

namespace vscan::test_util {

namespace fs = std::filesystem;

struct TempDir {
    fs::path path;
    explicit TempDir(const std::string& name)
        : path(fs::temp_directory_path() /
               ("vscan_test_" + name + "_" + std::to_string(::getpid()))) {
        fs::remove_all(path);
        fs::create_directories(path);
    }
    /// Kept for a look when VSCAN_KEEP_TEST_DIRS is set.
    ~TempDir() {
        if (!std::getenv("VSCAN_KEEP_TEST_DIRS")) fs::remove_all(path);
    }
    [[nodiscard]] std::string file(const std::string& name) const { return (path / name).string(); }
    [[nodiscard]] size_t entries() const {
        return size_t(std::distance(fs::directory_iterator(path), fs::directory_iterator{}));
    }
};

}  // namespace vscan::test_util
