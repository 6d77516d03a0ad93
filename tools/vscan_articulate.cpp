// vscan articulate: automatic articulated registration of two shapes (Chang & Zwicker 2008):
// parts, their motions, SOURCE moved onto TARGET.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "io/file_util.hpp"
#include "io/mesh_io.hpp"
#include "tools/articulate_options.hpp"
#include "tools/commands.hpp"
#include "tools/progress.hpp"
#include "trackers/articulate/articulate.hpp"
#include "trackers/deform/nonrigid.hpp"

namespace vscan::cli {
namespace {

struct ArticulateArgs {
    std::string source, target, output, labels, transforms, refine = "rigid";
    bool json = false, quiet = false;
    articulate::ArticulateConfig config;
    deform::NonRigidConfig nonrigid;
};

namespace fs = std::filesystem;

/// Fails before any work when an output cannot be written: its folder must exist, and a mesh
/// must have an extension that write_mesh knows.
void check_output(const std::string& path, bool mesh) {
    const fs::path p(path);
    const fs::path dir = p.parent_path().empty() ? fs::path(".") : p.parent_path();
    if (!fs::is_directory(dir))
        throw std::runtime_error("cannot write '" + path + "': folder '" + dir.string() +
                                 "' does not exist");
    if (mesh) {
        std::string ext = p.extension().string();
        std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
        if (ext != ".ply" && ext != ".obj" && ext != ".off" && ext != ".glb")
            throw std::invalid_argument("-o '" + path + "': want .ply, .obj, .off or .glb");
    }
}

/// A shape's points and normals; errors name the file.
icp::PointCloud read_shape(const std::string& path, TriMesh& mesh) {
    mesh = read_mesh(path);
    try {
        return articulate::shape_points(mesh);
    } catch (const std::exception& e) {
        throw std::runtime_error("'" + path + "': " + e.what());
    }
}

/// A colour per part: evenly spaced hues, saturated.
OpenMesh::Vec3uc part_colour(int part) {
    const double h = std::fmod(double(part) * 0.618033988749895, 1.0) * 6.0;
    const int i = int(h);
    const double f = h - i;
    const double v[6][3] = {{1, f, 0},     {1 - f, 1, 0}, {0, 1, f},
                            {0, 1 - f, 1}, {f, 0, 1},     {1, 0, 1 - f}};
    const auto c = v[i % 6];
    return {uint8_t(40 + 200 * c[0]), uint8_t(40 + 200 * c[1]), uint8_t(40 + 200 * c[2])};
}

std::string transforms_text(const articulate::ArticulateResult& r) {
    std::ostringstream s;
    s << "# vscan articulate: " << r.transforms.size()
      << " parts, each a 4x4 taking SOURCE coordinates to TARGET's\n";
    char line[200];
    for (size_t p = 0; p < r.transforms.size(); ++p) {
        s << "# part " << p << ": " << r.part_size[p] << " source vertices\n";
        const Eigen::Matrix4d M = r.transforms[p].matrix();
        for (int i = 0; i < 4; ++i) {
            std::snprintf(line, sizeof line, "%.9g %.9g %.9g %.9g\n", M(i, 0), M(i, 1), M(i, 2),
                          M(i, 3));
            s << line;
        }
    }
    return s.str();
}

int run(const ArticulateArgs& a) {
    if (a.refine != "rigid" && a.refine != "nonrigid" && a.refine != "none")
        throw std::invalid_argument("--refine '" + a.refine + "': want rigid, nonrigid or none");
    check_output(a.output, true);
    if (!a.labels.empty()) check_output(a.labels, false);
    if (!a.transforms.empty()) check_output(a.transforms, false);
    TriMesh source, target;
    const icp::PointCloud sp = read_shape(a.source, source);
    const icp::PointCloud tp = read_shape(a.target, target);
    articulate::ArticulateConfig config = a.config;
    config.refine = a.refine != "none";
    ProgressLine bar(0.0);
    const auto progress = [&](const std::string& stage, int k, int n) {
        if (!a.quiet)
            bar.show(stage + " (" + std::to_string(k) + "/" + std::to_string(n) + ")", false);
    };
    articulate::ArticulateResult r;
    try {
        r = articulate::register_articulated(sp, tp, config, progress);
    } catch (const std::exception& e) {
        bar.break_line();
        throw std::runtime_error("'" + a.source + "' onto '" + a.target + "': " + e.what());
    }
    std::vector<Eigen::Vector3d> points = r.points, normals = r.normals;
    double nonrigid_seconds = 0;
    if (a.refine == "nonrigid") {
        if (!a.quiet) bar.show("non-rigid refinement", false);
        try {
            const deform::NonRigidResult nr =
                articulate::refine_nonrigid(source, r, deform::make_target(target), a.nonrigid);
            points = nr.vertices;
            normals = nr.normals;
            nonrigid_seconds = nr.seconds;
        } catch (const std::exception& e) {
            bar.break_line();
            throw std::runtime_error("'" + a.source + "' onto '" + a.target +
                                     "', non-rigid refinement: " + e.what());
        }
    }
    bar.break_line();
    TriMesh out = source;
    for (auto v : out.vertices()) {
        const auto& p = points[size_t(v.idx())];
        const auto& n = normals[size_t(v.idx())];
        out.set_point(v, {float(p.x()), float(p.y()), float(p.z())});
        if (n.allFinite()) out.set_normal(v, {float(n.x()), float(n.y()), float(n.z())});
        if (!a.labels.empty()) out.set_color(v, part_colour(r.labels[size_t(v.idx())]));
    }
    // The mesh first (the output that matters), then the text files.
    write_mesh(a.output, out);
    if (!a.labels.empty()) {
        std::ostringstream s;
        for (int p : r.labels) s << p << '\n';
        write_file_atomically(a.labels, s.str());
    }
    if (!a.transforms.empty()) write_file_atomically(a.transforms, transforms_text(r));
    if (a.json) {
        nlohmann::json parts = nlohmann::json::array();
        for (size_t p = 0; p < r.transforms.size(); ++p) {
            const Eigen::Matrix4d M = r.transforms[p].matrix();
            nlohmann::json m = nlohmann::json::array();
            for (int i = 0; i < 4; ++i) m.push_back({M(i, 0), M(i, 1), M(i, 2), M(i, 3)});
            parts.push_back({{"part", p}, {"source_vertices", r.part_size[p]}, {"transform", m}});
        }
        nlohmann::json joints = nlohmann::json::array();
        for (const auto& j : r.joints)
            joints.push_back({{"parts", {j.a, j.b}},
                              {"at", {j.x.x(), j.x.y(), j.x.z()}},
                              {"edges", int(j.weight)}});
        const auto energy = [](const articulate::EnergyTerms& e) {
            return nlohmann::json{{"data", e.data},
                                  {"smoothness", e.smoothness},
                                  {"consistency", e.consistency},
                                  {"total", e.total()}};
        };
        nlohmann::json j = {{"source_vertices", sp.size()},
                            {"target_vertices", tp.size()},
                            {"samples", {r.source_samples, r.target_samples}},
                            {"motions_sampled", r.motions},
                            {"modes", r.modes},
                            {"proposals", r.proposals},
                            {"limb_moves", r.limb_moves},
                            {"parts", parts},
                            {"joints", joints},
                            {"labelling",
                             {{"initial", energy(r.initial_energy)},
                              {"final", energy(r.final_energy)},
                              {"cycles", r.expansion.cycles},
                              {"moves", r.expansion.moves}}},
                            {"refine", a.refine},
                            {"seconds",
                             {{"features", r.seconds.features},
                              {"motions", r.seconds.motions},
                              {"clustering", r.seconds.clustering},
                              {"labelling", r.seconds.labelling},
                              {"refinement", r.seconds.refinement},
                              {"nonrigid", nonrigid_seconds},
                              {"total", r.seconds.total + nonrigid_seconds}}}};
        if (config.refine && a.refine == "rigid") {
            nlohmann::json terms = nlohmann::json::array();
            for (const auto& t : r.refinement.terms)
                terms.push_back(
                    {{"name", t.name}, {"cost", t.cost}, {"rmse", t.rmse}, {"inliers", t.inliers}});
            j["refinement"] = {{"iterations", r.refinement.iterations},
                               {"converged", r.refinement.converged},
                               {"initial_cost", r.refinement.initial_cost},
                               {"cost", r.refinement.cost},
                               {"terms", terms}};
        }
        std::printf("%s\n", j.dump(2).c_str());
    } else {
        std::printf("parts         %zu (from %zu motion modes of %zu sampled motions)\n",
                    r.transforms.size(), r.modes, r.motions);
        std::printf("part sizes   ");
        for (int n : r.part_size) std::printf(" %d", n);
        std::printf(" source vertices\n");
        std::printf("joints        %zu\n", r.joints.size());
        std::printf(
            "labelling     energy %.4g -> %.4g (data %.4g, smoothness %.4g, consistency "
            "%.4g), %d cycles\n",
            r.initial_energy.total(), r.final_energy.total(), r.final_energy.data,
            r.final_energy.smoothness, r.final_energy.consistency, r.expansion.cycles);
        std::printf(
            "time          %.2f s (features %.2f, motions %.2f, clustering %.2f, "
            "labelling %.2f, refinement %.2f%s)\n",
            r.seconds.total + nonrigid_seconds, r.seconds.features, r.seconds.motions,
            r.seconds.clustering, r.seconds.labelling, r.seconds.refinement,
            a.refine == "nonrigid"
                ? (", non-rigid " + std::to_string(nonrigid_seconds).substr(0, 5)).c_str()
                : "");
        std::printf("wrote         %s\n", a.output.c_str());
    }
    return 0;
}

}  // namespace

Command add_articulate_command(CLI::App& app) {
    auto a = std::make_shared<ArticulateArgs>();
    auto* c = app.add_subcommand(
        "articulate",
        "Register SOURCE onto TARGET, two shapes of one articulated object in different poses: "
        "finds its rigid parts and their motions (no template, markers or segmentation)");
    c->footer(
        "SOURCE, TARGET: meshes or point clouds (.ply, .obj, .off), sampled independently (no "
        "vertex\n"
        "order or count is relied on). OUT: SOURCE in its own vertex order moved onto TARGET.\n"
        "Examples:\n"
        "  vscan articulate horse_0001.obj horse_0010.obj -o moved.ply --labels parts.txt "
        "--json\n"
        "  vscan articulate arm_a.ply arm_b.ply -o moved.glb --transforms parts.txt --refine "
        "nonrigid");
    c->add_option("SOURCE", a->source, "Shape to move")->required();
    c->add_option("TARGET", a->target, "Shape to move it onto")->required();
    c->add_option("-o,--output", a->output, "SOURCE moved onto TARGET (.ply, .obj, .off, .glb)")
        ->required();
    c->add_option("--labels", a->labels,
                  "Write one part index per source vertex (and colour OUT by part)");
    c->add_option("--transforms", a->transforms, "Write one 4x4 per part (text)");
    c->add_option("--refine", a->refine,
                  "After the labelling: rigid (per-part ICP with joints), nonrigid (then the "
                  "deformation graph from the parts), none")
        ->capture_default_str()
        ->check(CLI::IsMember({"rigid", "nonrigid", "none"}));
    c->add_flag("--json", a->json, "Print JSON: parts, sizes, energy terms, timings");
    c->add_flag("-q,--quiet", a->quiet, "No progress on stderr");
    add_articulate_options(c, a->config);
    add_nonrigid_refine_options(c, a->nonrigid);
    return {c, [a] { return run(*a); }};
}

}  // namespace vscan::cli
