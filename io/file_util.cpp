#include "io/file_util.hpp"

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <system_error>

namespace vscan {

namespace fs = std::filesystem;

namespace {

/// A temporary name in the same directory as `path`, so the final rename never crosses a file
/// system (rename(2) is atomic only within one). The pid separates processes and the counter
/// separates threads of one process writing the same path.
std::string temporary_path(const std::string& path) {
    static std::atomic<unsigned> counter{0};
    return path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
}

void remove_quietly(const std::string& path) {
    std::error_code ec;
    fs::remove(path, ec);
}

// Temporaries being written right now, in fixed storage so that a signal handler can unlink
// them (unlink(2) is async-signal-safe; nothing here allocates on the handler's side).
constexpr int kSlots = 32;
constexpr size_t kPathMax = 4096;
char g_pending[kSlots][kPathMax];
std::atomic<bool> g_used[kSlots];

/// Registers `path` while it is being written; unregisters on destruction.
class PendingTemp {
  public:
    explicit PendingTemp(const std::string& path) {
        if (path.size() >= kPathMax) return;
        for (int i = 0; i < kSlots; ++i) {
            bool expected = false;
            if (g_used[i].load() || !g_used[i].compare_exchange_strong(expected, true)) continue;
            path.copy(g_pending[i], path.size());
            g_pending[i][path.size()] = 0;
            slot_ = i;
            return;
        }
    }
    ~PendingTemp() {
        if (slot_ >= 0) g_pending[slot_][0] = 0, g_used[slot_].store(false);
    }
    PendingTemp(const PendingTemp&) = delete;
    PendingTemp& operator=(const PendingTemp&) = delete;

  private:
    int slot_ = -1;
};

}  // namespace

void remove_pending_temporaries() {
    for (int i = 0; i < kSlots; ++i)
        if (g_used[i].load() && g_pending[i][0]) ::unlink(g_pending[i]);
}

void write_atomically(const std::string& path,
                      const std::function<void(const std::string&)>& write) {
    const std::string tmp = temporary_path(path);
    const PendingTemp pending(tmp);
    try {
        write(tmp);
    } catch (...) {
        remove_quietly(tmp);
        throw;
    }
    std::error_code ec;
    if (!fs::exists(tmp, ec)) {
        throw std::runtime_error("write_atomically: writer produced no file for '" + path + "'");
    }
    fs::rename(tmp, path, ec);
    if (ec) {
        remove_quietly(tmp);
        throw std::runtime_error("cannot rename '" + tmp + "' to '" + path + "': " + ec.message());
    }
}

void write_file_atomically(const std::string& path, const std::string& content) {
    write_atomically(path, [&](const std::string& tmp) {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) throw std::runtime_error("cannot open '" + tmp + "' for writing");
        out.write(content.data(), std::streamsize(content.size()));
        out.close();
        if (!out) throw std::runtime_error("error while writing '" + tmp + "'");
    });
}

void ensure_writable_directory(const std::string& dir) {
    if (dir.empty()) throw std::runtime_error("output directory name is empty");
    std::error_code ec;
    if (fs::exists(dir, ec)) {
        if (!fs::is_directory(dir, ec)) {
            throw std::runtime_error("'" + dir + "' exists and is not a directory");
        }
    } else {
        fs::create_directories(dir, ec);
        if (ec) {
            throw std::runtime_error("cannot create directory '" + dir + "': " + ec.message());
        }
    }
    if (::access(dir.c_str(), W_OK | X_OK) != 0) {
        throw std::runtime_error("directory '" + dir + "' is not writable");
    }
}

}  // namespace vscan
