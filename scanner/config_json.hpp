#pragma once
/// @brief Every setting of a scan as JSON: the one serialisation of ScanConfig, which the
/// checkpoint fingerprint and report.json both use (a setting added to any of its configs must
/// be added here; field_count() makes the build say so).
#include <cstddef>
#include <string>

#include <nlohmann/json.hpp>

#include "scanner/scanner.hpp"

namespace vscan::scanner {

namespace detail {
/// Converts to any type: T{AnyField{}, ...} compiles with as many initialisers as the
/// aggregate T has fields, and no more.
struct AnyField {
    template <class T>
    constexpr operator T() const noexcept;  // NOLINT(google-explicit-constructor): only unevaluated
};
}  // namespace detail

/// The number of fields of the aggregate T.
template <class T, class... Fields>
consteval std::size_t field_count() {
    if constexpr (requires { T{Fields{}..., detail::AnyField{}}; })
        return field_count<T, Fields..., detail::AnyField>();
    else
        return sizeof...(Fields);
}

/// Every field of `config` and of its nested configs, by name.
[[nodiscard]] nlohmann::json to_json(const ScanConfig& config);

/// The path of the first value in which `a` and `b` differ ("icp.color_weight"; a key only one
/// of them has counts as a difference), or an empty string when they are equal.
[[nodiscard]] std::string first_difference(const nlohmann::json& a, const nlohmann::json& b,
                                           const std::string& path = "");

}  // namespace vscan::scanner
