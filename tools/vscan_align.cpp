// vscan align: rigid registration of two meshes or point clouds (robust coarse-to-fine ICP).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "icp/kabsch.hpp"
#include "icp/registration.hpp"
#include "io/file_util.hpp"
#include "io/mesh_io.hpp"
#include "tools/commands.hpp"

namespace vscan::cli {
namespace {

struct AlignArgs {
    std::string source, target, output, output_transform, init;
    std::string method = "plane", kernel = "tukey", solver = "gn", schedule;
    float p = 0.5f, trim = 0.7f;
    int max_iterations = 0;
    bool json = false;
};

/// Vertices (and their normals, where the file has unit ones) of a mesh file as a point cloud.
icp::PointCloud read_cloud(const std::string& path, TriMesh* mesh_out = nullptr) {
    TriMesh mesh = read_mesh(path);
    if (mesh.n_vertices() == 0) throw std::runtime_error("'" + path + "' has no vertices");
    icp::PointCloud cloud;
    cloud.points.reserve(mesh.n_vertices());
    for (auto v : mesh.vertices()) {
        const auto& p = mesh.point(v);
        if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
            throw std::runtime_error("'" + path + "': vertex " + std::to_string(v.idx()) +
                                     " is not finite");
        cloud.points.emplace_back(p[0], p[1], p[2]);
        if (mesh.has_vertex_normals()) {
            const auto& n = mesh.normal(v);
            cloud.normals.emplace_back(n[0], n[1], n[2]);
        }
    }
    if (!icp::normals_usable(cloud)) cloud.normals.clear();  // estimated by align where needed
    if (mesh_out) *mesh_out = std::move(mesh);
    return cloud;
}

/// Sixteen numbers, row-major (four lines of four); the last row must be 0 0 0 1.
Eigen::Isometry3d read_transform(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot read transform '" + path + "'");
    Eigen::Matrix4d M;
    for (int i = 0; i < 16; ++i)
        if (!(in >> M(i / 4, i % 4)))
            throw std::runtime_error("'" + path + "': expected 16 numbers (a 4x4 matrix), got " +
                                     std::to_string(i));
    if (!M.allFinite() || (M.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-6)
        throw std::runtime_error("'" + path + "': last row must be 0 0 0 1");
    const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
    if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-4 || R.determinant() < 0)
        throw std::runtime_error("'" + path + "': the 3x3 block is not a rotation");
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = icp::closest_rotation(R);  // re-orthonormalised: files carry 6-9 digits
    T.translation() = M.topRightCorner<3, 1>();
    return T;
}

/// "voxel:gate:kernel:iterations,..." (fractions of the target's bounding-box diagonal).
std::vector<icp::AlignLevel> parse_schedule(const std::string& text) {
    std::vector<icp::AlignLevel> levels;
    std::stringstream list(text);
    std::string item;
    while (std::getline(list, item, ',')) {
        icp::AlignLevel l;
        char c1 = 0, c2 = 0, c3 = 0;
        std::stringstream in(item);
        if (!(in >> l.voxel >> c1 >> l.max_distance >> c2 >> l.kernel_scale >> c3 >>
              l.iterations) ||
            c1 != ':' || c2 != ':' || c3 != ':' || l.voxel < 0 || !(l.max_distance > 0) ||
            !(l.kernel_scale > 0) || l.iterations < 0)
            throw std::invalid_argument("--schedule: bad level '" + item +
                                        "' (want voxel:gate:kernel:iterations)");
        levels.push_back(l);
    }
    if (levels.empty()) throw std::invalid_argument("--schedule: no levels");
    return levels;
}

std::string format_transform(const Eigen::Isometry3d& T) {
    std::string s;
    char line[160];
    for (int i = 0; i < 4; ++i) {
        std::snprintf(line, sizeof line, "%.9g %.9g %.9g %.9g\n", T.matrix()(i, 0),
                      T.matrix()(i, 1), T.matrix()(i, 2), T.matrix()(i, 3));
        s += line;
    }
    return s;
}

int run_align(const AlignArgs& a) {
    static const std::map<std::string, icp::KernelType> kernels = {
        {"l2", icp::KernelType::L2},
        {"huber", icp::KernelType::Huber},
        {"tukey", icp::KernelType::Tukey},
        {"cauchy", icp::KernelType::Cauchy},
        {"geman-mcclure", icp::KernelType::GemanMcClure},
        {"trimmed", icp::KernelType::Trimmed},
        {"lp", icp::KernelType::SparseLp}};
    TriMesh source_mesh;
    const icp::PointCloud source = read_cloud(a.source, &source_mesh);
    const icp::PointCloud target = read_cloud(a.target);
    const Eigen::Isometry3d T0 =
        a.init.empty() ? Eigen::Isometry3d::Identity() : read_transform(a.init);
    if (!(a.p > 0 && a.p <= 1)) throw std::invalid_argument("--p must be in (0, 1]");
    icp::AlignConfig config;
    if (!a.schedule.empty()) config.levels = parse_schedule(a.schedule);
    config.method = a.method == "point"   ? icp::Method::PointToPoint
                    : a.method == "plane" ? icp::Method::PointToPlane
                                          : icp::Method::Sparse;
    config.kernel = kernels.at(a.kernel);
    config.p = a.p;
    config.trim_fraction = a.trim;
    config.max_iterations = a.max_iterations;
    config.solver =
        a.solver == "lm" ? icp::SolverType::LevenbergMarquardt : icp::SolverType::GaussNewton;

    const auto t0 = std::chrono::steady_clock::now();
    const icp::Result r = icp::align(source, target, T0, config);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    if (!a.output_transform.empty())
        write_file_atomically(a.output_transform, format_transform(r.transform));
    if (!a.output.empty()) {
        const Eigen::Isometry3f T = r.transform.cast<float>();
        for (auto v : source_mesh.vertices()) {
            const auto& p = source_mesh.point(v);
            const Eigen::Vector3f q = T * Eigen::Vector3f(p[0], p[1], p[2]);
            source_mesh.set_point(v, {q.x(), q.y(), q.z()});
            if (source_mesh.has_vertex_normals()) {
                const auto& n = source_mesh.normal(v);
                const Eigen::Vector3f m = T.linear() * Eigen::Vector3f(n[0], n[1], n[2]);
                source_mesh.set_normal(v, {m.x(), m.y(), m.z()});
            }
        }
        write_mesh(a.output, source_mesh);
    }
    if (a.json) {
        nlohmann::json j;
        nlohmann::json rows = nlohmann::json::array();
        for (int i = 0; i < 4; ++i)
            rows.push_back({r.transform.matrix()(i, 0), r.transform.matrix()(i, 1),
                            r.transform.matrix()(i, 2), r.transform.matrix()(i, 3)});
        j["transform"] = rows;
        j["rmse"] = r.rmse;
        j["inliers"] = r.inliers;
        j["inlier_ratio"] = r.inlier_ratio;
        j["iterations"] = r.iterations;
        j["converged"] = r.converged;
        j["min_eigenvalue"] = r.min_eigenvalue;
        j["condition"] =
            std::isfinite(r.condition) ? nlohmann::json(r.condition) : nlohmann::json();
        j["seconds"] = seconds;
        j["source_points"] = source.size();
        j["target_points"] = target.size();
        std::printf("%s\n", j.dump(2).c_str());
    } else {
        std::printf("transform (source -> target):\n%s", format_transform(r.transform).c_str());
        std::printf("rmse          %.6g\n", r.rmse);
        std::printf("inlier ratio  %.4f (%zu of %zu source points)\n", r.inlier_ratio, r.inliers,
                    source.size());
        std::printf("iterations    %d (%s)\n", r.iterations,
                    r.converged ? "converged" : "not converged");
        std::printf("time          %.3f s\n", seconds);
    }
    return 0;
}

}  // namespace

Command add_align_command(CLI::App& app) {
    auto a = std::make_shared<AlignArgs>();
    auto* c = app.add_subcommand("align",
                                 "Rigidly align SOURCE to TARGET (meshes or point clouds: PLY, "
                                 "OBJ, OFF); prints the 4x4 transform taking SOURCE into TARGET");
    c->footer(
        "Robust coarse-to-fine ICP (4 voxel levels, shrinking gates, Tukey kernel by default);\n"
        "normals are estimated (PCA, 12 neighbours) where the files have none.\nExamples:\n"
        "  vscan align scan.ply model.ply -o aligned.ply --output-transform T.txt\n"
        "  vscan align scan.ply model.obj --method sparse --p 0.4 --json\n"
        "  vscan align scan.off model.ply --kernel trimmed --trim 0.6 --init T0.txt");
    c->add_option("SOURCE", a->source, "Shape to move (.ply, .obj, .off)")->required();
    c->add_option("TARGET", a->target, "Shape to align to")->required();
    c->add_option("-o,--output", a->output, "Write SOURCE moved into TARGET's frame");
    c->add_option("--output-transform", a->output_transform,
                  "Write the transform: four lines of four numbers");
    c->add_option("--method", a->method,
                  "point: point-to-point, plane: point-to-plane, sparse: Sparse ICP (ADMM, lp)")
        ->check(CLI::IsMember({"point", "plane", "sparse"}))
        ->capture_default_str();
    c->add_option("--p", a->p, "Exponent of sparse / lp (0 < p <= 1)")->capture_default_str();
    c->add_option("--kernel", a->kernel, "Robust kernel (point / plane)")
        ->check(CLI::IsMember({"l2", "huber", "tukey", "cauchy", "geman-mcclure", "trimmed", "lp"}))
        ->capture_default_str();
    c->add_option("--trim", a->trim, "Fraction kept by --kernel trimmed")->capture_default_str();
    c->add_option("--solver", a->solver, "gn: Gauss-Newton, lm: Levenberg-Marquardt")
        ->check(CLI::IsMember({"gn", "lm"}))
        ->capture_default_str();
    c->add_option("--init", a->init, "Initial transform (four lines of four numbers)");
    c->add_option("--max-iterations", a->max_iterations,
                  "Iterations per level (0: the schedule's 30/30/20/15)")
        ->capture_default_str();
    c->add_option("--schedule", a->schedule,
                  "Coarse-to-fine levels 'voxel:gate:kernel:iterations,...', lengths as "
                  "fractions of TARGET's bounding-box diagonal (default "
                  "0.06:0.3:0.1:30,0.02:0.06:0.03:30,0.008:0.02:0.01:20,0.003:0.008:0.004:15)");
    c->add_flag("--json", a->json, "Print JSON (transform, rmse, inlier_ratio, iterations, ...)");
    return {c, [a] { return run_align(*a); }};
}

}  // namespace vscan::cli
