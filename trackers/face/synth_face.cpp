#include "trackers/face/synth_face.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>

#include "io/file_util.hpp"
#include "io/image_io.hpp"
#include "io/mesh_io.hpp"
#include "io/sequence.hpp"
#include "io/trajectory.hpp"
#include "raycast/mesh_raycast.hpp"

namespace vscan::face {

std::vector<FaceState> synth_face_motion(const BlendshapeRig& rig, const FaceSynthConfig& config) {
    std::mt19937 rng(config.seed);
    std::uniform_real_distribution<double> phase(0, 2 * M_PI), freq(0.1, 0.35), amp(0.5, 1.0);
    const int K = rig.expressions();
    std::vector<double> f(static_cast<size_t>(K)), p(static_cast<size_t>(K)),
        a(static_cast<size_t>(K));
    for (int k = 0; k < K; ++k)
        f[size_t(k)] = freq(rng), p[size_t(k)] = phase(rng), a[size_t(k)] = amp(rng);
    double g[6], q[6];
    for (int i = 0; i < 6; ++i) g[i] = freq(rng) * 0.8, q[i] = phase(rng);
    std::vector<FaceState> out;
    for (int n = 0; n < config.frames; ++n) {
        const double t = n / config.fps;
        FaceState s;
        const double yaw = 0.43 * std::sin(2 * M_PI * g[0] * t + q[0]);
        const double pitch = 0.2 * std::sin(2 * M_PI * g[1] * t + q[1]);
        const double roll = 0.1 * std::sin(2 * M_PI * g[2] * t + q[2]);
        s.pose.linear() = (Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()) *
                           Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) *
                           Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
                           Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))
                              .matrix();
        s.pose.translation() =
            Eigen::Vector3d(0.03 * std::sin(2 * M_PI * g[3] * t + q[3]),
                            0.02 * std::sin(2 * M_PI * g[4] * t + q[4]),
                            config.distance + 0.04 * std::sin(2 * M_PI * g[5] * t + q[5]));
        // Each expression rises above zero a third of its period: a few are active at once.
        s.weights = Eigen::VectorXd::Zero(K);
        for (int k = 0; k < K; ++k) {
            const double w = std::sin(2 * M_PI * f[size_t(k)] * t + p[size_t(k)]) - 0.5;
            s.weights[k] = std::clamp(a[size_t(k)] * std::max(w, 0.0) / 0.5, 0.0, 1.0);
        }
        s.identity = config.identity.size() == rig.identities()
                         ? config.identity
                         : Eigen::VectorXd::Zero(rig.identities());
        s.scale = config.scale;
        out.push_back(s);
    }
    return out;
}

namespace {

/// Value noise: a hashed value in [0, 1] per integer lattice point, interpolated (smoothstep).
double lattice(int64_t x, int64_t y, int64_t z, uint64_t seed) {
    uint64_t h = seed ^ (uint64_t(x) * 0x9E3779B97F4A7C15ull) ^
                 (uint64_t(y) * 0xC2B2AE3D27D4EB4Full) ^ (uint64_t(z) * 0x165667B19E3779F9ull);
    h ^= h >> 33;
    h *= 0xFF51AFD7ED558CCDull;
    h ^= h >> 33;
    h *= 0xC4CEB9FE1A85EC53ull;
    h ^= h >> 33;
    return double(h >> 11) * 0x1.0p-53;
}

double value_noise(const Eigen::Vector3d& p, uint64_t seed) {
    const Eigen::Vector3d f = p.array().floor();
    const Eigen::Vector3d t = p - f;
    const Eigen::Vector3d s = t.array() * t.array() * (3.0 - 2.0 * t.array());
    const int64_t x = int64_t(f.x()), y = int64_t(f.y()), z = int64_t(f.z());
    double out = 0;
    for (int c = 0; c < 8; ++c) {
        const int dx = c & 1, dy = (c >> 1) & 1, dz = c >> 2;
        const double w =
            (dx ? s.x() : 1 - s.x()) * (dy ? s.y() : 1 - s.y()) * (dz ? s.z() : 1 - s.z());
        out += w * lattice(x + dx, y + dy, z + dz, seed);
    }
    return out;
}

}  // namespace

std::vector<Eigen::Vector3f> skin_albedo(const BlendshapeRig& rig,
                                         const FaceAppearance& appearance) {
    const Eigen::Vector3f base(224, 186, 160);
    std::vector<Eigen::Vector3f> out(rig.neutral.size(), base);
    if (!(appearance.texture_contrast > 0)) return out;
    const double wavelength[4] = {0.002, 0.004, 0.008, 0.016},
                 amplitude[4] = {0.3, 0.3, 0.25, 0.15};
    for (size_t v = 0; v < rig.neutral.size(); ++v) {
        const Eigen::Vector3d p = rig.neutral[v].cast<double>();
        double n = 0;
        for (int o = 0; o < 4; ++o)
            n += amplitude[o] * 2 * (value_noise(p / wavelength[o], uint64_t(o + 1)) - 0.5);
        out[v] =
            (base * float(1 + appearance.texture_contrast * n)).cwiseMax(0.0f).cwiseMin(255.0f);
    }
    return out;
}

FaceSynthFrame render_face(const BlendshapeRig& rig, const FaceState& state, const Intrinsics& K,
                           const datasets::NoiseConfig& noise, uint64_t noise_seed,
                           const LandmarkSynthConfig* landmarks, const FaceAppearance& appearance) {
    TriMesh mesh = face_mesh(rig, state);
    {
        const auto albedo = skin_albedo(rig, appearance);
        for (size_t v = 0; v < albedo.size() && v < mesh.n_vertices(); ++v) {
            const Eigen::Vector3f& c = albedo[v];
            mesh.set_color(TriMesh::VertexHandle(int(v)),
                           TriMesh::Color(uint8_t(c.x() + 0.5f), uint8_t(c.y() + 0.5f),
                                          uint8_t(c.z() + 0.5f)));
        }
    }
    const raycast::MeshScene scene(mesh);
    raycast::RenderOptions options;
    options.cull_back_faces = false;
    const raycast::MeshRender exact = scene.render(K, Eigen::Isometry3d::Identity(), options);
    FaceSynthFrame f;
    f.depth = noise.enabled ? datasets::apply_depth_noise(exact, K, noise, noise_seed, &scene)
                            : exact.depth;
    f.color = exact.color;
    if (noise.enabled && appearance.color_noise > 0) {
        std::mt19937_64 rng(noise_seed ^ 0x636F6C6F7572ull);  // its own stream ("colour")
        std::normal_distribution<double> g(0, appearance.color_noise);
        for (auto& c : f.color.data)
            for (int ch = 0; ch < 3; ++ch)
                c[ch] = uint8_t(std::clamp(std::lround(double(c[ch]) + g(rng)), 0l, 255l));
    }
    if (landmarks)
        f.landmarks = project_landmarks(rig, state, K, exact.depth, *landmarks, noise_seed);
    return f;
}

void write_coefficients_csv(const std::string& path, const CoefficientTrack& track) {
    std::ostringstream s;
    s << "timestamp,tx,ty,tz,qx,qy,qz,qw";
    for (const auto& n : track.names) s << ',' << n;
    s << '\n';
    for (size_t i = 0; i < track.states.size(); ++i) {
        double t[3], q[4];
        pose_to_tum(track.states[i].pose, t, q);
        char buf[160];
        std::snprintf(buf, sizeof buf, "%.6f,%.6f,%.6f,%.6f,%.7f,%.7f,%.7f,%.7f",
                      track.timestamps[i], t[0], t[1], t[2], q[0], q[1], q[2], q[3]);
        s << buf;
        for (int k = 0; k < track.states[i].weights.size(); ++k) {
            std::snprintf(buf, sizeof buf, ",%.5f", track.states[i].weights[k]);
            s << buf;
        }
        s << '\n';
    }
    write_file_atomically(path, s.str());
}

CoefficientTrack read_coefficients_csv(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot open coefficients '" + path + "'");
    CoefficientTrack t;
    std::string line;
    size_t number = 0;
    bool header = true;
    while (std::getline(in, line)) {
        ++number;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.empty()) continue;
        std::vector<std::string> cells;
        std::stringstream ss(line);
        for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
        if (header) {
            if (cells.size() < 8 || cells[0] != "timestamp")
                throw std::runtime_error(
                    path + ":" + std::to_string(number) +
                    ": expected the header `timestamp,tx,ty,tz,qx,qy,qz,qw,...`");
            t.names.assign(cells.begin() + 8, cells.end());
            header = false;
            continue;
        }
        if (cells.size() != 8 + t.names.size())
            throw std::runtime_error(path + ":" + std::to_string(number) + ": expected " +
                                     std::to_string(8 + t.names.size()) + " values, found " +
                                     std::to_string(cells.size()));
        std::vector<double> v;
        for (const auto& c : cells) {
            char* end = nullptr;
            const double x = std::strtod(c.c_str(), &end);
            if (end == c.c_str() || *end != '\0' || !std::isfinite(x))
                throw std::runtime_error(path + ":" + std::to_string(number) + ": `" + c +
                                         "` is not a number");
            v.push_back(x);
        }
        FaceState s;
        try {
            s.pose = pose_from_tum(&v[1], &v[4]);
        } catch (const std::exception& e) {
            throw std::runtime_error(path + ":" + std::to_string(number) + ": " + e.what());
        }
        s.weights = Eigen::Map<const Eigen::VectorXd>(v.data() + 8, long(t.names.size()));
        t.timestamps.push_back(v[0]);
        t.states.push_back(s);
    }
    if (header) throw std::runtime_error(path + ": empty coefficients file");
    return t;
}

void write_face_sequence(const std::string& directory, const BlendshapeRig& rig,
                         const FaceSynthConfig& config, bool meshes,
                         const std::function<void(int, int)>& progress) {
    TumSequenceWriter writer(directory, 5000.0);
    if (meshes) ensure_writable_directory(directory + "/gt_mesh");
    const bool landmarks = config.landmarks && rig.landmarks() > 0;
    if (landmarks) {
        ensure_writable_directory(directory + "/landmarks");
        char note[160];
        std::snprintf(note, sizeof note,
                      "Gaussian noise of %.3g px per axis; hidden (depth test, %.0f mm) or "
                      "outside the image: nan nan.\n",
                      config.landmark.noise_px, 1e3 * config.landmark.depth_tolerance);
        write_file_atomically(
            directory + "/landmarks/README",
            "2D landmarks per frame, written by vscan synth-face (docs/FACE.md, Files).\n"
            "<stem>.txt: the frame of depth/<stem>.png and rgb/<stem>.png; one line per model "
            "landmark, in the model's order (" +
                std::to_string(rig.landmarks()) +
                " here), `x y` in pixels with pixel centres at integers, of the true mesh's "
                "landmark vertex projected, or `nan nan`.\n" +
                note);
    }
    const auto states = synth_face_motion(rig, config);
    Trajectory gt;
    CoefficientTrack coeffs;
    coeffs.names = rig.names;
    for (int n = 0; n < int(states.size()); ++n) {
        const double stamp = config.start_time + n / config.fps;
        const FaceSynthFrame f = render_face(
            rig, states[size_t(n)], config.K, config.noise, datasets::frame_seed(config.seed, n),
            landmarks ? &config.landmark : nullptr, config.appearance);
        const std::string name = writer.write_frame(stamp, f.depth, f.color);
        if (landmarks)
            write_landmarks_file(
                directory + "/landmarks/" + name.substr(0, name.rfind('.')) + ".txt", f.landmarks);
        gt.push_back({stamp, states[size_t(n)].pose});
        coeffs.timestamps.push_back(stamp);
        coeffs.states.push_back(states[size_t(n)]);
        if (meshes) {
            char name[64];
            std::snprintf(name, sizeof name, "%.6f.ply", stamp);
            write_ply(directory + "/gt_mesh/" + name, face_mesh(rig, states[size_t(n)]));
        }
        if (progress) progress(n + 1, int(states.size()));
    }
    writer.finish(gt);
    write_coefficients_csv(directory + "/groundtruth_coefficients.csv", coeffs);
    write_camera_file(directory + "/camera.txt", config.K);
}

}  // namespace vscan::face
