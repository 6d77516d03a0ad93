// vscan bench: scan every sequence of a manifest, evaluate it, and print a markdown table.
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "datasets/consistency.hpp"
#include "datasets/evaluate.hpp"
#include "datasets/plots.hpp"
#include "io/camera.hpp"
#include "io/file_util.hpp"
#include "io/mesh_io.hpp"
#include "io/sequence.hpp"
#include "io/trajectory.hpp"
#include "tools/commands.hpp"
#include "tools/consistency_json.hpp"

namespace vscan::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string self_path() { return fs::read_symlink("/proc/self/exe").string(); }

std::string quote(const std::string& s) {
    std::string q = "'";
    for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
}

/// Runs a command line; each sequence is scanned in its own process so that its peak memory
/// is its own.
int run(const std::string& cmd) {
    std::fprintf(stderr, "+ %s\n", cmd.c_str());
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
}

json read_json(const fs::path& p) {
    std::ifstream in(p);
    if (!in) throw std::runtime_error("cannot read " + p.string());
    try {
        return json::parse(in);
    } catch (const json::exception& e) {
        throw std::runtime_error(p.string() + ": " + e.what());
    }
}

std::string fmt(const char* f, double v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, f, v);
    return buf;
}

struct BenchArgs {
    std::vector<std::string> manifests;
    std::string output = "bench_out", markdown;
    int threads = 0;
    bool no_plots = false;
    bool peer = false;
    std::string peer_script, peer_python;
};

/// The Open3D peer: the interpreter that can import open3d and the script, or why not.
struct Peer {
    std::string python, script, why_not;
    [[nodiscard]] bool ok() const { return why_not.empty(); }
};

/// tools/peer_open3d.py next to the source tree: the executable is REPO/<build>/tools/vscan, so
/// look in each parent of its directory.
std::string find_peer_script() {
    for (fs::path d = fs::path(self_path()).parent_path(); !d.empty() && d != d.root_path();
         d = d.parent_path())
        if (fs::exists(d / "tools" / "peer_open3d.py"))
            return (d / "tools" / "peer_open3d.py").string();
    return {};
}

Peer find_peer(const BenchArgs& a) {
    Peer p;
    p.script = a.peer_script.empty() ? find_peer_script() : a.peer_script;
    if (p.script.empty() || !fs::exists(p.script)) {
        p.why_not = "peer script " +
                    (p.script.empty() ? std::string("tools/peer_open3d.py") : p.script) +
                    " not found (give --peer-script PATH)";
        return p;
    }
    // A python3 first on PATH may be another installation (pyenv, venv) than the system one
    // that Debian's python3-open3d installs into: try both.
    std::vector<std::string> candidates;
    if (!a.peer_python.empty())
        candidates = {a.peer_python};
    else
        candidates = {"python3", "/usr/bin/python3"};
    for (const auto& py : candidates)
        if (std::system((quote(py) + " -c 'import open3d' >/dev/null 2>&1").c_str()) == 0) {
            p.python = py;
            return p;
        }
    p.why_not = "Open3D is not importable by " + candidates.front() +
                (candidates.size() > 1 ? " or " + candidates.back() : std::string()) +
                " (Debian: apt-get install python3-open3d)";
    return p;
}

/// ATE, RPE and mesh error of the trajectory.txt and mesh.ply in `out`, into r; with a plot
/// style, also trajectory_topview.png and ate_over_time.png into `out`.
void evaluate_into(json& r, const Trajectory& gt, const fs::path& out,
                   const std::optional<TriMesh>& gt_mesh, const eval::PlotStyle* plots) {
    const Trajectory est = read_trajectory((out / "trajectory.txt").string());
    const auto ate = eval::compute_ate(gt, est);
    if (plots) {
        eval::plot_trajectory_topview((out / "trajectory_topview.png").string(), gt, est, ate,
                                      *plots);
        eval::plot_ate_over_time((out / "ate_over_time.png").string(), est, ate, *plots);
    }
    r["ate_rmse"] = ate.error.rmse;
    r["ate_count"] = ate.error.count;
    try {
        const auto rpe = eval::compute_rpe(gt, est, 1.0);
        r["rpe_t_rmse"] = rpe.translation.rmse;
        r["rpe_r_rmse"] = rpe.rotation.rmse;
    } catch (const std::invalid_argument&) {
    }
    if (gt_mesh) {
        TriMesh mesh = read_mesh((out / "mesh.ply").string());
        eval::transform_mesh(mesh, eval::align_poses(gt, est));
        const auto m = eval::compare_meshes(mesh, *gt_mesh);
        r["mesh_accuracy_median"] = m.accuracy.median;
        r["mesh_accuracy_p90"] = m.accuracy_p90;
        r["mesh_completeness_2cm"] = m.completeness_2cm;
    }
}

/// The peer's command line, with the settings our scan used (read back from its report).
std::string peer_command(const Peer& peer, const BenchArgs& a, const json& e, const json& report,
                         const fs::path& seq, const fs::path& out) {
    Intrinsics K;
    if (report.contains("intrinsics")) {
        const auto& k = report["intrinsics"];
        K.fx = k.at("fx"), K.fy = k.at("fy"), K.cx = k.at("cx"), K.cy = k.at("cy");
        K.width = k.value("width", 640), K.height = k.value("height", 480);
    } else {
        const auto preset = camera_preset(e.value("camera", std::string("tum-fr1")));
        if (!preset) throw std::runtime_error("unknown camera preset in manifest");
        K = *preset;
    }
    char camera[160];
    std::snprintf(camera, sizeof camera, "%.6g,%.6g,%.6g,%.6g", K.fx, K.fy, K.cx, K.cy);
    std::string cmd = quote(peer.python) + " " + quote(peer.script) + " " + quote(seq.string()) +
                      " --camera " + camera + " --size " + std::to_string(K.width) + "," +
                      std::to_string(K.height) + " -q -o " + quote(out.string());
    cmd += " --depth-scale " + std::to_string(e.value("depth_scale", 5000.0));
    if (e.contains("first")) cmd += " --first " + std::to_string(e["first"].get<int>());
    if (e.contains("frames")) cmd += " --frames " + std::to_string(e["frames"].get<int>());
    cmd += " --voxel " + std::to_string(report.value("voxel_size", 0.01));
    cmd += " --trunc " + std::to_string(report.value("truncation", 0.04));
    if (a.threads > 0) cmd += " --threads " + std::to_string(a.threads);
    return cmd;
}

int run_bench(const BenchArgs& a) {
    ensure_writable_directory(a.output);
    std::optional<Peer> peer;
    if (a.peer) {
        peer = find_peer(a);
        if (!peer->ok())
            std::fprintf(stderr, "bench: note: --peer: %s; peer columns skipped\n",
                         peer->why_not.c_str());
        else
            std::fprintf(stderr, "bench: peer: %s %s\n", peer->python.c_str(),
                         peer->script.c_str());
    }
    json results = json::array();
    for (const auto& manifest_path : a.manifests) {
        const json manifest = read_json(manifest_path);
        const fs::path base = fs::absolute(manifest_path).parent_path();
        for (const auto& e : manifest.at("sequences")) {
            const std::string name = e.at("name");
            fs::path seq = e.at("path").get<std::string>();
            if (seq.is_relative())
                seq = e.contains("synth") ? fs::path(a.output) / seq : base / seq;
            if (e.contains("synth") && !fs::exists(seq / "groundtruth.txt")) {
                const auto& sy = e["synth"];
                if (run(quote(self_path()) + " synth " + quote(seq.string()) + " --frames " +
                        std::to_string(sy.value("frames", 300)) + " --seed " +
                        std::to_string(sy.value("seed", 1))) != 0)
                    throw std::runtime_error("vscan synth failed for " + name);
            }
            if (!fs::exists(seq)) {
                std::fprintf(stderr, "bench: %s: %s not present, skipped\n", name.c_str(),
                             seq.c_str());
                continue;
            }
            const fs::path out = fs::path(a.output) / name;
            std::string cmd = quote(self_path()) + " scan " + quote(seq.string()) + " -o " +
                              quote(out.string()) + " --quiet";
            if (e.contains("camera")) cmd += " --camera " + e["camera"].get<std::string>();
            if (e.contains("depth_scale"))
                cmd += " --depth-scale " + std::to_string(e["depth_scale"].get<double>());
            if (e.contains("first")) cmd += " --first " + std::to_string(e["first"].get<int>());
            if (e.contains("frames")) cmd += " --frames " + std::to_string(e["frames"].get<int>());
            if (a.threads > 0) cmd += " --threads " + std::to_string(a.threads);
            if (run(cmd + " > " + quote((out.string() + ".log"))) != 0)
                throw std::runtime_error("vscan scan failed for " + name + " (see " + out.string() +
                                         ".log)");
            json r = {{"name", name}, {"report", read_json(out / "report.json")}};
            const eval::PlotStyle style{1000, 700, name};
            if (!a.no_plots)
                eval::plot_stage_times((out / "stage_times.png").string(),
                                       eval::read_stage_times((out / "report.json").string()),
                                       style);
            Trajectory gt;
            std::optional<TriMesh> gt_mesh;
            if (fs::exists(seq / "groundtruth.txt")) {
                gt = read_trajectory((seq / "groundtruth.txt").string());
                if (e.contains("gt_mesh"))
                    gt_mesh = read_mesh((seq / e["gt_mesh"].get<std::string>()).string());
                try {
                    evaluate_into(r, gt, out, gt_mesh, a.no_plots ? nullptr : &style);
                } catch (const std::invalid_argument& err) {
                    std::fprintf(stderr, "bench: %s: not evaluated: %s\n", name.c_str(),
                                 err.what());
                    r["eval_error"] = err.what();
                }
            }
            // Without ground truth too: how well the poses lay the depth images on one another
            // (and the ground truth's poses, where there is one).
            try {
                SequenceOptions so;
                so.camera = e.value("camera", std::string());
                so.depth_scale = e.value("depth_scale", 5000.0);
                so.first_frame = e.value("first", 0);
                so.max_frames = e.value("frames", -1);
                const TumSequence sequence(seq.string(), so);
                const Trajectory est = read_trajectory((out / "trajectory.txt").string());
                std::vector<const Trajectory*> trajs{&est};
                if (!gt.empty()) trajs.push_back(&gt);
                const auto sc = eval::sequence_consistency(sequence, trajs);
                r["consistency"] = consistency_json(sc.results[0]);
                if (sc.results.size() > 1) r["consistency_gt"] = consistency_json(sc.results[1]);
            } catch (const std::exception& err) {
                std::fprintf(stderr, "bench: %s: depth consistency not computed: %s\n",
                             name.c_str(), err.what());
            }
            if (peer && peer->ok()) {
                const fs::path peer_out = out / "peer_open3d";
                const std::string log = out.string() + ".peer.log";
                if (run(peer_command(*peer, a, e, r["report"], seq, peer_out) + " > " + quote(log) +
                        " 2>&1") != 0) {
                    std::fprintf(stderr, "bench: %s: the Open3D peer failed (see %s)\n",
                                 name.c_str(), log.c_str());
                } else {
                    const json pr = read_json(peer_out / "report.json");
                    r["peer"] = {{"fps", pr.value("fps", 0.0)},
                                 {"frames_lost", pr.value("frames_lost", 0)},
                                 {"tensor_pipeline", pr.value("tensor_pipeline", std::string())}};
                    if (!gt.empty()) {
                        try {
                            const eval::PlotStyle peer_style{1000, 700, name + " (Open3D)"};
                            evaluate_into(r["peer"], gt, peer_out, gt_mesh,
                                          a.no_plots ? nullptr : &peer_style);
                        } catch (const std::invalid_argument& err) {
                            r["peer"]["eval_error"] = err.what();
                        }
                    }
                }
            }
            results.push_back(r);
        }
    }
    // The table.
    std::ostringstream md;
    md << "| sequence | frames | lost | ATE RMSE (cm) | RPE t (cm/s) | RPE r (°/s) | mesh acc. "
          "median (mm) | compl. ≤2 cm | depth Δz scan / GT (mm) | fps | decode | preprocess | "
          "track | integrate | raycast | peak RSS (MB) |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& r : results) {
        const auto& rep = r["report"];
        auto opt = [&](const char* key, double scale, const char* f) {
            return r.contains(key) ? fmt(f, r[key].get<double>() * scale) : std::string("–");
        };
        md << "| " << r["name"].get<std::string>() << " | " << rep["frames"].get<int>() << " | "
           << rep["frames_lost"].get<int>() << " | " << opt("ate_rmse", 100, "%.2f") << " | "
           << opt("rpe_t_rmse", 100, "%.2f") << " | " << opt("rpe_r_rmse", 1, "%.2f") << " | "
           << opt("mesh_accuracy_median", 1000, "%.2f") << " | "
           << opt("mesh_completeness_2cm", 100, "%.0f %%") << " | ";
        const auto dz = [&](const char* key) {
            return r.contains(key) && r[key]["median"].is_number()
                       ? fmt("%.1f", 1000 * r[key]["median"].get<double>())
                       : std::string("–");
        };
        md << dz("consistency") << " / " << dz("consistency_gt") << " | "
           << fmt("%.1f", rep["fps"].get<double>());
        for (const char* s : {"decode", "preprocess", "track", "integrate", "raycast"})
            md << " | " << fmt("%.1f", rep["stages"][s].get<double>());
        md << " | " << fmt("%.0f", rep["peak_rss_mb"].get<double>()) << " |\n";
    }
    if (peer && peer->ok()) {
        // Side by side with Open3D's legacy pipeline on the same frames and settings.
        md << "\n| sequence | frames | lost ours | lost Open3D | ATE ours (cm) | ATE Open3D (cm) | "
              "ATE Open3D / ours | mesh acc. ours (mm) | mesh acc. Open3D (mm) | fps ours | fps "
              "Open3D | fps ours / Open3D |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";
        std::string tensor_note;
        for (const auto& r : results) {
            if (!r.contains("peer")) continue;
            const auto& p = r["peer"];
            auto get = [](const json& j, const char* key) {
                return j.contains(key) ? j[key].get<double>() : std::nan("");
            };
            auto cell = [](double v, double scale, const char* f) {
                return std::isnan(v) ? std::string("–") : fmt(f, v * scale);
            };
            const double ours_ate = get(r, "ate_rmse"), peer_ate = get(p, "ate_rmse");
            const double ours_fps = r["report"]["fps"].get<double>(), peer_fps = get(p, "fps");
            md << "| " << r["name"].get<std::string>() << " | " << r["report"]["frames"].get<int>()
               << " | " << r["report"]["frames_lost"].get<int>() << " | "
               << p.value("frames_lost", 0) << " | " << cell(ours_ate, 100, "%.2f") << " | "
               << cell(peer_ate, 100, "%.2f") << " | "
               << cell(ours_ate > 0 ? peer_ate / ours_ate : std::nan(""), 1, "%.2f") << " | "
               << cell(get(r, "mesh_accuracy_median"), 1000, "%.2f") << " | "
               << cell(get(p, "mesh_accuracy_median"), 1000, "%.2f") << " | "
               << fmt("%.1f", ours_fps) << " | " << cell(peer_fps, 1, "%.2f") << " | "
               << cell(peer_fps > 0 ? ours_fps / peer_fps : std::nan(""), 1, "%.1f") << " |\n";
            const std::string t = p.value("tensor_pipeline", std::string());
            if (!t.empty() && t != "available") tensor_note = t;
        }
        if (!tensor_note.empty())
            md << "\nOpen3D tensor SLAM pipeline " << tensor_note
               << " (the legacy pipeline above does not need it).\n";
        md << "\nATE is over the tracked frames of each; a lost frame has no pose.\n";
    }
    std::printf("%s", md.str().c_str());
    write_file_atomically((fs::path(a.output) / "results.json").string(), results.dump(2) + "\n");
    write_file_atomically((fs::path(a.output) / "results.md").string(), md.str());
    if (!a.markdown.empty()) write_file_atomically(a.markdown, md.str());
    return 0;
}

}  // namespace

Command add_bench_command(CLI::App& app) {
    auto a = std::make_shared<BenchArgs>();
    auto* c =
        app.add_subcommand("bench", "Scan and evaluate every sequence of manifests; print a table");
    c->footer(
        "Example:\n  vscan bench datasets/manifests/synthetic.json datasets/manifests/shared.json "
        "-o bench_out\n"
        "  vscan bench datasets/manifests/shared.json -o bench_out --peer\n"
        "Stage columns are mean milliseconds per frame. \"depth Δz\" is the depth consistency "
        "of the scan's poses and of the ground truth's (median |dz| of reprojected depth "
        "images, as vscan eval --sequence). Each sequence's directory gets "
        "stage_times.png, and with ground truth trajectory_topview.png and ate_over_time.png.");
    c->add_option("manifests", a->manifests, "Manifest JSON files (see datasets/manifests/)")
        ->required()
        ->check(CLI::ExistingFile);
    c->add_option("-o,--output", a->output, "Output directory")->capture_default_str();
    c->add_option("--markdown", a->markdown, "Also write the table to this file");
    c->add_option("--threads", a->threads, "Worker threads per scan (default: all cores)");
    c->add_flag("--no-plots", a->no_plots,
                "Do not write the PNG plots (stage_times, trajectory_topview, ate_over_time) "
                "into each sequence's output directory");
    c->add_flag("--peer", a->peer,
                "Also run Open3D's legacy RGB-D pipeline (tools/peer_open3d.py) on each sequence "
                "and print a side-by-side table; skipped with a note when Open3D is missing");
    c->add_option("--peer-script", a->peer_script,
                  "Path of peer_open3d.py (default: tools/peer_open3d.py of the source tree "
                  "above the executable)");
    c->add_option("--peer-python", a->peer_python,
                  "Python interpreter for the peer (default: python3, else /usr/bin/python3)");
    return {c, [a] { return run_bench(*a); }};
}

}  // namespace vscan::cli
