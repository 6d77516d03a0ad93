// vscan deform-bench: non-rigid registration over pairs of fixed-topology mesh sequences
// (horse gallop, crane) with the perturbations of non-rigid benchmarks; per-vertex error
// against the known correspondence.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "io/file_util.hpp"
#include "io/mesh_io.hpp"
#include "tools/articulate_options.hpp"
#include "tools/commands.hpp"
#include "tools/deform_options.hpp"
#include "trackers/articulate/sequence.hpp"
#include "trackers/deform/nonrigid.hpp"
#include "trackers/deform/perturb.hpp"

namespace vscan::cli {
namespace {

namespace fs = std::filesystem;

struct DeformBenchArgs {
    std::string data = "../shared/data";
    std::vector<std::string> pairs;
    std::vector<std::string> perturbations = {"clean",     "resampled",  "noise0.3", "noise0.7",
                                              "outliers5", "outliers50", "partial"};
    int landmarks = 20;
    bool both = false;  // also without landmarks
    std::string markdown, json, dump, sequence;
    deform::NonRigidConfig config;
    SequenceStartArgs start;  // --sequence: how each frame starts
};

struct Pair {
    std::string set, source, target;
};

std::vector<Pair> default_pairs() {
    return {{"horse_gallop", "0001.obj", "0010.obj"},
            {"horse_gallop", "0010.obj", "0037.obj"},
            {"horse_gallop", "0001.obj", "0013.obj"},
            {"horse_gallop", "0004.obj", "0046.obj"},
            {"vlasic_crane", "mesh_0000.obj", "mesh_0010.obj"},
            {"vlasic_crane", "mesh_0010.obj", "mesh_0035.obj"}};
}

Pair parse_pair(const std::string& text) {
    // set/source:target
    const auto slash = text.find('/'), colon = text.find(':');
    if (slash == std::string::npos || colon == std::string::npos || colon < slash)
        throw std::invalid_argument(
            "--pair '" + text + "': want SET/SOURCE:TARGET, e.g. horse_gallop/0001.obj:0010.obj");
    return {text.substr(0, slash), text.substr(slash + 1, colon - slash - 1),
            text.substr(colon + 1)};
}

/// FNV-1a: a seed from a perturbation's name that is the same with any standard library.
uint64_t fnv1a(const std::string& s) {
    uint64_t h = 1469598103934665603ull;
    for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
    return h;
}

/// The target of one perturbation and the vertices of the ground truth it shows.
deform::Target perturbed(const TriMesh& truth, const std::string& kind, std::vector<int>& visible,
                         uint64_t seed) {
    const double edge = deform::mean_edge_length(truth);
    icp::PointCloud pts;
    for (auto v : truth.vertices())
        pts.points.emplace_back(truth.point(v)[0], truth.point(v)[1], truth.point(v)[2]);
    const double D = icp::bounding_diagonal(pts);
    visible.clear();
    if (kind == "clean") return deform::make_target(truth);
    if (kind.rfind("noise", 0) == 0)
        return deform::make_target(
            deform::add_noise(truth, std::stod(kind.substr(5)) * edge, seed));
    if (kind.rfind("outliers", 0) == 0)
        return deform::make_target(deform::add_outliers(truth, std::stod(kind.substr(8)) / 100.0,
                                                        0.02 * D, 0.1 * D, seed));
    if (kind == "resampled")  // as many points as vertices, drawn on the surface: no shared samples
        return deform::make_target(deform::sample_surface(truth, truth.n_vertices(), seed));
    if (kind == "partial")
        return deform::make_target(
            deform::render_view(truth, Eigen::Vector3d(-1, -0.3, 0.2), 320, 240, 2.0, &visible));
    throw std::invalid_argument("unknown perturbation '" + kind +
                                "' (clean, noiseS, outliersP, partial; S in edge lengths, P in %)");
}

/// The deformed source coloured by its per-vertex error: blue 0, red at 2 % of the diagonal or
/// more.
void dump_errors(const std::string& dir, const Pair& p, const std::string& perturbation,
                 bool landmarks, const TriMesh& source, const TriMesh& truth,
                 const deform::NonRigidResult& r) {
    ensure_writable_directory(dir);
    icp::PointCloud pts;
    for (auto v : truth.vertices())
        pts.points.emplace_back(truth.point(v)[0], truth.point(v)[1], truth.point(v)[2]);
    const double D = icp::bounding_diagonal(pts);
    TriMesh out = source;
    out.request_vertex_colors();
    for (auto v : out.vertices()) {
        const Eigen::Vector3d& q = r.vertices[size_t(v.idx())];
        const auto& g = truth.point(v);
        const double e = (q - Eigen::Vector3d(g[0], g[1], g[2])).norm() / D;
        const double t = std::min(1.0, e / 0.02);
        out.set_point(v, {float(q.x()), float(q.y()), float(q.z())});
        out.set_color(v, {uint8_t(255 * t), uint8_t(80 * (1 - t)), uint8_t(255 * (1 - t))});
    }
    std::string stem = p.set + "_" + fs::path(p.source).stem().string() + "_" +
                       fs::path(p.target).stem().string() + "_" + perturbation +
                       (landmarks ? "_lm" : "");
    write_mesh((fs::path(dir) / (stem + ".ply")).string(), out);
}

/// Tracks the first frame's mesh through every frame of `set`, each seen by one depth camera
/// (the partial view of the pairs), from the previous frame's result, without landmarks.
int run_sequence_bench(const DeformBenchArgs& a) {
    const fs::path dir = fs::path(a.data) / a.sequence;
    std::vector<fs::path> files;
    if (fs::is_directory(dir))
        for (const auto& e : fs::directory_iterator(dir))
            if (e.path().extension() == ".obj" &&
                e.path().stem().string().find("reference") == std::string::npos)
                files.push_back(e.path());
    std::sort(files.begin(), files.end());
    if (files.size() < 2) {
        std::fprintf(stderr, "deform-bench: no sequence under '%s'\n", dir.string().c_str());
        return 1;
    }
    const articulate::SequenceTrackConfig track = a.start.config();
    const TriMesh first = read_mesh(files.front().string());
    deform::NonRigidRegistration reg(first, a.config);
    std::ostringstream md;
    md << "| frame | visible RMSE % | visible median % | all RMSE % | start kept | fit previous % "
          "| fit articulated % | seconds |\n|---|---|---|---|---|---|---|---|\n";
    std::printf("%-12s %8s %8s %8s %-11s %7s %7s %7s\n", "frame", "vis%", "vismed%", "all%", "kept",
                "fitP%", "fitA%", "s");
    nlohmann::json rows = nlohmann::json::array();
    double worst = 0, total = 0, worst_all = 0;
    for (size_t k = 1; k < files.size(); ++k) {
        const TriMesh truth = read_mesh(files[k].string());
        std::vector<int> visible;
        const deform::Target target = deform::make_target(
            deform::render_view(truth, Eigen::Vector3d(-1, -0.3, 0.2), 320, 240, 2.0, &visible));
        const articulate::SequenceFrame f = articulate::track_frame(reg, target, track);
        const deform::NonRigidResult& r = f.result;
        const deform::VertexError ev = deform::vertex_error(r.vertices, truth, visible);
        const deform::VertexError e = deform::vertex_error(r.vertices, truth);
        worst = std::max(worst, ev.rmse);
        worst_all = std::max(worst_all, e.rmse);
        total += f.seconds;
        std::printf("%-12s %8.3f %8.3f %8.3f %-11s %7.3f %7.3f %7.2f\n", files[k].stem().c_str(),
                    ev.rmse, ev.median, e.rmse, articulate::to_string(f.kept), 100 * f.fit_previous,
                    100 * f.fit_articulated, f.seconds);
        if (std::getenv("VSCAN_SEQUENCE_DEBUG")) {
            const auto vis = [&](const std::vector<Eigen::Vector3d>& v) {
                return v.empty() ? NAN : deform::vertex_error(v, truth, visible).rmse;
            };
            std::printf(
                "    articulated start %.3f, other start's result %.3f (visible RMSE %%), "
                "%zu parts, %.2f s\n",
                vis(f.articulated_start), vis(f.other.vertices), f.parts, f.articulate_seconds);
        }
        if (!f.articulate_error.empty())
            std::printf("    articulated start failed: %s\n", f.articulate_error.c_str());
        std::fflush(stdout);
        char line[256];
        std::snprintf(line, sizeof line, "| %s | %.2f | %.2f | %.2f | %s | %.3f | %.3f | %.2f |\n",
                      files[k].stem().c_str(), ev.rmse, ev.median, e.rmse,
                      articulate::to_string(f.kept), 100 * f.fit_previous, 100 * f.fit_articulated,
                      f.seconds);
        md << line;
        const auto number = [](double x) {
            return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json();
        };
        rows.push_back({{"frame", files[k].stem().string()},
                        {"visible_rmse_percent", ev.rmse},
                        {"visible_median_percent", ev.median},
                        {"rmse_percent", e.rmse},
                        {"kept", articulate::to_string(f.kept)},
                        {"fit_previous_percent", number(100 * f.fit_previous)},
                        {"fit_articulated_percent", number(100 * f.fit_articulated)},
                        {"parts", f.parts},
                        {"articulate_seconds", f.articulate_seconds},
                        {"seconds", f.seconds}});
        if (!a.dump.empty()) {
            const Pair p{a.sequence, files.front().filename().string(),
                         files[k].filename().string()};
            dump_errors(a.dump, p, "sequence", false, first, truth, r);
        }
    }
    std::printf(
        "worst visible RMSE %.3f %% (all vertices %.3f %%) over %zu frames, %.2f s a frame"
        " (--init %s%s)\n",
        worst, worst_all, files.size() - 1, total / double(files.size() - 1), a.start.init.c_str(),
        track.guard ? "" : ", no guard");
    if (!a.markdown.empty()) write_file_atomically(a.markdown, md.str());
    if (!a.json.empty()) write_file_atomically(a.json, rows.dump(2) + "\n");
    return 0;
}

int run_deform_bench(const DeformBenchArgs& a) {
    if (!a.sequence.empty()) return run_sequence_bench(a);
    std::vector<Pair> pairs;
    for (const auto& p : a.pairs) pairs.push_back(parse_pair(p));
    if (pairs.empty()) pairs = default_pairs();
    nlohmann::json rows = nlohmann::json::array();
    std::ostringstream md;
    md << "| pair | perturbation | landmarks | RMSE % | median % | max % | visible RMSE % | "
          "seconds |\n"
       << "|---|---|---|---|---|---|---|---|\n";
    std::printf("%-34s %-11s %4s %8s %8s %8s %8s %7s\n", "pair", "perturb", "lm", "rmse%", "med%",
                "max%", "vis%", "s");
    int skipped = 0;
    for (const auto& p : pairs) {
        const std::string src = a.data + "/" + p.set + "/" + p.source,
                          tgt = a.data + "/" + p.set + "/" + p.target;
        if (!std::filesystem::exists(src) || !std::filesystem::exists(tgt)) {
            std::fprintf(stderr, "deform-bench: skipping %s/%s -> %s (not found under %s)\n",
                         p.set.c_str(), p.source.c_str(), p.target.c_str(), a.data.c_str());
            ++skipped;
            continue;
        }
        const TriMesh source = read_mesh(src), truth = read_mesh(tgt);
        if (source.n_vertices() != truth.n_vertices())
            throw std::runtime_error(src + " and " + tgt +
                                     " differ in vertex count: no ground truth");
        const std::vector<int> lm_vertices = deform::farthest_points(source, a.landmarks);
        for (size_t k = 0; k < a.perturbations.size(); ++k) {
            std::vector<int> visible;
            const deform::Target target =
                perturbed(truth, a.perturbations[k], visible, fnv1a(a.perturbations[k]) % 100000);
            for (int with_lm = a.both ? 0 : 1; with_lm <= 1; ++with_lm) {
                std::vector<deform::Landmark> lms;
                if (with_lm)
                    for (int v : lm_vertices) {
                        const auto& q = truth.point(TriMesh::VertexHandle(v));
                        lms.push_back({v, Eigen::Vector3d(q[0], q[1], q[2])});
                    }
                deform::NonRigidRegistration reg(source, a.config);
                const auto t0 = std::chrono::steady_clock::now();
                const deform::NonRigidResult r = reg.register_to(target, lms);
                const double seconds =
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
                const deform::VertexError e = deform::vertex_error(r.vertices, truth);
                const deform::VertexError ev = deform::vertex_error(r.vertices, truth, visible);
                const std::string name = p.set + "/" + p.source + "->" + p.target;
                if (!a.dump.empty())
                    dump_errors(a.dump, p, a.perturbations[k], with_lm != 0, source, truth, r);
                const int nlm = with_lm ? int(lms.size()) : 0;
                std::printf("%-34s %-11s %4d %8.3f %8.3f %8.3f %8.3f %7.2f\n", name.c_str(),
                            a.perturbations[k].c_str(), nlm, e.rmse, e.median, e.max,
                            visible.empty() ? e.rmse : ev.rmse, seconds);
                if (std::getenv("VSCAN_DEFORM_STAGES"))
                    for (const auto& st : r.stages)
                        std::printf(
                            "    stiffness %8.3f it %3d E %.3e data %.3e reg %.3e lm %.3e rmse "
                            "%.5f inl %.3f %.2fs\n",
                            st.stiffness, st.iterations, st.energy, st.data, st.smoothness,
                            st.landmarks, st.rmse, st.inlier_ratio, st.seconds);
                std::fflush(stdout);
                char line[256];
                std::snprintf(
                    line, sizeof line, "| %s | %s | %d | %.2f | %.2f | %.2f | %s | %.2f |\n",
                    name.c_str(), a.perturbations[k].c_str(), nlm, e.rmse, e.median, e.max,
                    visible.empty() ? "–" : std::to_string(ev.rmse).substr(0, 4).c_str(), seconds);
                md << line;
                rows.push_back({{"pair", name},
                                {"perturbation", a.perturbations[k]},
                                {"landmarks", nlm},
                                {"rmse_percent", e.rmse},
                                {"median_percent", e.median},
                                {"max_percent", e.max},
                                {"visible_rmse_percent",
                                 visible.empty() ? nlohmann::json() : nlohmann::json(ev.rmse)},
                                {"vertices", source.n_vertices()},
                                {"nodes", reg.model().graph().nodes.size()},
                                {"seconds", seconds}});
            }
        }
    }
    if (!a.markdown.empty()) write_file_atomically(a.markdown, md.str());
    if (!a.json.empty()) write_file_atomically(a.json, rows.dump(2) + "\n");
    if (skipped == int(pairs.size())) {
        std::fprintf(stderr, "deform-bench: no pair found under '%s' (--data)\n", a.data.c_str());
        return 1;
    }
    return 0;
}

}  // namespace

Command add_deform_bench_command(CLI::App& app) {
    auto a = std::make_shared<DeformBenchArgs>();
    auto* c = app.add_subcommand(
        "deform-bench",
        "Benchmark vscan deform on fixed-topology mesh pairs (per-vertex error "
        "against the known correspondence) under noise, outliers and partial views");
    c->footer(
        "Errors are percentages of the target's bounding-box diagonal; 'vis' is over the vertices "
        "the\n"
        "partial view shows. Landmarks: farthest-point samples of SOURCE with their true "
        "positions.\n"
        "Example:\n  vscan deform-bench --data ../shared/data --markdown deform.md\n"
        "  vscan deform-bench --pair horse_gallop/0001.obj:0025.obj --perturbation partial --both");
    c->add_option("--data", a->data, "Folder holding horse_gallop/ and vlasic_crane/")
        ->capture_default_str();
    c->add_option("--pair", a->pairs,
                  "SET/SOURCE:TARGET (repeatable; default: 4 horse and 2 crane pairs)");
    c->add_option("--perturbation", a->perturbations,
                  "clean, resampled (points drawn on the surface, none at a vertex), noiseS (S x "
                  "mean edge length), outliersP (P % displaced 2-10 % of the "
                  "diagonal), partial (one 320x240 depth view)")
        ->capture_default_str();
    c->add_option("--landmarks", a->landmarks, "Landmarks per pair")->capture_default_str();
    c->add_option(
        "--sequence", a->sequence,
        "Instead of pairs: track the first frame of SET (e.g. horse_gallop) through all its "
        "frames, each a single depth view, and report the visible side's error per frame");
    add_sequence_start_options(c, a->start);
    c->add_flag("--both", a->both, "Also run every case without landmarks");
    add_nonrigid_options(c, a->config);
    c->add_option("--markdown", a->markdown, "Write the table as Markdown");
    c->add_option("--dump", a->dump,
                  "Write each result, coloured by its per-vertex error (blue 0, red >= 2 %), here");
    c->add_option("--json", a->json, "Write the rows as JSON");
    return {c, [a] { return run_deform_bench(*a); }};
}

}  // namespace vscan::cli
