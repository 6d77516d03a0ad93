#pragma once
/// @brief The JSON form of a depth-consistency result, shared by `vscan eval` and `vscan bench`.
#include <nlohmann/json.hpp>

#include "datasets/consistency.hpp"

namespace vscan::cli {

/// {pairs, skipped, median, within_1cm (null without pairs), gaps: [{gap, pairs, median,
/// within_1cm}],
///  per_pair: [{i, j, compared, median, within_1cm}]}; metres and fractions.
inline nlohmann::json consistency_json(const eval::ConsistencyResult& r) {
    nlohmann::json gaps = nlohmann::json::array(), pairs = nlohmann::json::array();
    for (const auto& g : r.gaps) {
        gaps.push_back({{"gap", g.gap},
                        {"pairs", g.pairs},
                        {"median", g.mean_median},
                        {"within_1cm", g.mean_within_1cm}});
    }
    for (const auto& p : r.pairs) {
        pairs.push_back({{"i", p.i},
                         {"j", p.j},
                         {"compared", p.compared},
                         {"median", p.median},
                         {"within_1cm", p.within_1cm}});
    }
    // No pair, no score: null rather than a perfect 0.
    const nlohmann::json median =
        r.pairs.empty() ? nlohmann::json() : nlohmann::json(r.mean_median);
    const nlohmann::json within =
        r.pairs.empty() ? nlohmann::json() : nlohmann::json(r.mean_within_1cm);
    return {{"pairs", r.pairs.size()}, {"skipped", r.skipped}, {"median", median},
            {"within_1cm", within},    {"gaps", gaps},         {"per_pair", pairs}};
}

}  // namespace vscan::cli
