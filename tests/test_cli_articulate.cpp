// `vscan articulate` end to end: a hinged pair of boxes registered from PLY point clouds into
// the moved shape, per-vertex labels, per-part transforms and a JSON report; and bad input (a
// missing file, a garbage file, too few points) refused with a message naming the file,
// leaving no output behind.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "articulate_shapes.hpp"
#include "io/mesh_io.hpp"
#include "run_command.hpp"
#include "temp_dir.hpp"

namespace vscan {
namespace {

namespace fs = std::filesystem;
using test_util::hinged_boxes;
using test_util::hinged_placement;
using test_util::TempDir;

const std::string kVscan = VSCAN_BINARY_DIR "/tools/vscan";

/// Runs a command; its exit code, and stdout and stderr together in `out`.
int run(const std::string& cmd, std::string* out = nullptr) {
    return test_util::run_command(cmd + " 2>&1", out);
}

/// The 4x4 matrices of a --transforms file: every non-comment line is a row of four numbers.
std::vector<Eigen::Matrix4d> read_transforms(const std::string& path) {
    std::ifstream in(path);
    std::vector<Eigen::Matrix4d> out;
    int row = 0;
    for (std::string line; std::getline(in, line);) {
        if (line.empty() || line[0] == '#') continue;
        std::istringstream s(line);
        if (row == 0) out.emplace_back(Eigen::Matrix4d::Zero());
        for (int c = 0; c < 4; ++c) s >> out.back()(row, c);
        EXPECT_FALSE(s.fail()) << path << ": " << line;
        row = (row + 1) % 4;
    }
    EXPECT_EQ(row, 0) << path << ": a matrix cut short";
    return out;
}

double rotation_deg(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
    return Eigen::AngleAxisd(A.transpose() * B).angle() * 180.0 / M_PI;
}

TEST(CliArticulate, RegistersHingedBoxesAndWritesEveryOutput) {
    TempDir dir("cli_articulate_pair");
    const auto source = hinged_boxes(0.0, 1);
    const auto target = hinged_boxes(40.0, 2, 3000, hinged_placement());
    write_mesh(dir.file("source.ply"), source.mesh);
    write_mesh(dir.file("target.ply"), target.mesh);
    std::string out;
    ASSERT_EQ(run(kVscan + " articulate " + dir.file("source.ply") + " " + dir.file("target.ply") +
                      " -o " + dir.file("out.ply") + " --labels " + dir.file("labels.txt") +
                      " --transforms " + dir.file("parts.txt") + " --json -q",
                  &out),
              0)
        << out;
    const nlohmann::json j = nlohmann::json::parse(out);
    ASSERT_TRUE(j["parts"].is_array()) << out;
    ASSERT_EQ(j["parts"].size(), 2u) << out;
    EXPECT_EQ(j["source_vertices"].get<size_t>(), source.mesh.n_vertices());
    EXPECT_EQ(j["target_vertices"].get<size_t>(), target.mesh.n_vertices());
    size_t sizes = 0;
    for (const auto& p : j["parts"]) sizes += p["source_vertices"].get<size_t>();
    EXPECT_EQ(sizes, source.mesh.n_vertices());
    // One part index per source vertex, in [0, 2), each box mostly on one part.
    std::ifstream labels(dir.file("labels.txt"));
    std::vector<int> label;
    for (int l; labels >> l;) label.push_back(l);
    EXPECT_TRUE(labels.eof()) << "labels.txt: not only integers";
    ASSERT_EQ(label.size(), source.mesh.n_vertices());
    int on[2][2] = {{0, 0}, {0, 0}};  // [box][part]
    for (size_t i = 0; i < label.size(); ++i) {
        ASSERT_TRUE(label[i] == 0 || label[i] == 1) << "vertex " << i << ": " << label[i];
        ++on[source.part[i]][label[i]];
    }
    const int part_of[2] = {on[0][1] > on[0][0] ? 1 : 0, on[1][1] > on[1][0] ? 1 : 0};
    EXPECT_NE(part_of[0], part_of[1]) << "both boxes on one part";
    // Two 4x4 rigid transforms, the boxes' motions (to a degree; the library tests hold the
    // precise figures).
    const std::vector<Eigen::Matrix4d> T = read_transforms(dir.file("parts.txt"));
    ASSERT_EQ(T.size(), 2u);
    for (int b = 0; b < 2; ++b) {
        const Eigen::Matrix4d& M = T[size_t(part_of[b])];
        EXPECT_LT((M.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm(), 1e-12);
        EXPECT_LT((M.topLeftCorner<3, 3>().transpose() * M.topLeftCorner<3, 3>() -
                   Eigen::Matrix3d::Identity())
                      .norm(),
                  1e-6);
        EXPECT_LT(rotation_deg(M.topLeftCorner<3, 3>(), target.motion[b].linear()), 2.0)
            << "box " << b;
    }
    // The moved source: as many vertices, each box's points where its motion takes them.
    const TriMesh moved = read_mesh(dir.file("out.ply"));
    ASSERT_EQ(moved.n_vertices(), source.mesh.n_vertices());
    size_t close = 0;
    for (auto v : moved.vertices()) {
        const auto& p = source.mesh.point(v);
        const auto& q = moved.point(v);
        const Eigen::Vector3d truth =
            target.motion[source.part[size_t(v.idx())]] * Eigen::Vector3d(p[0], p[1], p[2]);
        close += (truth - Eigen::Vector3d(q[0], q[1], q[2])).norm() < 0.01;
    }
    // 98.7% measured: the rest is the rim at the hinge that moves with the other part.
    EXPECT_GT(double(close), 0.95 * double(moved.n_vertices()));
}

/// A bad input: non-zero exit, a message naming `named`, and none of the outputs written.
void expect_refused(const TempDir& dir, const std::string& source, const std::string& target,
                    const std::string& named) {
    std::string out;
    EXPECT_NE(run(kVscan + " articulate " + source + " " + target + " -o " + dir.file("out.ply") +
                      " --labels " + dir.file("labels.txt") + " --transforms " +
                      dir.file("parts.txt") + " -q",
                  &out),
              0)
        << out;
    EXPECT_NE(out.find(named), std::string::npos) << out;
    EXPECT_EQ(out.find("terminate"), std::string::npos) << out;  // an error, not a crash
    for (const char* f : {"out.ply", "labels.txt", "parts.txt"})
        EXPECT_FALSE(fs::exists(dir.file(f))) << f << " left behind";
}

TEST(CliArticulate, BadInputIsRefusedNamingTheFile) {
    TempDir dir("cli_articulate_bad");
    write_mesh(dir.file("good.ply"), hinged_boxes(0.0, 1, 500).mesh);
    {
        SCOPED_TRACE("missing");
        expect_refused(dir, dir.file("missing.ply"), dir.file("good.ply"), "missing.ply");
        expect_refused(dir, dir.file("good.ply"), dir.file("missing.ply"), "missing.ply");
    }
    {
        SCOPED_TRACE("garbage");
        std::ofstream(dir.file("garbage.ply")) << "ply\nthis is not a mesh\n\x01\x02\x03";
        expect_refused(dir, dir.file("garbage.ply"), dir.file("good.ply"), "garbage.ply");
        std::ofstream(dir.file("noise.obj")) << "\x7f\x45\x4c\x46 binary nonsense\n";
        expect_refused(dir, dir.file("good.ply"), dir.file("noise.obj"), "noise.obj");
    }
    {
        SCOPED_TRACE("too few points");
        TriMesh few;
        for (int i = 0; i < 12; ++i) {
            const auto v = few.add_vertex({float(i) * 0.1f, float(i % 3) * 0.1f, 0.0f});
            few.set_normal(v, {0.0f, 0.0f, 1.0f});
        }
        write_mesh(dir.file("few.ply"), few);
        expect_refused(dir, dir.file("few.ply"), dir.file("good.ply"), "few.ply");
        expect_refused(dir, dir.file("good.ply"), dir.file("few.ply"), "few.ply");
    }
    EXPECT_EQ(dir.entries(), 4u);  // good, garbage, noise, few: nothing else written
}

}  // namespace
}  // namespace vscan
