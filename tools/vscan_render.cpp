// vscan render: a picture of any mesh (Embree raycast), from a given or automatic viewpoint.
#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>

#include "datasets/synth.hpp"
#include "io/mesh_io.hpp"
#include "io/trajectory.hpp"
#include "raycast/mesh_raycast.hpp"
#include "tools/commands.hpp"

namespace vscan::cli {
namespace {

Eigen::Isometry3d parse_pose(const std::string& text) {
    std::istringstream in(text);
    double t[3], q[4];
    if (!(in >> t[0] >> t[1] >> t[2] >> q[0] >> q[1] >> q[2] >> q[3]))
        throw std::invalid_argument("--pose '" + text + "': expected \"tx ty tz qx qy qz qw\"");
    std::string rest;
    if (in >> rest) throw std::invalid_argument("--pose '" + text + "': trailing '" + rest + "'");
    return pose_from_tum(t, q);
}

Eigen::Vector3f parse_up(const std::string& s) {
    const std::string axes = "xyz";
    const bool negative = !s.empty() && s[0] == '-';
    const std::string name = (negative || (!s.empty() && s[0] == '+')) ? s.substr(1) : s;
    const auto k = axes.find(name);
    if (name.size() != 1 || k == std::string::npos)
        throw std::invalid_argument("--up '" + s + "': expected x, y, z, -x, -y or -z");
    Eigen::Vector3f up = Eigen::Vector3f::Zero();
    up[int(k)] = negative ? -1.0f : 1.0f;
    return up;
}

// Depth as a grey ramp (near bright), missed pixels black.
ColorImage depth_picture(const raycast::MeshRender& r) {
    float lo = INFINITY, hi = 0;
    for (const float z : r.depth.data)
        if (z > 0) lo = std::min(lo, z), hi = std::max(hi, z);
    ColorImage out(r.depth.width, r.depth.height, Rgb8(0, 0, 0));
    for (size_t i = 0; i < out.size(); ++i) {
        const float z = r.depth.data[i];
        if (!(z > 0)) continue;
        const float t = hi > lo ? (z - lo) / (hi - lo) : 0.0f;
        const auto g = uint8_t(std::lround(255.0f - 200.0f * t));
        out.data[i] = Rgb8(g, g, g);
    }
    return out;
}

// Camera-frame normals as colours ((n + 1) / 2), missed pixels black.
ColorImage normal_picture(const raycast::MeshRender& r) {
    ColorImage out(r.depth.width, r.depth.height, Rgb8(0, 0, 0));
    for (size_t i = 0; i < out.size(); ++i) {
        const Eigen::Vector3f& n = r.normals.data[i];
        if (!valid(n)) continue;
        const Eigen::Vector3f c = 127.5f * (n + Eigen::Vector3f::Ones());
        out.data[i] = c.cwiseMax(0.0f).cwiseMin(255.0f).cast<uint8_t>();
    }
    return out;
}

}  // namespace

Command add_render_command(CLI::App& app) {
    struct Args {
        std::string mesh, output = "view.png", pose, up = "-y", mode = "shaded";
        int width = 640, height = 480;
        double fx = 0, fy = 0, cx = NAN, cy = NAN;
        bool cull = false, no_cull = false;
    };
    auto a = std::make_shared<Args>();
    auto* c = app.add_subcommand("render", "Render a picture of a mesh (PLY, OBJ, OFF, GLB)");
    c->description(
        "Raycasts the mesh with Embree and writes a PNG: Lambert + ambient shading of the\n"
        "vertex colours (light grey when the mesh has none). Without --pose the camera frames\n"
        "the whole mesh from the front-upper-right, filling the picture, and skips faces seen\n"
        "from behind, so a closed room shows its inside (--cull / --no-cull override).");
    c->footer(
        "Examples:\n"
        "  vscan render out/mesh.ply -o view.png\n"
        "  vscan render synth_default/gt_mesh.ply -o room.png --width 1024 --height 768\n"
        "  vscan render out/mesh.ply -o first.png --pose \"0 0 0 0 0 0 1\"   # from the first "
        "camera\n"
        "  vscan render scan.ply --up z --mode normals -o normals.png        # a z-up mesh");
    c->add_option("mesh", a->mesh, "Mesh file")->required()->check(CLI::ExistingFile);
    c->add_option("-o,--output", a->output, "Output PNG")->capture_default_str();
    c->add_option("--pose", a->pose,
                  "Camera-to-world pose \"tx ty tz qx qy qz qw\" (TUM order); default: automatic");
    c->add_option("--width", a->width, "Image width, pixels")
        ->capture_default_str()
        ->check(CLI::Range(1, 16384));
    c->add_option("--height", a->height, "Image height, pixels")
        ->capture_default_str()
        ->check(CLI::Range(1, 16384));
    c->add_option("--fx", a->fx, "Focal length, pixels (default 525 * width / 640)");
    c->add_option("--fy", a->fy, "Vertical focal length, pixels (default = fx)");
    c->add_option("--cx", a->cx, "Principal point x (default (width - 1) / 2)");
    c->add_option("--cy", a->cy, "Principal point y (default (height - 1) / 2)");
    c->add_option("--up", a->up, "World up axis for the automatic view: x, y, z, -x, -y, -z")
        ->capture_default_str();
    c->add_option("--mode", a->mode, "shaded, normals (camera frame) or depth")
        ->capture_default_str()
        ->check(CLI::IsMember({"shaded", "normals", "depth"}));
    auto* cull =
        c->add_flag("--cull", a->cull, "Skip faces seen from behind (default without --pose)");
    c->add_flag("--no-cull", a->no_cull, "Draw faces seen from behind too (default with --pose)")
        ->excludes(cull);
    return {c, [a] {
                const TriMesh mesh = read_mesh(a->mesh);
                Intrinsics K;
                K.width = a->width;
                K.height = a->height;
                K.fx = a->fx > 0 ? a->fx : 525.0 * a->width / 640.0;
                K.fy = a->fy > 0 ? a->fy : K.fx;
                K.cx = std::isfinite(a->cx) ? a->cx : 0.5 * (a->width - 1);
                K.cy = std::isfinite(a->cy) ? a->cy : 0.5 * (a->height - 1);
                const Eigen::Isometry3d T = a->pose.empty()
                                                ? raycast::auto_viewpoint(mesh, K, parse_up(a->up))
                                                : parse_pose(a->pose);
                const raycast::MeshScene scene(mesh);
                raycast::RenderOptions options;
                options.cull_back_faces = a->cull || (a->pose.empty() && !a->no_cull);
                const auto r = scene.render(K, T, options);
                const ColorImage picture = a->mode == "normals" ? normal_picture(r)
                                           : a->mode == "depth" ? depth_picture(r)
                                                                : raycast::shade(r);
                datasets::write_color_png(a->output, picture);
                size_t hits = 0;
                for (const int f : r.face.data) hits += f >= 0;
                double t[3], q[4];
                pose_to_tum(T, t, q);
                std::printf(
                    "%s: %dx%d, %zu faces, %.1f %% of pixels hit, camera %.4f %.4f %.4f %.4f "
                    "%.4f %.4f %.4f\n",
                    a->output.c_str(), a->width, a->height, size_t(mesh.n_faces()),
                    100.0 * double(hits) / double(r.face.size()), t[0], t[1], t[2], q[0], q[1],
                    q[2], q[3]);
                return 0;
            }};
}

}  // namespace vscan::cli
