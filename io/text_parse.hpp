#pragma once
/// @brief Internal helpers for the line-oriented text formats of io/ (TUM lists, trajectories).
/// Not part of the public contract: only io/*.cpp include this.
#include <charconv>
#include <cmath>
#include <fstream>
#include <istream>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace vscan::io_detail {

/// Splits on spaces, tabs and carriage returns (TUM files from Windows tools carry "\r").
inline std::vector<std::string_view> split_whitespace(std::string_view line) {
    std::vector<std::string_view> tokens;
    size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
        size_t j = i;
        while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
        if (j > i) tokens.push_back(line.substr(i, j - i));
        i = j;
    }
    return tokens;
}

/// The whole token must be a number (from_chars accepts "nan"/"inf"; callers check finiteness).
inline std::optional<double> parse_double(std::string_view token) {
    if (!token.empty() && token.front() == '+') token.remove_prefix(1);
    double value = 0;
    const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
    if (ec != std::errc() || end != token.data() + token.size()) return std::nullopt;
    return value;
}

/// True for lines that carry no data: blank or '#' comments.
inline bool is_comment_or_blank(const std::vector<std::string_view>& tokens) {
    return tokens.empty() || tokens.front().front() == '#';
}

/// "file:line: message", the shape every io/ parse error has.
inline std::runtime_error parse_error(const std::string& path, size_t line,
                                      const std::string& message) {
    return std::runtime_error(path + ":" + std::to_string(line) + ": " + message);
}

/// Reads `in` line by line and calls record(tokens, line number) for each line that carries
/// data; such a line must have `fields` tokens ("expected <shape>, got N fields" otherwise).
/// Throws naming `name` when the stream fails.
template <class Record>
void for_each_record(std::istream& in, const std::string& name, size_t fields,
                     const std::string& shape, Record&& record) {
    std::string line;
    for (size_t number = 1; std::getline(in, line); ++number) {
        const auto tokens = split_whitespace(line);
        if (is_comment_or_blank(tokens)) continue;
        if (tokens.size() != fields)
            throw parse_error(
                name, number,
                "expected " + shape + ", got " + std::to_string(tokens.size()) + " fields");
        record(tokens, number);
    }
    if (in.bad()) throw std::runtime_error("error while reading '" + name + "'");
}

inline std::ifstream open_for_reading(const std::string& path, const char* what) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error(std::string("cannot open ") + what + " '" + path + "'");
    return in;
}

}  // namespace vscan::io_detail
