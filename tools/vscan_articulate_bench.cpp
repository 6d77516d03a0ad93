// vscan articulate-bench: automatic articulated registration over pairs of frames of
// fixed-topology mesh sequences (horse gallop, crane), each shape resampled independently
// (its own voxel subsampling and a shuffled order), so that the known vertex correspondence
// is the ground truth but the method cannot use it.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <numeric>
#include <random>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "icp/correspondence.hpp"
#include "io/file_util.hpp"
#include "io/mesh_io.hpp"
#include "raycast/mesh_raycast.hpp"
#include "tools/articulate_options.hpp"
#include "tools/commands.hpp"
#include "trackers/articulate/articulate.hpp"
#include "trackers/deform/nonrigid.hpp"
#include "trackers/deform/perturb.hpp"

namespace vscan::cli {
namespace {

namespace fs = std::filesystem;

struct BenchArgs {
    std::string data = "../shared/data";
    std::vector<std::string> sets = {"horse_gallop", "vlasic_crane"};
    std::vector<std::string> perturbations = {"clean"};
    std::string pairs = "all";  // all, or a stride "stepN" (frame i with i + N)
    int max_pairs = 0;
    std::vector<std::string> only;  // keep only pairs named SOURCE:TARGET (file names)
    std::string json, markdown, refine = "rigid";
    articulate::ArticulateConfig config;
    deform::NonRigidConfig nonrigid;
};

uint64_t fnv1a(const std::string& s) {
    uint64_t h = 1469598103934665603ull;
    for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
    return h;
}

/// A shape resampled: one vertex per voxel (a random one), voxel edge and grid offset drawn
/// from the seed, order shuffled; `index` maps each point back to its mesh vertex.
struct Resampled {
    icp::PointCloud cloud;
    std::vector<int> index;
};

Resampled resample(const TriMesh& mesh, uint64_t seed) {
    std::vector<Eigen::Vector3d> v, n;
    deform::mesh_vertices(mesh, v, n);
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(0, 1);
    const double edge = deform::mean_edge_length(mesh);
    const double voxel = edge * (1.0 + 0.6 * u(rng));
    const Eigen::Vector3d offset(u(rng) * voxel, u(rng) * voxel, u(rng) * voxel);
    std::vector<int> order(v.size());
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    std::map<std::tuple<long, long, long>, int> cell;
    Resampled r;
    for (int i : order) {
        const Eigen::Vector3d c = (v[size_t(i)] + offset) / voxel;
        const auto key = std::make_tuple(long(std::floor(c.x())), long(std::floor(c.y())),
                                         long(std::floor(c.z())));
        if (!cell.emplace(key, i).second || !n[size_t(i)].allFinite()) continue;
        r.cloud.points.push_back(v[size_t(i)].cast<float>());
        r.cloud.normals.push_back(n[size_t(i)].cast<float>());
        r.index.push_back(i);
    }
    return r;
}

/// Missing data: the share `fraction` of points furthest along a seeded direction removed.
void cut(Resampled& r, double fraction, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> g(0, 1);
    const Eigen::Vector3d dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    std::vector<double> h;
    for (const auto& p : r.cloud.points) h.push_back(dir.dot(p.cast<double>()));
    std::vector<double> sorted = h;
    std::sort(sorted.begin(), sorted.end());
    const double limit = sorted[size_t(double(sorted.size() - 1) * (1.0 - fraction))];
    Resampled out;
    for (size_t i = 0; i < h.size(); ++i)
        if (h[i] <= limit) {
            out.cloud.points.push_back(r.cloud.points[i]);
            out.cloud.normals.push_back(r.cloud.normals[i]);
            out.index.push_back(r.index[i]);
        }
    r = std::move(out);
}

void add_noise(Resampled& r, double sigma, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<float> g(0, float(sigma));
    for (auto& p : r.cloud.points) p += Eigen::Vector3f(g(rng), g(rng), g(rng));
    icp::estimate_normals(r.cloud);  // noisy points, noisy normals: as a scanner would give
}

/// P of a perturbation "noiseP" (P > 0, % of the diagonal).
double noise_percent(const std::string& kind) {
    size_t used = 0;
    double p = 0;
    try {
        p = std::stod(kind.substr(5), &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (used == 0 || used != kind.size() - 5 || !(p > 0))
        throw std::invalid_argument("perturbation '" + kind +
                                    "': want noiseP with P > 0 (% of the diagonal), e.g. noise0.5");
    return p;
}

struct Row {
    std::string set, source, target, perturbation;
    double within5 = 0, oracle = 0, median = 0, hausdorff = 0, seconds = 0;
    double hausdorff95 = 0;  ///< the 95th percentile of both ways' distances
    double floor = 0;        ///< Hausdorff of the source points at their true places
    double from_target = 0;  ///< the target -> result way alone
    /// Between surfaces: the source mesh moved by the result (each vertex with the part of its
    /// nearest resampled point) and the target mesh, vertex to surface both ways; 0 when exact.
    double surface = 0;
    int parts = 0;
};

/// Distances from each point of `from` to its nearest in `to` (appended); returns the largest.
double hausdorff_one_way(const std::vector<Eigen::Vector3f>& from, const icp::KdTreeSearch& to,
                         std::vector<double>* all = nullptr) {
    double worst = 0;
    for (const auto& p : from) {
        icp::Match m;
        if (to.find(p, std::numeric_limits<float>::infinity(), m)) {
            const double d = double(std::sqrt(m.distance_sq));
            worst = std::max(worst, d);
            if (all) all->push_back(d);
        }
    }
    return worst;
}

Row run_pair(const BenchArgs& a, const std::string& set, const fs::path& src, const fs::path& dst,
             const std::string& kind) {
    const TriMesh ms = read_mesh(src.string()), mt = read_mesh(dst.string());
    const std::string name = set + "/" + src.filename().string() + ":" + dst.filename().string();
    Resampled s = resample(ms, fnv1a(name + "/source"));
    Resampled t = resample(mt, fnv1a(name + "/target"));
    std::vector<Eigen::Vector3d> gt_v, gt_n;
    deform::mesh_vertices(mt, gt_v, gt_n);
    icp::PointCloud full;
    for (const auto& p : gt_v) full.points.push_back(p.cast<float>());
    const double D = icp::bounding_diagonal(full);
    if (kind == "cut30")
        cut(t, 0.3, fnv1a(name + "/cut"));
    else if (kind.rfind("noise", 0) == 0)
        add_noise(t, noise_percent(kind) / 100.0 * D, fnv1a(name + "/noise"));
    else if (kind != "clean")
        throw std::invalid_argument("unknown perturbation '" + kind +
                                    "' (known: clean, cut30, noiseP with P in % of the diagonal)");
    articulate::ArticulateConfig config = a.config;
    config.refine = a.refine != "none";
    articulate::ArticulateResult r = articulate::register_articulated(s.cloud, t.cloud, config);
    if (a.refine == "nonrigid") {
        // The source as a mesh without faces: a Euclidean deformation graph over its points.
        TriMesh sm;
        for (const auto& p : s.cloud.points) sm.add_vertex({p.x(), p.y(), p.z()});
        const deform::NonRigidResult nr =
            articulate::refine_nonrigid(sm, r, deform::make_target(t.cloud), a.nonrigid);
        r.points = nr.vertices;
        r.seconds.total += nr.seconds;
    }
    Row row{set, src.filename().string(), dst.filename().string(), kind};
    std::vector<double> err;
    size_t good = 0;
    for (size_t i = 0; i < r.points.size(); ++i) {
        const double e = (r.points[i] - gt_v[size_t(s.index[i])]).norm();
        err.push_back(e);
        if (e <= 0.05 * D) ++good;
    }
    size_t reachable = 0;  // points that some candidate motion takes within 5 %
    for (size_t i = 0; i < r.points.size(); ++i) {
        const Eigen::Vector3d p = s.cloud.points[i].cast<double>();
        for (const auto& M : r.candidates)
            if ((M * p - gt_v[size_t(s.index[i])]).norm() <= 0.05 * D) {
                ++reachable;
                break;
            }
    }
    row.oracle = 100.0 * double(reachable) / double(r.points.size());
    std::nth_element(err.begin(), err.begin() + long(err.size() / 2), err.end());
    row.median = 100.0 * err[err.size() / 2] / D;
    row.within5 = 100.0 * double(good) / double(r.points.size());
    std::vector<Eigen::Vector3f> moved;
    for (const auto& p : r.points) moved.push_back(p.cast<float>());
    const icp::KdTreeSearch to_full(full);
    icp::PointCloud moved_cloud;
    moved_cloud.points = moved;
    const icp::KdTreeSearch to_moved(moved_cloud);
    std::vector<double> both;
    const double h_forward = hausdorff_one_way(moved, to_full, &both);
    row.from_target = 100.0 * hausdorff_one_way(full.points, to_moved, &both) / D;
    row.hausdorff = std::max(100.0 * h_forward / D, row.from_target);
    std::nth_element(both.begin(), both.begin() + long(0.95 * double(both.size())), both.end());
    row.hausdorff95 = 100.0 * both[size_t(0.95 * double(both.size()))] / D;
    {
        // The resampling's floor: the source's points at their true places.
        std::vector<Eigen::Vector3f> truth;
        for (size_t i = 0; i < s.index.size(); ++i)
            truth.push_back(gt_v[size_t(s.index[i])].cast<float>());
        icp::PointCloud truth_cloud;
        truth_cloud.points = truth;
        const icp::KdTreeSearch to_truth(truth_cloud);
        row.floor =
            100.0 *
            std::max(hausdorff_one_way(truth, to_full), hausdorff_one_way(full.points, to_truth)) /
            D;
    }
    {
        // The source mesh moved: each vertex as its nearest resampled point moves (its part's
        // motion; the displacement under --refine nonrigid).
        TriMesh moved_mesh = ms;
        std::vector<Eigen::Vector3d> sv, sn;
        deform::mesh_vertices(ms, sv, sn);
        const icp::KdTreeSearch to_source(s.cloud);
        for (size_t v = 0; v < sv.size(); ++v) {
            icp::Match m;
            if (!to_source.find(sv[v].cast<float>(), std::numeric_limits<float>::infinity(), m))
                continue;
            const Eigen::Vector3d y =
                a.refine == "nonrigid"
                    ? sv[v] + (r.points[m.index] - s.cloud.points[m.index].cast<double>())
                    : r.transforms[size_t(r.labels[m.index])] * sv[v];
            moved_mesh.set_point(TriMesh::VertexHandle(int(v)), {y.x(), y.y(), y.z()});
        }
        const raycast::MeshScene target_scene(mt), result_scene(moved_mesh);
        double worst = 0;
        for (auto vh : moved_mesh.vertices()) {
            const auto y = moved_mesh.point(vh);
            worst = std::max(worst, double(target_scene.closest_point(
                                        Eigen::Vector3f(float(y[0]), float(y[1]), float(y[2])))));
        }
        for (const auto& y : gt_v)
            worst = std::max(worst, double(result_scene.closest_point(y.cast<float>())));
        row.surface = 100.0 * worst / D;
    }
    row.parts = int(r.transforms.size());
    if (std::getenv("VSCAN_BENCH_PARTS")) {  // per part: size and share within 5 %
        std::vector<int> n(r.transforms.size(), 0), ok(r.transforms.size(), 0);
        for (size_t i = 0; i < r.points.size(); ++i) {
            ++n[size_t(r.labels[i])];
            ok[size_t(r.labels[i])] += (r.points[i] - gt_v[size_t(s.index[i])]).norm() <= 0.05 * D;
        }
        // The wrong points: on the target surface (a symmetric confusion) or off it.
        const icp::KdTreeSearch to_target(t.cloud);
        size_t wrong = 0, on_surface = 0, reach = 0;
        for (size_t i = 0; i < r.points.size(); ++i) {
            if ((r.points[i] - gt_v[size_t(s.index[i])]).norm() <= 0.05 * D) continue;
            ++wrong;
            icp::Match m;
            on_surface += to_target.find(r.points[i].cast<float>(), float(0.02 * D * 0.02 * D), m);
            const Eigen::Vector3d p = s.cloud.points[i].cast<double>();
            for (const auto& M : r.candidates)
                if ((M * p - gt_v[size_t(s.index[i])]).norm() <= 0.05 * D) {
                    ++reach;
                    break;
                }
        }
        std::printf("    wrong %zu: %zu on the target surface (2 %%), %zu reachable\n", wrong,
                    on_surface, reach);
        for (size_t p = 0; p < n.size(); ++p)
            std::printf("    part %zu: %d points, %.1f %% within 5 %%\n", p, n[p],
                        100.0 * ok[p] / std::max(1, n[p]));
    }
    row.seconds = r.seconds.total;
    return row;
}

int run(const BenchArgs& a) {
    std::vector<Row> rows;
    for (const auto& set : a.sets) {
        const fs::path dir = fs::path(a.data) / set;
        if (!fs::is_directory(dir)) {
            std::fprintf(stderr, "articulate-bench: skipping '%s' (not found)\n", dir.c_str());
            continue;
        }
        std::vector<fs::path> frames;
        for (const auto& e : fs::directory_iterator(dir))
            if (e.path().extension() == ".obj") frames.push_back(e.path());
        std::sort(frames.begin(), frames.end());
        std::vector<std::pair<size_t, size_t>> pairs;
        if (a.pairs == "all") {
            for (size_t i = 0; i < frames.size(); ++i)
                for (size_t j = i + 1; j < frames.size(); ++j) pairs.push_back({i, j});
        } else if (a.pairs.rfind("step", 0) == 0 &&
                   a.pairs.find_first_not_of("0123456789", 4) == std::string::npos &&
                   a.pairs.size() > 4 && std::stoul(a.pairs.substr(4)) > 0) {
            const size_t step = size_t(std::stoul(a.pairs.substr(4)));
            for (size_t i = 0; i + step < frames.size(); ++i) pairs.push_back({i, i + step});
        } else {
            throw std::invalid_argument("--pairs '" + a.pairs + "': want all or stepN (N >= 1)");
        }
        if (a.max_pairs > 0 && pairs.size() > size_t(a.max_pairs)) {
            // Spread the kept pairs over the list.
            std::vector<std::pair<size_t, size_t>> kept;
            for (int k = 0; k < a.max_pairs; ++k)
                kept.push_back(pairs[size_t(k) * pairs.size() / size_t(a.max_pairs)]);
            pairs = kept;
        }
        if (!a.only.empty()) {
            std::vector<std::pair<size_t, size_t>> kept;
            for (const auto& [i, j] : pairs) {
                const std::string n =
                    frames[i].filename().string() + ":" + frames[j].filename().string();
                if (std::find(a.only.begin(), a.only.end(), n) != a.only.end())
                    kept.push_back({i, j});
            }
            pairs = kept;
        }
        for (const auto& kind : a.perturbations)
            for (const auto& [i, j] : pairs) {
                Row r;
                try {
                    r = run_pair(a, set, frames[i], frames[j], kind);
                } catch (const std::exception& e) {
                    throw std::runtime_error(set + "/" + frames[i].filename().string() + ":" +
                                             frames[j].filename().string() + " (" + kind +
                                             "): " + e.what());
                }
                std::printf(
                    "%-13s %-14s %-14s %-7s within5 %6.2f%% (oracle %6.2f%%)  median %5.2f%%  "
                    "hausdorff %5.2f%% (95th %4.2f%%, target->result %5.2f%%, floor %4.2f%%)  "
                    "parts %2d  %5.2f s\n",
                    set.c_str(), r.source.c_str(), r.target.c_str(), kind.c_str(), r.within5,
                    r.oracle, r.median, r.hausdorff, r.hausdorff95, r.from_target, r.floor, r.parts,
                    r.seconds);
                std::fflush(stdout);
                rows.push_back(r);
            }
    }
    if (rows.empty()) {
        std::fprintf(stderr, "articulate-bench: no data under '%s'\n", a.data.c_str());
        return 1;
    }
    // Summary per set and perturbation.
    std::map<std::pair<std::string, std::string>, std::vector<const Row*>> groups;
    for (const auto& r : rows) groups[{r.set, r.perturbation}].push_back(&r);
    std::ostringstream md;
    md << "| set | perturbation | pairs | registered (>= 90 % within 5 %) | mean within 5 % | "
          "median error | Hausdorff mean / max | its 95th pct. mean | resampling floor mean | "
          "surfaces mean / max | parts | seconds mean / max |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& [key, g] : groups) {
        int ok = 0;
        double w = 0, med = 0, h = 0, hmax = 0, s = 0, smax = 0, parts = 0;
        double h95 = 0, fl = 0, su = 0, sumax = 0;
        for (const Row* r : g) {
            h95 += r->hausdorff95, fl += r->floor, su += r->surface;
            sumax = std::max(sumax, r->surface);
            ok += r->within5 >= 90.0;
            w += r->within5, med += r->median, h += r->hausdorff, s += r->seconds;
            parts += r->parts;
            hmax = std::max(hmax, r->hausdorff), smax = std::max(smax, r->seconds);
        }
        const double n = double(g.size());
        char line[400];
        std::snprintf(
            line, sizeof line,
            "| %s | %s | %zu | %d | %.1f %% | %.2f %% | %.2f / %.2f %% | %.2f %% | %.2f %% "
            "| %.2f / %.2f %% | %.1f | %.2f / %.2f |\n",
            key.first.c_str(), key.second.c_str(), g.size(), ok, w / n, med / n, h / n, hmax,
            h95 / n, fl / n, su / n, sumax, parts / n, s / n, smax);
        md << line;
    }
    std::printf("\n%s", md.str().c_str());
    if (!a.markdown.empty()) write_file_atomically(a.markdown, md.str());
    if (!a.json.empty()) {
        nlohmann::json j = nlohmann::json::array();
        for (const auto& r : rows)
            j.push_back({{"set", r.set},
                         {"source", r.source},
                         {"target", r.target},
                         {"perturbation", r.perturbation},
                         {"within5_percent", r.within5},
                         {"median_percent", r.median},
                         {"hausdorff_percent", r.hausdorff},
                         {"hausdorff95_percent", r.hausdorff95},
                         {"hausdorff_target_to_result_percent", r.from_target},
                         {"hausdorff_floor_percent", r.floor},
                         {"hausdorff_surfaces_percent", r.surface},
                         {"parts", r.parts},
                         {"seconds", r.seconds}});
        write_file_atomically(a.json, j.dump(2) + "\n");
    }
    return 0;
}

}  // namespace

Command add_articulate_bench_command(CLI::App& app) {
    auto a = std::make_shared<BenchArgs>();
    auto* c = app.add_subcommand(
        "articulate-bench",
        "Articulated registration over pairs of frames of horse_gallop and vlasic_crane, each "
        "shape resampled independently: share within 5 % of the diagonal, median error, "
        "Hausdorff distance, parts, seconds");
    c->footer(
        "Example:\n  vscan articulate-bench --data ../shared/data --pairs step3 --perturb "
        "clean,cut30,noise0.5\n");
    c->add_option("--data", a->data, "Folder holding horse_gallop/ and vlasic_crane/")
        ->capture_default_str();
    c->add_option("--set", a->sets, "Sequences to use")->delimiter(',')->capture_default_str();
    c->add_option("--perturb", a->perturbations,
                  "clean, cut30 (30 % of the target cut away), noiseP (Gaussian, P % of the "
                  "diagonal)")
        ->delimiter(',')
        ->capture_default_str();
    c->add_option("--pairs", a->pairs, "all, or stepN (each frame with the N-th next)")
        ->capture_default_str();
    c->add_option("--max-pairs", a->max_pairs, "At most this many pairs per set, spread (0: all)");
    c->add_option("--only", a->only,
                  "Only these pairs, SOURCE:TARGET by file name (e.g. 0010.obj:0019.obj)")
        ->delimiter(',');
    c->add_option("--json", a->json, "Write the per-pair rows as JSON");
    c->add_option("--markdown", a->markdown, "Write the summary table (Markdown)");
    c->add_option("--refine", a->refine, "rigid, nonrigid or none, as in vscan articulate")
        ->capture_default_str()
        ->check(CLI::IsMember({"rigid", "nonrigid", "none"}));
    add_articulate_options(c, a->config);
    add_nonrigid_refine_options(c, a->nonrigid);
    return {c, [a] { return run(*a); }};
}

}  // namespace vscan::cli
