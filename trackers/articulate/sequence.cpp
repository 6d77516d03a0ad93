#include "trackers/articulate/sequence.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include "icp/correspondence.hpp"

namespace vscan::articulate {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Sum over `queries` of min(r, truncation), r^2 = (n . d)^2 + 0.1 |d|^2 for the offset d to
/// the closest point of `search` and n the target's normal there (the query's own normal for
/// target queries, `query_normals`), as the non-rigid data term weighs them: the spacing of
/// two independent samplings of one surface adds little, a surface off the data adds all.
double truncated_sum(const std::vector<Eigen::Vector3f>& queries,
                     const std::vector<Eigen::Vector3f>* query_normals,
                     const icp::CorrespondenceSearch& search, double truncation) {
    const float gate_sq = float(truncation * truncation / 0.1);
    return tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, queries.size()), 0.0,
        [&](const tbb::blocked_range<size_t>& r, double sum) {
            for (size_t i = r.begin(); i < r.end(); ++i) {
                icp::Match m;
                if (!search.find(queries[i], gate_sq, m)) {
                    sum += truncation;
                    continue;
                }
                const Eigen::Vector3d d = (m.point - queries[i]).cast<double>();
                const Eigen::Vector3d n =
                    (query_normals ? (*query_normals)[i] : m.normal).cast<double>();
                const double plane = n.allFinite() ? n.dot(d) : d.norm();
                sum += std::min(truncation, std::sqrt(plane * plane + 0.1 * d.squaredNorm()));
            }
            return sum;
        },
        [](double a, double b) { return a + b; });
}

}  // namespace

SequenceInit parse_sequence_init(const std::string& name) {
    if (name == "previous") return SequenceInit::Previous;
    if (name == "articulated") return SequenceInit::Articulated;
    throw std::invalid_argument("--init '" + name + "': want 'articulated' or 'previous'");
}

const char* to_string(SequenceInit init) {
    return init == SequenceInit::Articulated ? "articulated" : "previous";
}

double data_fit(const std::vector<Eigen::Vector3d>& vertices, const deform::Target& target,
                double truncation, double diagonal) {
    if (vertices.empty() || target.cloud.empty() || !(diagonal > 0))
        throw std::invalid_argument("data_fit: no vertices, no target points or no extent");
    icp::PointCloud model;
    model.points.reserve(vertices.size());
    for (const auto& v : vertices) model.points.push_back(v.cast<float>());
    const icp::KdTreeSearch model_search(model);
    const icp::KdTreeSearch target_search(target.cloud);
    const bool normals = target.cloud.normals.size() == target.cloud.size();
    const double to_model =
        truncated_sum(target.cloud.points, normals ? &target.cloud.normals : nullptr, model_search,
                      truncation) /
        double(target.cloud.size());
    const double to_target =
        truncated_sum(model.points, nullptr, target_search, truncation) / double(vertices.size());
    return 0.5 * (to_model + to_target) / diagonal;
}

SequenceFrame track_frame(deform::NonRigidRegistration& reg, const deform::Target& target,
                          const SequenceTrackConfig& config) {
    const auto t0 = std::chrono::steady_clock::now();
    const double D = reg.diagonal();
    const double truncation = config.fit_truncation * D;
    SequenceFrame f;
    const auto from_previous = [&] {
        f.result = reg.register_to(target, {});
        f.fit_previous = data_fit(f.result.vertices, target, truncation, D);
        f.kept = SequenceInit::Previous;
    };
    if (config.init == SequenceInit::Previous) {
        from_previous();
        f.seconds = seconds_since(t0);
        return f;
    }

    // The previous result, as articulate's source: its vertices and unit normals.
    const std::vector<double> previous = reg.state();
    const deform::DeformationModel& model = reg.model();
    icp::PointCloud source;
    source.points.reserve(model.size());
    source.normals.reserve(model.size());
    for (size_t i = 0; i < model.size(); ++i) {
        source.points.push_back(model.point(i).cast<float>());
        Eigen::Vector3d n = model.normal(i);
        const double len = n.norm();
        n = (std::isfinite(len) && len > 0) ? Eigen::Vector3d(n / len) : Eigen::Vector3d::UnitZ();
        source.normals.push_back(n.cast<float>());
    }
    deform::NonRigidResult articulated;
    std::vector<double> articulated_state;
    bool have_articulated = false;
    try {
        const auto ta = std::chrono::steady_clock::now();
        const ArticulateResult a = register_articulated(source, target.cloud, config.articulate);
        f.articulate_seconds = seconds_since(ta);
        f.parts = a.transforms.size();
        std::vector<Eigen::Isometry3d> motion;
        motion.reserve(a.labels.size());
        for (int p : a.labels) motion.push_back(a.transforms[size_t(p)]);
        reg.compose(motion);
        f.articulated_start = a.points;
        articulated = reg.register_to(target, {});
        articulated_state = reg.state();
        f.fit_articulated = data_fit(articulated.vertices, target, truncation, D);
        have_articulated = true;
    } catch (const std::exception& e) {
        f.articulate_error = e.what();
        reg.set_state(previous);
    }
    if (!have_articulated) {
        from_previous();
    } else if (config.guard) {
        reg.set_state(previous);
        bool previous_ok = true;
        try {
            from_previous();
        } catch (const std::exception&) {
            previous_ok = false;  // no overlap from the previous result: the articulated start
        }
        if (!previous_ok || f.fit_articulated <= (1.0 + config.guard_margin) * f.fit_previous) {
            f.other = std::move(f.result);
            f.result = std::move(articulated);
            f.kept = SequenceInit::Articulated;
            reg.set_state(articulated_state);
        } else {
            f.other = std::move(articulated);
        }
    } else {
        f.result = std::move(articulated);
        f.kept = SequenceInit::Articulated;
    }
    f.seconds = seconds_since(t0);
    return f;
}

}  // namespace vscan::articulate
