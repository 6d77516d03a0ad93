#pragma once
/// @brief Little binary stream helpers for checkpoints: trivially copyable values, vectors of
/// them, strings and images, with a reader that names what was truncated.
#include <algorithm>
#include <cstdint>
#include <istream>
#include <ostream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "io/image.hpp"

namespace vscan::binary {

/// Types written as their bytes: plain structs and fixed-size Eigen matrices (which are not
/// formally trivially copyable, but hold nothing but their coefficients).
template <class T>
inline constexpr bool kRawBytes =
    std::is_standard_layout_v<T> && !std::is_pointer_v<T> && std::is_trivially_destructible_v<T>;

/// Writes values in the machine's own layout (a checkpoint is read back by the same build).
class Writer {
  public:
    explicit Writer(std::ostream& os) : os_(os) {}

    template <class T>
    void value(const T& v) {
        static_assert(kRawBytes<T>);
        os_.write(reinterpret_cast<const char*>(&v), sizeof(T));
    }
    template <class T>
    void vector(const std::vector<T>& v) {
        static_assert(kRawBytes<T>);
        value(uint64_t(v.size()));
        os_.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
    }
    void string(const std::string& s) {
        value(uint64_t(s.size()));
        os_.write(s.data(), std::streamsize(s.size()));
    }
    template <class T>
    void image(const Image<T>& im) {
        value(int32_t(im.width));
        value(int32_t(im.height));
        vector(im.data);
    }
    /// Throws std::runtime_error when the stream has failed (disk full, ...).
    void check(const std::string& what) const {
        if (!os_) throw std::runtime_error("cannot write " + what);
    }

  private:
    std::ostream& os_;
};

/// Reads what Writer wrote; every read throws std::runtime_error "<what>: truncated or
/// corrupt (<field>)" when the stream ends early or a size is implausible.
class Reader {
  public:
    Reader(std::istream& is, std::string what) : is_(is), what_(std::move(what)) {}

    template <class T>
    void value(T& v, const char* field) {
        static_assert(kRawBytes<T>);
        is_.read(reinterpret_cast<char*>(&v), sizeof(T));
        if (!is_) fail(field);
    }
    template <class T>
    [[nodiscard]] T value(const char* field) {
        T v{};
        value(v, field);
        return v;
    }
    /// A counted array. Read in chunks, so that a corrupt count fails at the stream's end
    /// rather than allocating what it claims; `expected` (when given) must match the count.
    template <class T>
    void vector(std::vector<T>& v, const char* field, uint64_t expected = kAny) {
        static_assert(kRawBytes<T>);
        const auto n = value<uint64_t>(field);
        if ((expected != kAny && n != expected) || n > (uint64_t(1) << 36) / sizeof(T)) fail(field);
        v.clear();
        constexpr uint64_t kChunk = (uint64_t(1) << 24) / sizeof(T) + 1;
        for (uint64_t done = 0; done < n;) {
            const uint64_t k = std::min(kChunk, n - done);
            v.resize(size_t(done + k));
            is_.read(reinterpret_cast<char*>(v.data() + done), std::streamsize(k * sizeof(T)));
            if (!is_) fail(field);
            done += k;
        }
    }
    static constexpr uint64_t kAny = ~uint64_t(0);
    void string(std::string& s, const char* field) {
        const auto n = value<uint64_t>(field);
        if (n > (uint64_t(1) << 36)) fail(field);
        s.clear();
        constexpr uint64_t kChunk = uint64_t(1) << 24;
        for (uint64_t done = 0; done < n;) {
            const uint64_t k = std::min(kChunk, n - done);
            s.resize(size_t(done + k));
            is_.read(s.data() + done, std::streamsize(k));
            if (!is_) fail(field);
            done += k;
        }
    }
    template <class T>
    void image(Image<T>& im, const char* field) {
        const auto w = value<int32_t>(field), h = value<int32_t>(field);
        if (w < 0 || h < 0 || w > 1 << 16 || h > 1 << 16) fail(field);
        vector(im.data, field, uint64_t(w) * uint64_t(h));
        im.width = w;
        im.height = h;
    }
    [[noreturn]] void fail(const char* field) const {
        throw std::runtime_error(what_ + ": truncated or corrupt (" + field + ")");
    }

  private:
    std::istream& is_;
    std::string what_;
};

}  // namespace vscan::binary
