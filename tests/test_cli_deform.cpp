// `vscan deform` end to end: a bent tube registered from files (mesh and depth-image targets),
// a short sequence tracked into frames, an animation and a report, and bad input refused with
// a message naming the file, leaving no output behind.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "deform_shapes.hpp"
#include "io/image_io.hpp"
#include "io/mesh_io.hpp"
#include "raycast/mesh_raycast.hpp"
#include "run_command.hpp"
#include "temp_dir.hpp"

namespace vscan {
namespace {

namespace fs = std::filesystem;
using test_util::TempDir;
using test_util::tube;

const std::string kVscan = VSCAN_BINARY_DIR "/tools/vscan";

/// Runs a command; its exit code, and stdout and stderr together in `out`.
int run(const std::string& cmd, std::string* out = nullptr) {
    return test_util::run_command(cmd + " 2>&1", out);
}

/// Per-vertex RMSE of `result` against `truth` as a fraction of truth's bounding-box diagonal.
double rmse_fraction(const TriMesh& result, const TriMesh& truth) {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
    double sq = 0;
    for (auto v : truth.vertices()) {
        const auto& p = truth.point(v);
        const auto& q = result.point(v);
        lo = lo.cwiseMin(Eigen::Vector3d(p[0], p[1], p[2]));
        hi = hi.cwiseMax(Eigen::Vector3d(p[0], p[1], p[2]));
        sq += (Eigen::Vector3d(p[0], p[1], p[2]) - Eigen::Vector3d(q[0], q[1], q[2])).squaredNorm();
    }
    return std::sqrt(sq / double(truth.n_vertices())) / (hi - lo).norm();
}

void write_landmarks(const std::string& path, const TriMesh& mesh) {
    std::ofstream out(path);
    out << "# source_vertex target_vertex\n";
    for (int v : {0, 12, int(mesh.n_vertices()) - 1, int(mesh.n_vertices()) - 13})
        out << v << ' ' << v << '\n';
}

TEST(CliDeform, RegistersABentTubeAndWritesEveryOutput) {
    TempDir dir("cli_deform_pair");
    const TriMesh source = tube(0.0), truth = tube(0.5);
    write_mesh(dir.file("source.ply"), source);
    write_mesh(dir.file("target.ply"), truth);
    write_landmarks(dir.file("lm.txt"), source);
    std::string out;
    ASSERT_EQ(
        run(kVscan + " deform " + dir.file("source.ply") + " " + dir.file("target.ply") + " -o " +
                dir.file("out.ply") + " --landmarks " + dir.file("lm.txt") + " --correspondences " +
                dir.file("c.csv") + " --graph " + dir.file("graph.obj") + " --json -q",
            &out),
        0)
        << out;
    const nlohmann::json j = nlohmann::json::parse(out);
    ASSERT_TRUE(j["stages"].is_array());
    EXPECT_GE(j["stages"].size(), 1u);
    EXPECT_EQ(j["landmarks"], 4);
    EXPECT_GT(j["stages"].back()["inlier_ratio"].get<double>(), 0.95);
    const TriMesh result = read_mesh(dir.file("out.ply"));
    ASSERT_EQ(result.n_vertices(), source.n_vertices());
    ASSERT_EQ(result.n_faces(), source.n_faces());
    EXPECT_LT(rmse_fraction(result, truth), 0.01);
    // One correspondence line per source vertex after the header.
    std::ifstream c(dir.file("c.csv"));
    size_t lines = 0;
    for (std::string l; std::getline(c, l);) ++lines;
    EXPECT_EQ(lines, source.n_vertices() + 1);
    std::ifstream g(dir.file("graph.obj"));
    size_t nodes = 0, edges = 0;
    for (std::string l; std::getline(g, l);) {
        nodes += l.rfind("v ", 0) == 0;
        edges += l.rfind("l ", 0) == 0;
    }
    EXPECT_EQ(nodes, j["nodes"].get<size_t>());
    EXPECT_EQ(edges, j["edges"].get<size_t>());
}

TEST(CliDeform, RegistersToADepthImage) {
    TempDir dir("cli_deform_depth");
    // The bent tube seen by a camera 3 units in front of it, written as 16-bit depth (mm).
    const TriMesh source = tube(0.0), truth = tube(0.2);
    Intrinsics K;
    K.width = 320;
    K.height = 240;
    K.fx = K.fy = 300;
    K.cx = 159.5;
    K.cy = 119.5;
    const raycast::MeshScene scene(truth);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(0.0, 0.1, -3.0);
    const auto render = scene.render(K, T);
    write_png16(dir.file("depth.png"), depth_to_raw(render.depth, 1000.0));
    // The source in the camera frame, as the user would place a template.
    TriMesh placed = source;
    for (auto v : placed.vertices())
        placed.set_point(v, placed.point(v) - TriMesh::Point(0, 0.1f, -3.0f));
    write_mesh(dir.file("source.ply"), placed);
    std::string out;
    EXPECT_NE(run(kVscan + " deform " + dir.file("source.ply") + " " + dir.file("depth.png") +
                      " -o " + dir.file("out.ply"),
                  &out),
              0);
    EXPECT_NE(out.find("depth.png"), std::string::npos) << out;
    EXPECT_NE(out.find("--intrinsics"), std::string::npos) << out;
    EXPECT_FALSE(fs::exists(dir.file("out.ply")));
    ASSERT_EQ(run(kVscan + " deform " + dir.file("source.ply") + " " + dir.file("depth.png") +
                      " --intrinsics 300,300,159.5,119.5,320,240 --depth-scale 1000 -q -o " +
                      dir.file("out.ply"),
                  &out),
              0)
        << out;
    // The visible half lands on the rendered surface. (Along the tube's axis a depth view cannot
    // tell where a vertex belongs, so this is the distance to the surface, not to its own point.)
    const TriMesh result = read_mesh(dir.file("out.ply"));
    double sq = 0, sq_start = 0;
    size_t n = 0;
    for (auto v : result.vertices()) {
        if (truth.point(v)[2] > 0.0f) continue;  // the far half of the tube is not seen
        const auto& q = result.point(v);
        const auto& p0 = placed.point(v);
        const double d = scene.closest_point((T * Eigen::Vector3d(q[0], q[1], q[2])).cast<float>());
        const double d0 =
            scene.closest_point((T * Eigen::Vector3d(p0[0], p0[1], p0[2])).cast<float>());
        sq += d * d;
        sq_start += d0 * d0;
        ++n;
    }
    ASSERT_GT(n, 100u);
    const double rms = std::sqrt(sq / double(n)), rms_start = std::sqrt(sq_start / double(n));
    EXPECT_LT(rms, 0.01 * 2.2) << "visible half, distance to the surface (diagonal ~2.2)";
    EXPECT_LT(rms, 0.2 * rms_start) << "from " << rms_start;
}

TEST(CliDeform, TracksASequenceIntoFramesAnAnimationAndAReport) {
    TempDir dir("cli_deform_sequence");
    fs::create_directories(dir.path / "seq");
    for (int k = 0; k < 3; ++k)
        write_mesh((dir.path / "seq" / ("frame_" + std::to_string(k) + ".ply")).string(),
                   tube(0.1 * k));
    write_mesh(dir.file("template.ply"), tube(0.0));
    std::string out;
    ASSERT_EQ(run(kVscan + " deform " + dir.file("template.ply") + " --sequence " +
                      (dir.path / "seq").string() + " -o " + dir.file("out") + " -q",
                  &out),
              0)
        << out;
    for (int k = 0; k < 3; ++k) {
        const TriMesh frame = read_mesh(
            (dir.path / "out" / "frames" / ("frame_" + std::to_string(k) + ".ply")).string());
        EXPECT_LT(rmse_fraction(frame, tube(0.1 * k)), 0.01) << k;
    }
    EXPECT_TRUE(fs::exists(dir.path / "out" / "animation.glb"));
    std::ifstream r((dir.path / "out" / "report.json").string());
    const nlohmann::json report = nlohmann::json::parse(r);
    EXPECT_EQ(report["frames"], 3);
    EXPECT_EQ(report["tracked"], 3);
    EXPECT_EQ(report["per_frame"].size(), 3u);
    // The default start is the articulated one, guarded: each frame says which start it kept
    // and both starts' data fits.
    EXPECT_EQ(report["init"], "articulated");
    for (const auto& f : report["per_frame"]) {
        ASSERT_TRUE(f.contains("start")) << f.dump();
        EXPECT_TRUE(f["start"] == "articulated" || f["start"] == "previous") << f.dump();
        EXPECT_TRUE(f["fit_previous"].is_number()) << f.dump();
    }
    // --init previous: the tracker as before, one start a frame.
    ASSERT_EQ(
        run(kVscan + " deform " + dir.file("template.ply") + " --sequence " +
                (dir.path / "seq").string() + " -o " + dir.file("prev") + " -q --init previous",
            &out),
        0)
        << out;
    std::ifstream rp((dir.path / "prev" / "report.json").string());
    const nlohmann::json previous = nlohmann::json::parse(rp);
    EXPECT_EQ(previous["init"], "previous");
    for (const auto& f : previous["per_frame"]) {
        EXPECT_EQ(f["start"], "previous");
        EXPECT_TRUE(f["fit_articulated"].is_null());
    }
    // A start that does not exist is refused, naming it, with nothing written.
    EXPECT_NE(run(kVscan + " deform " + dir.file("template.ply") + " --sequence " +
                      (dir.path / "seq").string() + " -o " + dir.file("bad") + " --init skeleton",
                  &out),
              0);
    EXPECT_NE(out.find("skeleton"), std::string::npos) << out;
    EXPECT_FALSE(fs::exists(dir.path / "bad"));
}

TEST(CliDeform, BadInputNamesTheFileAndWritesNothing) {
    TempDir dir("cli_deform_bad");
    const TriMesh source = tube(0.0, 10, 8);
    write_mesh(dir.file("source.ply"), source);
    write_mesh(dir.file("target.ply"), tube(0.1, 10, 8));
    {
        std::ofstream empty(dir.file("empty.obj"));
        empty << "# no vertices\n";
    }
    {
        std::ofstream lm(dir.file("lm.txt"));
        lm << "0 0\n5 5\n" << source.n_vertices() << " 3\n";
    }
    {
        std::ofstream lm(dir.file("garbage.txt"));
        lm << "0 zero\n";
    }
    TriMesh far = tube(0.0, 10, 8);
    for (auto v : far.vertices()) far.set_point(v, far.point(v) + TriMesh::Point(40, 0, 0));
    write_mesh(dir.file("far.ply"), far);
    struct Case {
        std::string args, expect;
    };
    const std::string src = dir.file("source.ply"), tgt = dir.file("target.ply");
    for (const Case& c : std::vector<Case>{
             {dir.file("empty.obj") + " " + tgt, "empty.obj"},
             {src + " " + dir.file("missing.ply"), "missing.ply"},
             {src + " " + tgt + " --landmarks " + dir.file("lm.txt"), "lm.txt:3"},
             {src + " " + tgt + " --landmarks " + dir.file("garbage.txt"), "garbage.txt:1"},
             {src + " " + dir.file("far.ply"), "do not overlap"},
             {src, "TARGET or --sequence"},
         }) {
        std::string out;
        EXPECT_NE(run(kVscan + " deform " + c.args + " -o " + dir.file("out.ply"), &out), 0)
            << c.args;
        EXPECT_NE(out.find(c.expect), std::string::npos) << c.args << "\n" << out;
        EXPECT_FALSE(fs::exists(dir.file("out.ply"))) << c.args;
    }
}

}  // namespace
}  // namespace vscan
