// vscan eval: trajectory error (ATE, RPE) and surface error against ground truth.
#include <cstdio>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "datasets/consistency.hpp"
#include "datasets/evaluate.hpp"
#include "datasets/plots.hpp"
#include "io/camera.hpp"
#include "io/file_util.hpp"
#include "io/mesh_io.hpp"
#include "io/sequence.hpp"
#include "io/trajectory.hpp"
#include "tools/camera_options.hpp"
#include "tools/commands.hpp"
#include "tools/consistency_json.hpp"

namespace vscan::cli {
namespace {

struct EvalArgs {
    std::string gt, est, mesh, gt_mesh, error_mesh;
    std::string plots, report, plot_title;
    double max_diff = 0.02, delta = 1.0;
    std::string delta_unit = "s";
    bool json = false, scale_align = false;
    size_t samples = 200000;
    // Depth consistency (--sequence)
    std::string sequence;
    CameraArgs cam;
    eval::ConsistencyConfig consistency;
};

nlohmann::json stats_json(const eval::ErrorStats& s) {
    return {{"rmse", s.rmse}, {"mean", s.mean}, {"median", s.median}, {"std", s.std},
            {"min", s.min},   {"max", s.max},   {"count", s.count}};
}

void print_stats(const char* label, const char* unit, const eval::ErrorStats& s) {
    std::printf("%-28s rmse %.4f %s  mean %.4f  median %.4f  std %.4f  max %.4f  (n=%zu)\n", label,
                s.rmse, unit, s.mean, s.median, s.std, s.max, s.count);
}

/// Depth consistency of each trajectory over the sequence's frames that the first one spans.
nlohmann::json run_consistency(
    const EvalArgs& a, const std::vector<std::pair<std::string, const Trajectory*>>& trajs) {
    SequenceOptions so;
    a.cam.apply(so);
    const TumSequence sequence(a.sequence, so);
    std::vector<const Trajectory*> list;
    for (const auto& t : trajs) list.push_back(t.second);
    eval::SequenceConsistency sc;
    try {
        sc = eval::sequence_consistency(sequence, list, a.consistency, a.max_diff);
    } catch (const eval::NoPoseAtDepthStamps& e) {
        throw std::invalid_argument("'" + a.est + "' has " + e.what());
    }
    if (sc.results.front().pairs.empty()) {
        throw std::invalid_argument(
            "depth consistency of '" + a.est + "': no pair of frames (frames " +
            std::to_string(sc.first) + "-" + std::to_string(sc.last) + ", " +
            std::to_string(sc.results.front().skipped) +
            " pairs without both poses or overlapping too little); try smaller --gaps");
    }
    nlohmann::json out = nlohmann::json::object();
    if (!a.json) {
        std::printf("%-28s %s, frames %zu-%zu, gaps", "depth consistency", a.sequence.c_str(),
                    sc.first, sc.last);
        for (int g : a.consistency.gaps) std::printf(" %d", g);
        std::printf(" frames, every %d\n", a.consistency.stride);
    }
    for (size_t k = 0; k < trajs.size(); ++k) {
        const std::string& name = trajs[k].first;
        const eval::ConsistencyResult& r = sc.results[k];
        out[name] = consistency_json(r);
        if (a.json) continue;
        if (r.pairs.empty()) {
            std::printf("  %-26s no pairs (%zu without both poses or overlapping too little)\n",
                        name.c_str(), r.skipped);
            continue;
        }
        std::printf("  %-26s median |dz| %.4f m  within 1 cm %.1f %%  (%zu pairs, %zu skipped)\n",
                    name.c_str(), r.mean_median, 100 * r.mean_within_1cm, r.pairs.size(),
                    r.skipped);
        const eval::ConsistencyPair* worst = nullptr;
        for (const auto& p : r.pairs)
            if (!worst || p.median > worst->median) worst = &p;
        if (worst) {
            std::printf("    %-24s frames %zu-%zu, median |dz| %.4f m\n", "worst pair", worst->i,
                        worst->j, worst->median);
        }
        for (const auto& g : r.gaps) {
            std::printf("    gap %-4d %-15s median |dz| %.4f m  within 1 cm %.1f %%  (%zu pairs)\n",
                        g.gap, "frames", g.mean_median, 100 * g.mean_within_1cm, g.pairs);
        }
    }
    return out;
}

/// Trajectory top view, ATE over time and (with --report) ms per stage, into a.plots.
nlohmann::json write_plots(const EvalArgs& a, const Trajectory& gt, const Trajectory& est,
                           const eval::AteResult& ate) {
    ensure_writable_directory(a.plots);
    const std::filesystem::path dir(a.plots);
    eval::PlotStyle style;
    style.title = a.plot_title;
    nlohmann::json written = nlohmann::json::array();
    const std::string topview = (dir / "trajectory_topview.png").string();
    eval::plot_trajectory_topview(topview, gt, est, ate, style);
    written.push_back(topview);
    const std::string over_time = (dir / "ate_over_time.png").string();
    eval::plot_ate_over_time(over_time, est, ate, style);
    written.push_back(over_time);
    if (!a.report.empty()) {
        const std::string stages = (dir / "stage_times.png").string();
        eval::plot_stage_times(stages, eval::read_stage_times(a.report), style);
        written.push_back(stages);
    }
    if (!a.json)
        for (const auto& p : written)
            std::printf("%-28s %s\n", "plot", p.get<std::string>().c_str());
    return written;
}

int run_eval(const EvalArgs& a) {
    nlohmann::json j;
    Trajectory gt, est;
    const bool have_traj = !a.gt.empty() && !a.est.empty();
    const bool consistency = !a.sequence.empty();
    if (!a.gt.empty() != !a.est.empty() && !(consistency && !a.est.empty()))
        throw std::invalid_argument("--gt and --est go together (or --est with --sequence)");
    if (!have_traj && !consistency && (a.mesh.empty() || a.gt_mesh.empty())) {
        throw std::invalid_argument(
            "give --gt and --est, or --mesh and --gt-mesh (or all four), or --sequence and --est");
    }
    if (consistency && a.est.empty()) throw std::invalid_argument("--sequence needs --est");
    if (!a.mesh.empty() != !a.gt_mesh.empty())
        throw std::invalid_argument("--mesh and --gt-mesh go together");
    if (!a.plots.empty() && !have_traj) throw std::invalid_argument("--plots needs --gt and --est");
    if (!a.report.empty() && a.plots.empty())
        throw std::invalid_argument("--report only adds the stage plot: give --plots DIR too");
    if (have_traj) {
        gt = read_trajectory(a.gt);
        est = read_trajectory(a.est);
        if (gt.empty()) throw std::invalid_argument("ground truth '" + a.gt + "' has no poses");
        if (est.empty()) throw std::invalid_argument("estimate '" + a.est + "' has no poses");
        eval::AteResult ate;
        try {
            ate = eval::compute_ate(gt, est, a.max_diff, a.scale_align);
        } catch (const std::invalid_argument& e) {
            throw std::invalid_argument("'" + a.gt + "' (" + std::to_string(gt.size()) +
                                        " poses) vs '" + a.est + "' (" +
                                        std::to_string(est.size()) + " poses): " + e.what());
        }
        if (!a.plots.empty()) j["plots"] = write_plots(a, gt, est, ate);
        const eval::DeltaUnit unit = a.delta_unit == "frames" ? eval::DeltaUnit::kFrames
                                     : a.delta_unit == "m"    ? eval::DeltaUnit::kMetres
                                                              : eval::DeltaUnit::kSeconds;
        j["ate"] = stats_json(ate.error);
        j["ate"]["scale"] = ate.scale;
        if (!a.json) {
            print_stats("ATE (m)", "m", ate.error);
            if (a.scale_align) std::printf("%-28s %.6f\n", "ATE scale", ate.scale);
        }
        try {
            const auto rpe = eval::compute_rpe(gt, est, a.delta, unit, a.max_diff);
            j["rpe"] = {{"delta", a.delta},
                        {"delta_unit", a.delta_unit},
                        {"pairs", rpe.pairs},
                        {"translation", stats_json(rpe.translation)},
                        {"rotation_deg", stats_json(rpe.rotation)}};
            if (!a.json) {
                print_stats("RPE translation (m)", "m", rpe.translation);
                print_stats("RPE rotation (deg)", "deg", rpe.rotation);
            }
        } catch (const std::invalid_argument& e) {
            if (!a.json) std::printf("RPE not computed: %s\n", e.what());
            j["rpe"] = {{"error", e.what()}};
        }
    }
    if (consistency) {
        if (!have_traj) {
            est = read_trajectory(a.est);
            if (est.empty()) throw std::invalid_argument("estimate '" + a.est + "' has no poses");
        }
        std::vector<std::pair<std::string, const Trajectory*>> trajs{{"estimate", &est}};
        if (have_traj) trajs.emplace_back("ground truth", &gt);
        j["consistency"] = run_consistency(a, trajs);
    }
    if (!a.mesh.empty()) {
        TriMesh mesh = read_mesh(a.mesh);
        const TriMesh gt_mesh = read_mesh(a.gt_mesh);
        if (have_traj) eval::transform_mesh(mesh, eval::align_poses(gt, est, a.max_diff));
        const auto m = eval::compare_meshes(mesh, gt_mesh, a.samples);
        j["mesh"] = {{"accuracy", stats_json(m.accuracy)},
                     {"accuracy_p90", m.accuracy_p90},
                     {"completeness", stats_json(m.completeness_dist)},
                     {"completeness_1cm", m.completeness_1cm},
                     {"completeness_2cm", m.completeness_2cm},
                     {"completeness_5cm", m.completeness_5cm}};
        if (!a.json) {
            print_stats("accuracy mesh->GT (m)", "m", m.accuracy);
            std::printf("%-28s %.4f m\n", "accuracy p90", m.accuracy_p90);
            print_stats("completeness GT->mesh (m)", "m", m.completeness_dist);
            std::printf("%-28s %.1f %% / %.1f %% / %.1f %% within 1 / 2 / 5 cm\n", "completeness",
                        100 * m.completeness_1cm, 100 * m.completeness_2cm,
                        100 * m.completeness_5cm);
        }
        if (!a.error_mesh.empty()) {
            // Colour by error: blue (0) → red (>= 5 cm).
            for (auto v : mesh.vertices()) {
                const double t = std::min(1.0, m.vertex_error[size_t(v.idx())] / 0.05);
                mesh.set_color(v,
                               {uint8_t(255 * t), uint8_t(64 * (1 - t)), uint8_t(255 * (1 - t))});
            }
            write_mesh(a.error_mesh, mesh);
        }
    }
    if (a.json) std::printf("%s\n", j.dump(2).c_str());
    return 0;
}

}  // namespace

Command add_eval_command(CLI::App& app) {
    auto a = std::make_shared<EvalArgs>();
    auto* c = app.add_subcommand("eval",
                                 "Trajectory error (ATE, RPE) and mesh error against ground truth, "
                                 "and depth consistency without it");
    c->footer(
        "Examples:\n  vscan eval --gt seq/groundtruth.txt --est out/trajectory.txt\n"
        "  vscan eval --gt seq/groundtruth.txt --est out/trajectory.txt --mesh out/mesh.ply "
        "--gt-mesh seq/gt_mesh.ply\n"
        "  vscan eval --gt seq/groundtruth.txt --est out/trajectory.txt --plots out/plots "
        "--report out/report.json\n"
        "  vscan eval --sequence seq --est out/trajectory.txt   # no ground truth needed\n"
        "  vscan eval --sequence 7scenes_redkitchen --camera 7scenes --depth-scale 1000 "
        "--est out/trajectory.txt --gt 7scenes_redkitchen/groundtruth.txt");
    c->add_option("--gt", a->gt, "Ground-truth trajectory (TUM format)")->check(CLI::ExistingFile);
    c->add_option("--est", a->est, "Estimated trajectory (TUM format)")->check(CLI::ExistingFile);
    c->add_option("--max-diff", a->max_diff, "Max timestamp difference for matching, s")
        ->capture_default_str();
    c->add_flag("--scale-align", a->scale_align, "Align with scale (Umeyama) instead of rigid");
    c->add_option("--delta", a->delta, "RPE interval")->capture_default_str();
    c->add_option("--delta-unit", a->delta_unit, "RPE interval unit: s, frames or m")
        ->capture_default_str()
        ->check(CLI::IsMember({"s", "frames", "m"}));
    c->add_option("--mesh", a->mesh, "Mesh to evaluate (.ply/.obj/.off/.glb)")
        ->check(CLI::ExistingFile);
    c->add_option("--gt-mesh", a->gt_mesh, "Ground-truth mesh")->check(CLI::ExistingFile);
    c->add_option("--samples", a->samples, "Surface samples per mesh")->capture_default_str();
    c->add_option("--error-mesh", a->error_mesh, "Write the mesh coloured by its error (.ply)");
    c->add_option("--plots", a->plots,
                  "Write PNG plots into this directory: trajectory_topview.png, "
                  "ate_over_time.png (needs --gt/--est)");
    c->add_option("--report", a->report,
                  "A scan's report.json: adds stage_times.png (ms per stage per frame) to --plots")
        ->check(CLI::ExistingFile);
    c->add_option("--plot-title", a->plot_title, "Title prefix of the plots (e.g. the sequence)");
    c->add_option("--sequence", a->sequence,
                  "Score --est (and --gt) without ground truth: reproject each pair's depth "
                  "images into each other with the poses; print the median |dz| of overlapping "
                  "pixels and the share within 1 cm (TUM-format sequence directory)")
        ->check(CLI::ExistingDirectory);
    add_camera_options(c, a->cam, "With --sequence: ");
    c->add_option("--gaps", a->consistency.gaps,
                  "With --sequence: frames between the two images of a pair")
        ->capture_default_str()
        ->delimiter(',')
        ->check(CLI::Range(1, 1000000));
    c->add_option("--stride", a->consistency.stride,
                  "With --sequence: frames between the first images of successive pairs")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000000));
    c->add_flag("--json", a->json,
                "Print JSON (keys ate.rmse, rpe.translation.rmse, mesh.accuracy.median, ...)");
    return {c, [a] { return run_eval(*a); }};
}

}  // namespace vscan::cli
