#pragma once
/// @brief Little binary stream helpers for checkpoints: trivially copyable values, vectors of
/// them, strings and images, with a reader that names what was truncated.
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
    template <class T>
    void vector(std::vector<T>& v, const char* field, uint64_t max_elements = uint64_t(1) << 34) {
        static_assert(kRawBytes<T>);
        const auto n = value<uint64_t>(field);
        if (n > max_elements) fail(field);
        v.resize(size_t(n));
        is_.read(reinterpret_cast<char*>(v.data()), std::streamsize(n * sizeof(T)));
        if (!is_) fail(field);
    }
    void string(std::string& s, const char* field, uint64_t max_size = uint64_t(1) << 32) {
        const auto n = value<uint64_t>(field);
        if (n > max_size) fail(field);
        s.resize(size_t(n));
        is_.read(s.data(), std::streamsize(n));
        if (!is_) fail(field);
    }
    template <class T>
    void image(Image<T>& im, const char* field) {
        const auto w = value<int32_t>(field), h = value<int32_t>(field);
        if (w < 0 || h < 0 || w > 1 << 16 || h > 1 << 16) fail(field);
        vector(im.data, field);
        if (im.data.size() != size_t(w) * size_t(h)) fail(field);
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
