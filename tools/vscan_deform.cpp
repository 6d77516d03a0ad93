// vscan deform: non-rigid registration (embedded deformation graph) of a mesh onto a target,
// or tracking of a template through a sequence of targets.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "icp/point_cloud.hpp"
#include "io/camera.hpp"
#include "io/file_util.hpp"
#include "io/image_io.hpp"
#include "io/mesh_io.hpp"
#include "io/sequence.hpp"
#include "tools/articulate_options.hpp"
#include "tools/camera_options.hpp"
#include "tools/commands.hpp"
#include "tools/deform_options.hpp"
#include "tools/progress.hpp"
#include "trackers/articulate/sequence.hpp"
#include "trackers/deform/nonrigid.hpp"

namespace vscan::cli {
namespace {

namespace fs = std::filesystem;

struct DeformArgs {
    std::string source, target, output, sequence, landmarks, correspondences, graph;
    bool json = false, quiet = false;
    CameraArgs camera;
    deform::NonRigidConfig config;
    SequenceStartArgs start;  // --sequence: how each frame starts
};

bool is_depth_image(const std::string& path) {
    std::string ext = fs::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    return ext == ".png";
}

bool is_mesh_file(const fs::path& p) {
    std::string ext = p.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    return ext == ".ply" || ext == ".obj" || ext == ".off";
}

/// Depth pixels back-projected to points (camera frame, metres), normals by PCA.
deform::Target depth_target(const DepthImage& depth, const Intrinsics& K, const std::string& name) {
    // Intrinsics::backproject holds for negative focal lengths too (a flipped axis).
    if (depth.width != K.width || depth.height != K.height)
        throw std::invalid_argument("'" + name + "' is " + std::to_string(depth.width) + "x" +
                                    std::to_string(depth.height) + ", the intrinsics say " +
                                    std::to_string(K.width) + "x" + std::to_string(K.height));
    icp::PointCloud cloud;
    for (int v = 0; v < depth.height; ++v)
        for (int u = 0; u < depth.width; ++u) {
            const float z = depth(u, v);
            if (z > 0 && std::isfinite(z))
                cloud.points.push_back(K.backproject(float(u), float(v), z));
        }
    if (cloud.points.size() < 10)
        throw std::runtime_error("'" + name + "' has " + std::to_string(cloud.points.size()) +
                                 " valid depth pixels");
    return deform::make_target(std::move(cloud));
}

deform::Target read_target(const DeformArgs& a, const std::string& path) {
    if (is_depth_image(path)) {
        if (a.camera.intrinsics.empty() && a.camera.camera.empty())
            throw std::invalid_argument(
                "'" + path + "' is a depth image: give its camera (--intrinsics or --camera)");
        SequenceOptions so;
        a.camera.apply(so);
        const auto preset = so.intrinsics ? so.intrinsics : camera_preset(so.camera);
        if (!preset)
            throw std::invalid_argument("unknown camera preset '" + so.camera +
                                        "' (known: " + camera_preset_names() + ")");
        const Intrinsics K = *preset;
        return depth_target(read_depth(path, a.camera.depth_scale), K, path);
    }
    const TriMesh mesh = read_mesh(path);
    if (mesh.n_vertices() == 0) throw std::runtime_error("'" + path + "' has no vertices");
    return deform::make_target(mesh);
}

/// Lines `source_vertex target_vertex` (0-based; '#' comments, blank lines skipped).
std::vector<deform::Landmark> read_landmarks(const std::string& path, size_t source_vertices,
                                             const deform::Target& target, bool target_is_image) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot read landmarks '" + path + "'");
    if (target_is_image)
        throw std::invalid_argument("landmarks '" + path +
                                    "' name target vertices, but the target is a depth image");
    std::vector<deform::Landmark> out;
    std::string line;
    for (size_t n = 1; std::getline(in, line); ++n) {
        const auto hash = line.find('#');
        if (hash != std::string::npos) line.resize(hash);
        std::istringstream s(line);
        long long a = 0, b = 0;
        std::string rest;
        if (!(s >> a)) {
            if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
            throw std::invalid_argument(path + ":" + std::to_string(n) +
                                        ": expected 'source_vertex target_vertex'");
        }
        if (!(s >> b) || (s >> rest))
            throw std::invalid_argument(path + ":" + std::to_string(n) +
                                        ": expected 'source_vertex target_vertex'");
        if (a < 0 || size_t(a) >= source_vertices)
            throw std::out_of_range(path + ":" + std::to_string(n) + ": source vertex " +
                                    std::to_string(a) + " does not exist (the source has " +
                                    std::to_string(source_vertices) + ")");
        if (b < 0 || size_t(b) >= target.cloud.size())
            throw std::out_of_range(path + ":" + std::to_string(n) + ": target vertex " +
                                    std::to_string(b) + " does not exist (the target has " +
                                    std::to_string(target.cloud.size()) + ")");
        out.push_back({int(a), target.cloud.points[size_t(b)].cast<double>()});
    }
    return out;
}

TriMesh deformed_mesh(const TriMesh& source, const deform::NonRigidResult& r) {
    TriMesh out = source;
    out.request_vertex_normals();
    for (auto v : out.vertices()) {
        const Eigen::Vector3d& p = r.vertices[size_t(v.idx())];
        const Eigen::Vector3d& n = r.normals[size_t(v.idx())];
        out.set_point(v, {float(p.x()), float(p.y()), float(p.z())});
        if (n.allFinite()) out.set_normal(v, {float(n.x()), float(n.y()), float(n.z())});
    }
    return out;
}

void write_correspondences(const std::string& path, const deform::NonRigidResult& r) {
    std::ostringstream s;
    s << "vertex,x,y,z,distance\n";
    char line[160];
    for (size_t i = 0; i < r.matched.size(); ++i) {
        if (std::isfinite(r.distance[i]))
            std::snprintf(line, sizeof line, "%zu,%.9g,%.9g,%.9g,%.9g\n", i, r.matched[i].x(),
                          r.matched[i].y(), r.matched[i].z(), r.distance[i]);
        else
            std::snprintf(line, sizeof line, "%zu,,,,\n", i);
        s << line;
    }
    write_file_atomically(path, s.str());
}

/// The graph as an OBJ: a vertex per node at its deformed position, a line per edge.
void write_graph(const std::string& path, const deform::DeformationModel& model) {
    std::ostringstream s;
    s << "# vscan deform: deformation graph, " << model.graph().nodes.size() << " nodes, "
      << model.graph().edges.size() << " edges\n";
    char line[160];
    for (int j = 0; j < int(model.graph().nodes.size()); ++j) {
        const Eigen::Vector3d p = model.node_position(j);
        std::snprintf(line, sizeof line, "v %.9g %.9g %.9g\n", p.x(), p.y(), p.z());
        s << line;
    }
    for (const auto& [a, b] : model.graph().edges) s << "l " << a + 1 << ' ' << b + 1 << '\n';
    write_file_atomically(path, s.str());
}

nlohmann::json stages_json(const deform::NonRigidResult& r) {
    nlohmann::json stages = nlohmann::json::array();
    for (const auto& st : r.stages)
        stages.push_back({{"stiffness", st.stiffness},
                          {"iterations", st.iterations},
                          {"energy",
                           {{"total", st.energy},
                            {"data", st.data},
                            {"smoothness", st.smoothness},
                            {"landmarks", st.landmarks}}},
                          {"rmse", st.rmse},
                          {"inlier_ratio", st.inlier_ratio},
                          {"seconds", st.seconds}});
    return stages;
}

/// Mean distance of the deformed vertices that found a target point.
double mean_distance(const deform::NonRigidResult& r, size_t* matched = nullptr) {
    double sum = 0;
    size_t n = 0;
    for (double d : r.distance)
        if (std::isfinite(d)) {
            sum += d;
            ++n;
        }
    if (matched) *matched = n;
    return n ? sum / double(n) : NAN;
}

int run_pair(const DeformArgs& a) {
    const TriMesh source = read_mesh(a.source);
    if (source.n_vertices() == 0) throw std::runtime_error("'" + a.source + "' has no vertices");
    const deform::Target target = read_target(a, a.target);
    const std::vector<deform::Landmark> landmarks =
        a.landmarks.empty()
            ? std::vector<deform::Landmark>{}
            : read_landmarks(a.landmarks, source.n_vertices(), target, is_depth_image(a.target));
    deform::NonRigidRegistration reg(source, a.config);
    ProgressLine bar(0.0);  // a pair's stages come seconds apart: every one off a terminal too
    const auto progress = [&](int s, int n) {
        if (!a.quiet) bar.show("stage " + std::to_string(s) + "/" + std::to_string(n), s == n);
    };
    const deform::NonRigidResult r = reg.register_to(target, landmarks, progress);
    bar.break_line();
    write_mesh(a.output, deformed_mesh(source, r));
    if (!a.correspondences.empty()) write_correspondences(a.correspondences, r);
    if (!a.graph.empty()) write_graph(a.graph, reg.model());
    size_t matched = 0;
    const double mean = mean_distance(r, &matched);
    if (a.json) {
        nlohmann::json j;
        j["source_vertices"] = source.n_vertices();
        j["target_points"] = target.cloud.size();
        j["nodes"] = reg.model().graph().nodes.size();
        j["edges"] = reg.model().graph().edges.size();
        j["landmarks"] = landmarks.size();
        j["stages"] = stages_json(r);
        j["mean_distance"] = std::isfinite(mean) ? nlohmann::json(mean) : nlohmann::json();
        j["matched_ratio"] = double(matched) / double(source.n_vertices());
        j["seconds"] = r.seconds;
        std::printf("%s\n", j.dump(2).c_str());
    } else {
        const auto& last = r.stages.back();
        std::printf("deformed      %zu vertices with %zu nodes, %zu edges\n", source.n_vertices(),
                    reg.model().graph().nodes.size(), reg.model().graph().edges.size());
        std::printf("stages        %zu (stiffness %.3g -> %.3g), %d iterations in the last\n",
                    r.stages.size(), r.stages.front().stiffness, last.stiffness, last.iterations);
        std::printf("rmse          %.6g (point-to-plane, inliers)\n", last.rmse);
        std::printf("inlier ratio  %.4f\n", last.inlier_ratio);
        std::printf("mean distance %.6g (%zu of %zu vertices within the gate)\n", mean, matched,
                    source.n_vertices());
        std::printf("time          %.3f s\n", r.seconds);
        std::printf("wrote         %s\n", a.output.c_str());
    }
    return 0;
}

/// The camera as the sequence states it (a negative focal length kept): depth points in the
/// dataset's own camera frame, where its templates live.
Intrinsics stated_camera(const TumSequence& sequence) {
    Intrinsics K = sequence.intrinsics();
    K.fx *= sequence.axis_signs().x();
    K.fy *= sequence.axis_signs().y();
    return K;
}

/// The frames of a sequence folder: a TUM-layout depth sequence (depth.txt) or meshes in name
/// order.
struct Frames {
    std::unique_ptr<TumSequence> tum;
    std::vector<fs::path> meshes;
    [[nodiscard]] size_t size() const { return tum ? tum->size() : meshes.size(); }
};

Frames list_frames(const DeformArgs& a) {
    Frames f;
    if (!fs::is_directory(a.sequence))
        throw std::runtime_error("--sequence '" + a.sequence + "' is not a directory");
    if (fs::exists(fs::path(a.sequence) / "depth.txt") ||
        fs::exists(fs::path(a.sequence) / "associations.txt")) {
        SequenceOptions so;
        a.camera.apply(so);
        f.tum = std::make_unique<TumSequence>(a.sequence, so);
        return f;
    }
    for (const auto& e : fs::directory_iterator(a.sequence))
        if (e.is_regular_file() && is_mesh_file(e.path())) f.meshes.push_back(e.path());
    std::sort(f.meshes.begin(), f.meshes.end());
    if (f.meshes.empty())
        throw std::runtime_error("--sequence '" + a.sequence +
                                 "' holds neither depth.txt nor .ply/.obj/.off meshes");
    return f;
}

int run_sequence(const DeformArgs& a) {
    const TriMesh source = read_mesh(a.source);
    if (source.n_vertices() == 0) throw std::runtime_error("'" + a.source + "' has no vertices");
    if (!a.landmarks.empty())
        throw std::invalid_argument("--landmarks applies to a pair, not to --sequence");
    const Frames frames = list_frames(a);
    const articulate::SequenceTrackConfig track = a.start.config();
    ensure_writable_directory(a.output);
    ensure_writable_directory((fs::path(a.output) / "frames").string());
    deform::NonRigidRegistration reg(source, a.config);
    std::vector<std::vector<Eigen::Vector3f>> animation;
    std::vector<double> times;
    nlohmann::json report_frames = nlohmann::json::array();
    int skipped = 0;
    ProgressLine bar;
    const auto t0 = std::chrono::steady_clock::now();
    for (size_t k = 0; k < frames.size(); ++k) {
        const std::string name =
            frames.tum ? frames.tum->entries()[k].depth_path : frames.meshes[k].string();
        const std::string stem = fs::path(name).stem().string();
        nlohmann::json row = {{"frame", k}, {"name", stem}};
        try {
            const deform::Target target =
                frames.tum
                    ? depth_target(frames.tum->load_depth(k), stated_camera(*frames.tum), name)
                    : deform::make_target(read_mesh(name));
            const articulate::SequenceFrame f = articulate::track_frame(reg, target, track);
            const deform::NonRigidResult& r = f.result;
            const fs::path out = fs::path(a.output) / "frames" / (stem + ".ply");
            write_mesh(out.string(), deformed_mesh(source, r));
            std::vector<Eigen::Vector3f> v;
            for (const auto& p : r.vertices) v.push_back(p.cast<float>());
            animation.push_back(std::move(v));
            times.push_back(frames.tum ? frames.tum->entries()[k].depth_timestamp
                                       : double(k) / 10.0);
            size_t matched = 0;
            const double mean = mean_distance(r, &matched);
            row["tracked"] = true;
            row["stages"] = stages_json(r);
            row["rmse"] = r.stages.back().rmse;
            row["inlier_ratio"] = r.stages.back().inlier_ratio;
            row["mean_distance"] = std::isfinite(mean) ? nlohmann::json(mean) : nlohmann::json();
            row["start"] = articulate::to_string(f.kept);
            const auto number = [](double x) {
                return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json();
            };
            row["fit_previous"] = number(f.fit_previous);
            row["fit_articulated"] = number(f.fit_articulated);
            if (track.init == articulate::SequenceInit::Articulated) {
                row["parts"] = f.parts;
                row["articulate_seconds"] = f.articulate_seconds;
            }
            if (!f.articulate_error.empty()) row["articulate_error"] = f.articulate_error;
            row["seconds"] = f.seconds;
        } catch (const std::exception& e) {
            ++skipped;
            row["tracked"] = false;
            row["error"] = e.what();
            bar.break_line();
            std::fprintf(stderr, "warning: frame %zu (%s) skipped: %s\n", k, stem.c_str(),
                         e.what());
        }
        report_frames.push_back(row);
        if (!a.quiet)
            bar.show("frame " + std::to_string(k + 1) + "/" + std::to_string(frames.size()),
                     k + 1 == frames.size());
    }
    bar.break_line();
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (animation.empty())
        throw std::runtime_error("no frame of '" + a.sequence + "' could be registered");
    // The animation starts at 0 s; frame times from the sequence's stamps (meshes: 10 per second).
    for (auto& t : times) t -= times.front();
    for (size_t k = 1; k < times.size(); ++k)
        if (!(times[k] > times[k - 1])) times[k] = times[k - 1] + 1e-3;
    write_glb_animation((fs::path(a.output) / "animation.glb").string(), source, animation, times);
    nlohmann::json report = {
        {"template", a.source},      {"sequence", a.sequence},
        {"init", a.start.init},      {"guard", track.guard},
        {"frames", frames.size()},   {"tracked", animation.size()},
        {"skipped", skipped},        {"nodes", reg.model().graph().nodes.size()},
        {"seconds", seconds},        {"seconds_per_frame", seconds / double(frames.size())},
        {"per_frame", report_frames}};
    write_file_atomically((fs::path(a.output) / "report.json").string(), report.dump(2) + "\n");
    std::printf("tracked       %zu of %zu frames (%d skipped)\n", animation.size(), frames.size(),
                skipped);
    std::printf("time          %.2f s (%.3f s a frame)\n", seconds,
                seconds / double(frames.size()));
    std::printf("wrote         %s/{frames/*.ply, animation.glb, report.json}\n", a.output.c_str());
    return skipped == int(frames.size()) ? 1 : 0;
}

}  // namespace

Command add_deform_command(CLI::App& app) {
    auto a = std::make_shared<DeformArgs>();
    auto* c = app.add_subcommand(
        "deform",
        "Non-rigidly deform SOURCE onto TARGET (embedded deformation graph), or track a template "
        "through --sequence DIR");
    c->footer(
        "SOURCE: a mesh (.ply, .obj, .off); its topology and vertex order are kept. TARGET: a "
        "mesh, a point\n"
        "cloud or a depth image (.png, with --intrinsics/--camera and --depth-scale).\n"
        "Examples:\n"
        "  vscan deform horse_0001.obj horse_0010.obj -o deformed.ply --landmarks pairs.txt "
        "--json\n"
        "  vscan deform template.ply scan.png --intrinsics 525,525,319.5,239.5 --depth-scale 1000 "
        "-o out.glb\n"
        "  vscan deform horse_0001.obj --sequence horse_gallop/ -o tracked/");
    c->add_option("SOURCE", a->source, "Mesh to deform (the template with --sequence)")->required();
    c->add_option("TARGET", a->target, "Mesh, point cloud or depth image to deform onto");
    c->add_option("-o,--output", a->output,
                  "Deformed SOURCE (.ply, .obj, .glb); with --sequence, the output directory")
        ->required();
    c->add_option("--sequence", a->sequence,
                  "Track SOURCE through DIR: meshes in name order, or a TUM-layout depth sequence");
    c->add_option("--landmarks", a->landmarks, "Lines 'source_vertex target_vertex' (0-based)");
    c->add_option("--correspondences", a->correspondences,
                  "Write per source vertex its closest target point and distance (CSV)");
    c->add_option("--graph", a->graph,
                  "Write the deformed graph: nodes and edges (OBJ with lines)");
    c->add_flag("--json", a->json,
                "Print JSON: per stage energy terms, iterations, RMSE, inlier ratio, seconds");
    c->add_flag("-q,--quiet", a->quiet, "No progress on stderr");
    add_sequence_start_options(c, a->start);
    add_camera_options(c, a->camera, "Depth target: ");
    add_nonrigid_options(c, a->config);
    return {c, [a] {
                if (a->sequence.empty() == a->target.empty())
                    throw std::invalid_argument("give either TARGET or --sequence DIR");
                return a->sequence.empty() ? run_pair(*a) : run_sequence(*a);
            }};
}

}  // namespace vscan::cli
