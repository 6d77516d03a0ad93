// write_glb_morph: a blendshape mesh animated by weights and a rigid pose, read back with
// tinygltf. (The Khronos validator checks it in test_io_gltf_validator.cpp.)
#include <gtest/gtest.h>

#include "tests/temp_dir.hpp"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include <tiny_gltf.h>

#include "io/gltf_morph.hpp"

namespace fs = std::filesystem;
using namespace vscan;

namespace {

using vscan::test_util::TempDir;

/// An n x n grid in z = 0 with normals +z (scaled: written normalised), colours, and three
/// targets: "jawOpen" (down in y, more at the bottom), "smile" (out in x, at the sides) and
/// "blink" (all zero).
MorphMesh grid(int n) {
    MorphMesh mesh;
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            const float x = float(i) / float(n - 1) - 0.5f, y = float(j) / float(n - 1) - 0.5f;
            mesh.positions.emplace_back(x, y, 0.01f * float(i * j));
            mesh.normals.emplace_back(0.0f, 0.0f, 3.0f);
            mesh.colors.emplace_back(uint8_t(20 * i), uint8_t(20 * j), 128);
        }
    for (int j = 0; j + 1 < n; ++j)
        for (int i = 0; i + 1 < n; ++i) {
            const auto a = uint32_t(j * n + i), m = uint32_t(n);
            mesh.triangles.push_back({a, a + 1, a + m + 1});
            mesh.triangles.push_back({a, a + m + 1, a + m});
        }
    mesh.target_names = {"jawOpen", "smile", "blink"};
    mesh.targets.resize(3);
    for (const Eigen::Vector3f& p : mesh.positions) {
        mesh.targets[0].emplace_back(0.0f, -0.1f * (0.5f - p.y()), 0.01f);
        mesh.targets[1].emplace_back(0.05f * p.x(), 0.0f, -0.02f * std::abs(p.x()));
    }
    mesh.targets[2].assign(mesh.positions.size(), Eigen::Vector3f::Zero());
    return mesh;
}

/// Four frames from t0: weights ramping, the head drifting and turning about y.
MorphAnimation talk(double t0) {
    MorphAnimation animation;
    animation.times = {t0, t0 + 0.1, t0 + 0.25, t0 + 0.4};
    for (int k = 0; k < 4; ++k) {
        animation.weights.push_back({0.3f * float(k), 1.0f - 0.2f * float(k), 0.0f});
        animation.translations.emplace_back(0.01 * k, 0.02, 0.5 - 0.03 * k);
        animation.rotations.emplace_back(Eigen::AngleAxisd(0.2 * k, Eigen::Vector3d::UnitY()));
    }
    return animation;
}

tinygltf::Model load(const std::string& path) {
    tinygltf::Model model;
    tinygltf::TinyGLTF loader;
    std::string err, warn;
    EXPECT_TRUE(loader.LoadBinaryFromFile(&model, &err, &warn, path)) << err;
    EXPECT_TRUE(err.empty()) << err;
    EXPECT_TRUE(warn.empty()) << warn;
    return model;
}

/// The accessor's components as doubles (float or unsigned integer components).
std::vector<double> values(const tinygltf::Model& model, int index) {
    const tinygltf::Accessor& accessor = model.accessors.at(size_t(index));
    const tinygltf::BufferView& view = model.bufferViews.at(size_t(accessor.bufferView));
    const auto& data = model.buffers.at(size_t(view.buffer)).data;
    const int size = tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType));
    const int components = tinygltf::GetNumComponentsInType(uint32_t(accessor.type));
    const size_t stride = view.byteStride ? view.byteStride : size_t(size * components);
    std::vector<double> out;
    for (size_t i = 0; i < accessor.count; ++i)
        for (int c = 0; c < components; ++c) {
            const size_t at = view.byteOffset + accessor.byteOffset + i * stride + size_t(c * size);
            EXPECT_LE(at + size_t(size), data.size());
            if (at + size_t(size) > data.size()) return out;
            const unsigned char* p = &data[at];
            switch (accessor.componentType) {
                case TINYGLTF_COMPONENT_TYPE_FLOAT: {
                    float f;
                    std::memcpy(&f, p, 4);
                    out.push_back(f);
                    break;
                }
                case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
                    out.push_back(p[0]);
                    break;
                case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
                    uint32_t u;
                    std::memcpy(&u, p, 4);
                    out.push_back(u);
                    break;
                }
                default:
                    ADD_FAILURE() << "component type " << accessor.componentType;
            }
        }
    return out;
}

/// The components of `v` as doubles of their floats.
std::vector<double> flat(const std::vector<Eigen::Vector3f>& v) {
    std::vector<double> out;
    for (const auto& p : v)
        for (int c = 0; c < 3; ++c) out.push_back(p[c]);
    return out;
}

const tinygltf::AnimationChannel* find_channel(const tinygltf::Animation& animation,
                                               const std::string& what) {
    for (const auto& channel : animation.channels)
        if (channel.target_node == 0 && channel.target_path == what) return &channel;
    return nullptr;
}

/// The sampler output of the channel animating `what` (empty and a failure when absent).
std::vector<double> channel_output(const tinygltf::Model& model, const std::string& what) {
    const auto* channel = find_channel(model.animations.at(0), what);
    EXPECT_NE(channel, nullptr) << what;
    if (!channel) return {};
    return values(model, model.animations[0].samplers.at(size_t(channel->sampler)).output);
}

std::vector<std::string> target_names(const tinygltf::Mesh& mesh) {
    std::vector<std::string> names;
    if (!mesh.extras.Has("targetNames")) return names;
    const tinygltf::Value& array = mesh.extras.Get("targetNames");
    EXPECT_TRUE(array.IsArray());
    for (size_t t = 0; t < array.ArrayLen(); ++t)
        names.push_back(array.Get(int(t)).Get<std::string>());
    return names;
}

}  // namespace

TEST(GltfMorph, RoundTripWithPose) {
    TempDir dir("gltf_morph_round_trip");
    const MorphMesh mesh = grid(5);
    MorphAnimation animation = talk(1000.5);
    // Not normalised, and the last key on the far hemisphere: written as the unit quaternion
    // next to the previous key.
    animation.rotations[1].coeffs() *= 2.5;
    animation.rotations[3].coeffs() *= -1.0;
    write_glb_morph(dir.file("face.glb"), mesh, animation);
    const tinygltf::Model model = load(dir.file("face.glb"));

    // One node with the mesh, no transform, the only node of the scene.
    ASSERT_EQ(model.nodes.size(), 1u);
    const tinygltf::Node& node = model.nodes[0];
    EXPECT_EQ(node.name, "mesh");
    EXPECT_EQ(node.mesh, 0);
    EXPECT_TRUE(node.translation.empty() && node.rotation.empty() && node.scale.empty() &&
                node.matrix.empty() && node.weights.empty());
    ASSERT_EQ(model.scenes.size(), 1u);
    EXPECT_EQ(model.defaultScene, 0);
    EXPECT_EQ(model.scenes[0].nodes, std::vector<int>{0});

    // The mesh: neutral weights, the target names, the vertex attributes.
    ASSERT_EQ(model.meshes.size(), 1u);
    const tinygltf::Mesh& gltf_mesh = model.meshes[0];
    EXPECT_EQ(gltf_mesh.weights, (std::vector<double>{0, 0, 0}));
    EXPECT_EQ(target_names(gltf_mesh), mesh.target_names);
    ASSERT_EQ(gltf_mesh.primitives.size(), 1u);
    const tinygltf::Primitive& primitive = gltf_mesh.primitives[0];
    EXPECT_EQ(primitive.mode, TINYGLTF_MODE_TRIANGLES);
    const size_t n = mesh.positions.size();
    EXPECT_EQ(values(model, primitive.attributes.at("POSITION")), flat(mesh.positions));
    const auto normals = values(model, primitive.attributes.at("NORMAL"));
    const auto colors = values(model, primitive.attributes.at("COLOR_0"));
    ASSERT_EQ(normals.size(), 3 * n);
    ASSERT_EQ(colors.size(), 3 * n);
    for (size_t i = 0; i < n; ++i)
        for (size_t c = 0; c < 3; ++c) {
            EXPECT_EQ(normals[3 * i + c], c == 2 ? 1.0 : 0.0) << i;
            EXPECT_EQ(colors[3 * i + c], mesh.colors[i][int(c)]) << i;
        }
    const auto indices = values(model, primitive.indices);
    ASSERT_EQ(indices.size(), 3 * mesh.triangles.size());
    for (size_t t = 0; t < mesh.triangles.size(); ++t)
        for (size_t c = 0; c < 3; ++c) EXPECT_EQ(indices[3 * t + c], mesh.triangles[t][c]);

    // The targets: a POSITION displacement each, as given, with its min and max.
    ASSERT_EQ(primitive.targets.size(), 3u);
    for (size_t t = 0; t < 3; ++t) {
        ASSERT_EQ(primitive.targets[t].size(), 1u) << t;
        const int accessor = primitive.targets[t].at("POSITION");
        const auto displacements = values(model, accessor);
        EXPECT_EQ(displacements, flat(mesh.targets[t])) << t;
        std::vector<double> lo(3, INFINITY), hi(3, -INFINITY);
        for (size_t i = 0; i < displacements.size(); ++i) {
            lo[i % 3] = std::min(lo[i % 3], displacements[i]);
            hi[i % 3] = std::max(hi[i % 3], displacements[i]);
        }
        EXPECT_EQ(model.accessors[size_t(accessor)].minValues, lo) << t;
        EXPECT_EQ(model.accessors[size_t(accessor)].maxValues, hi) << t;
    }
    EXPECT_EQ(model.accessors[size_t(primitive.targets[2].at("POSITION"))].minValues,
              (std::vector<double>{0, 0, 0}));

    // The animation: times from 0, the weights as written, the pose.
    ASSERT_EQ(model.animations.size(), 1u);
    const tinygltf::Animation& gltf = model.animations[0];
    EXPECT_EQ(gltf.name, "tracking");
    EXPECT_EQ(gltf.channels.size(), 3u);
    for (const auto& sampler : gltf.samplers) {
        EXPECT_EQ(sampler.interpolation, "LINEAR");
        EXPECT_EQ(sampler.input, gltf.samplers[0].input);
    }
    const int input = gltf.samplers.at(0).input;
    const auto times = values(model, input);
    ASSERT_EQ(times.size(), 4u);
    for (size_t k = 0; k < 4; ++k) EXPECT_EQ(times[k], float(animation.times[k] - 1000.5)) << k;
    EXPECT_EQ(model.accessors[size_t(input)].minValues, std::vector<double>{0.0});
    EXPECT_EQ(model.accessors[size_t(input)].maxValues, std::vector<double>{times.back()});

    std::vector<double> weights;
    for (const auto& frame : animation.weights)
        weights.insert(weights.end(), frame.begin(), frame.end());
    EXPECT_EQ(channel_output(model, "weights"), weights);
    const auto translations = channel_output(model, "translation");
    ASSERT_EQ(translations.size(), 12u);
    for (size_t k = 0; k < 4; ++k)
        for (int c = 0; c < 3; ++c)
            EXPECT_EQ(translations[3 * k + size_t(c)], float(animation.translations[k][c])) << k;
    const auto rotations = channel_output(model, "rotation");
    ASSERT_EQ(rotations.size(), 16u);
    const MorphAnimation unit = talk(0);
    for (size_t k = 0; k < 4; ++k)
        for (int c = 0; c < 4; ++c)
            EXPECT_NEAR(rotations[4 * k + size_t(c)], unit.rotations[k].coeffs()[c], 1e-7) << k;

    // No target on the animation views, a target on the vertex ones; every view 4-byte aligned.
    const auto view_of = [&](int accessor) {
        return model.bufferViews[size_t(model.accessors[size_t(accessor)].bufferView)];
    };
    for (const auto& sampler : gltf.samplers) {
        EXPECT_EQ(view_of(sampler.input).target, 0);
        EXPECT_EQ(view_of(sampler.output).target, 0);
    }
    for (const auto& [name, accessor] : primitive.attributes)
        EXPECT_EQ(view_of(accessor).target, TINYGLTF_TARGET_ARRAY_BUFFER) << name;
    for (const auto& target : primitive.targets)
        EXPECT_EQ(view_of(target.at("POSITION")).target, TINYGLTF_TARGET_ARRAY_BUFFER);
    EXPECT_EQ(view_of(primitive.indices).target, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    for (const auto& view : model.bufferViews) EXPECT_EQ(view.byteOffset % 4, 0u);
}

TEST(GltfMorph, PoseChannelsOnlyWhenGiven) {
    TempDir dir("gltf_morph_channels");
    const MorphMesh mesh = grid(4);
    MorphAnimation animation = talk(0.0);
    animation.translations.clear();
    animation.rotations.clear();
    write_glb_morph(dir.file("weights.glb"), mesh, animation);
    tinygltf::Model model = load(dir.file("weights.glb"));
    ASSERT_EQ(model.animations.size(), 1u);
    EXPECT_EQ(model.animations[0].channels.size(), 1u);
    EXPECT_EQ(model.animations[0].samplers.size(), 1u);
    EXPECT_NE(find_channel(model.animations[0], "weights"), nullptr);
    EXPECT_EQ(find_channel(model.animations[0], "translation"), nullptr);
    EXPECT_EQ(find_channel(model.animations[0], "rotation"), nullptr);
    EXPECT_EQ(channel_output(model, "weights").size(), 4u * 3u);

    animation.rotations = talk(0.0).rotations;
    write_glb_morph(dir.file("rotation.glb"), mesh, animation);
    model = load(dir.file("rotation.glb"));
    ASSERT_EQ(model.animations.size(), 1u);
    EXPECT_EQ(model.animations[0].channels.size(), 2u);
    EXPECT_EQ(find_channel(model.animations[0], "translation"), nullptr);
    EXPECT_EQ(channel_output(model, "rotation").size(), 16u);

    animation.rotations.clear();
    animation.translations = talk(0.0).translations;
    write_glb_morph(dir.file("translation.glb"), mesh, animation);
    model = load(dir.file("translation.glb"));
    ASSERT_EQ(model.animations.size(), 1u);
    EXPECT_EQ(model.animations[0].channels.size(), 2u);
    EXPECT_EQ(find_channel(model.animations[0], "rotation"), nullptr);
    EXPECT_EQ(channel_output(model, "translation").size(), 12u);
}

TEST(GltfMorph, StillMeshWithoutOptionalAttributes) {
    TempDir dir("gltf_morph_still");
    MorphMesh mesh = grid(4);
    mesh.normals.clear();
    mesh.colors.clear();
    mesh.target_names.clear();
    write_glb_morph(dir.file("still.glb"), mesh);
    const tinygltf::Model model = load(dir.file("still.glb"));
    EXPECT_TRUE(model.animations.empty());
    ASSERT_EQ(model.meshes.size(), 1u);
    EXPECT_FALSE(model.meshes[0].extras.Has("targetNames"));
    EXPECT_EQ(model.meshes[0].weights, (std::vector<double>{0, 0, 0}));
    const tinygltf::Primitive& primitive = model.meshes[0].primitives.at(0);
    EXPECT_EQ(primitive.attributes.size(), 1u);
    EXPECT_EQ(primitive.attributes.count("POSITION"), 1u);
    ASSERT_EQ(primitive.targets.size(), 3u);
    EXPECT_EQ(values(model, primitive.targets[1].at("POSITION")), flat(mesh.targets[1]));
}

TEST(GltfMorph, PointsAndAPoseWithoutTargets) {
    TempDir dir("gltf_morph_points");
    MorphMesh mesh = grid(3);
    mesh.triangles.clear();
    mesh.targets.clear();
    mesh.target_names.clear();
    MorphAnimation animation = talk(5.0);
    for (auto& frame : animation.weights) frame.clear();
    write_glb_morph(dir.file("points.glb"), mesh, animation);
    const tinygltf::Model model = load(dir.file("points.glb"));
    const tinygltf::Primitive& primitive = model.meshes.at(0).primitives.at(0);
    EXPECT_EQ(primitive.mode, TINYGLTF_MODE_POINTS);
    EXPECT_EQ(primitive.indices, -1);
    EXPECT_TRUE(primitive.targets.empty());
    EXPECT_TRUE(model.meshes[0].weights.empty());
    ASSERT_EQ(model.animations.size(), 1u);
    EXPECT_EQ(model.animations[0].channels.size(), 2u);
    EXPECT_EQ(find_channel(model.animations[0], "weights"), nullptr);
    EXPECT_EQ(channel_output(model, "translation").size(), 12u);
}

TEST(GltfMorph, FaceSizedFileHoldsJustTheData) {
    // About a face model's size: 27k vertices, 50 targets, 300 frames. The binary chunk is the
    // data and nothing more (dense float targets), the JSON a small part.
    TempDir dir("gltf_morph_face");
    const size_t n = 27000, T = 50, K = 300;
    MorphMesh mesh;
    for (size_t i = 0; i < n; ++i) mesh.positions.emplace_back(float(i % 150), float(i / 150), 0);
    mesh.normals.assign(n, Eigen::Vector3f::UnitZ());
    for (uint32_t i = 0; i + 151 < n; i += 2) mesh.triangles.push_back({i, i + 1, i + 151});
    mesh.targets.resize(T);
    for (size_t t = 0; t < T; ++t) {
        mesh.target_names.push_back("shape" + std::to_string(t));
        mesh.targets[t].resize(n);
        for (size_t i = 0; i < n; ++i)
            mesh.targets[t][i] = Eigen::Vector3f(0, 0, 0.001f * float((i + t) % 17));
    }
    MorphAnimation animation;
    for (size_t k = 0; k < K; ++k) {
        animation.times.push_back(double(k) / 30);
        animation.weights.emplace_back(T, 0.5f);
        animation.translations.emplace_back(0, 0, 0.5);
        animation.rotations.push_back(Eigen::Quaterniond::Identity());
    }
    write_glb_morph(dir.file("face.glb"), mesh, animation);
    const size_t data =
        12 * n * (2 + T) + 12 * mesh.triangles.size() + 4 * K * (1 + T) + (12 + 16) * K;
    const auto size = size_t(fs::file_size(dir.file("face.glb")));
    EXPECT_GE(size, data);
    EXPECT_LT(size, data + 40000) << "bytes beyond the data";
    const tinygltf::Model model = load(dir.file("face.glb"));
    const tinygltf::Primitive& primitive = model.meshes.at(0).primitives.at(0);
    ASSERT_EQ(primitive.targets.size(), T);
    EXPECT_EQ(values(model, primitive.targets[T - 1].at("POSITION")), flat(mesh.targets[T - 1]));
    EXPECT_EQ(target_names(model.meshes[0]).back(), "shape49");
    EXPECT_EQ(channel_output(model, "weights").size(), K * T);
}

TEST(GltfMorph, BadInputThrowsAndWritesNothing) {
    TempDir dir("gltf_morph_bad");
    const std::string path = dir.file("bad.glb");
    const auto expect_refused = [&](const MorphMesh& mesh, const MorphAnimation& animation,
                                    const std::string& what) {
        try {
            write_glb_morph(path, mesh, animation);
            ADD_FAILURE() << what << ": no exception";
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
        } catch (const std::exception& e) {
            ADD_FAILURE() << what << ": " << e.what();
        }
        EXPECT_EQ(dir.entries(), 0u) << what;
    };
    const MorphMesh good = grid(4);
    const MorphAnimation moves = talk(2.0);
    {
        MorphMesh mesh = good;
        mesh.normals.pop_back();
        expect_refused(mesh, moves, "normals");
        mesh = good;
        mesh.colors.pop_back();
        expect_refused(mesh, moves, "colours");
        mesh = good;
        mesh.triangles[3][2] = uint32_t(mesh.positions.size());
        expect_refused(mesh, moves, "triangle index out of range");
        mesh = good;
        mesh.positions[5].x() = NAN;
        expect_refused(mesh, moves, "non-finite position");
        mesh = good;
        mesh.targets[1].pop_back();
        expect_refused(mesh, moves, "displacements per target");
        mesh = good;
        mesh.targets[2][7].z() = INFINITY;
        expect_refused(mesh, moves, "non-finite displacement");
        mesh = good;
        mesh.target_names.pop_back();
        expect_refused(mesh, moves, "names");
        mesh = good;
        mesh.target_names[1] = "bad\xff";
        expect_refused(mesh, moves, "name not UTF-8");
        mesh = good;
        mesh.target_names[1] = "trunc\xc3";
        expect_refused(mesh, moves, "name with a truncated sequence");
        mesh = good;
        mesh.targets.pop_back();
        mesh.target_names.pop_back();
        expect_refused(mesh, moves, "weights per frame, one target fewer");
        expect_refused(MorphMesh(), {}, "no vertices");
    }
    {
        MorphAnimation animation = moves;
        animation.weights.pop_back();
        expect_refused(good, animation, "weight frames");
        animation = moves;
        animation.weights[2].push_back(0.5f);
        expect_refused(good, animation, "weights per frame");
        animation = moves;
        animation.weights[1][0] = NAN;
        expect_refused(good, animation, "non-finite weight");
        animation = moves;
        animation.translations.pop_back();
        expect_refused(good, animation, "translations");
        animation = moves;
        animation.rotations.pop_back();
        expect_refused(good, animation, "rotations");
        animation = moves;
        animation.translations[0].y() = NAN;
        expect_refused(good, animation, "non-finite translation");
        animation = moves;
        animation.rotations[2].coeffs().setZero();
        expect_refused(good, animation, "zero rotation");
        animation = moves;
        animation.rotations[2].coeffs()[0] = INFINITY;
        expect_refused(good, animation, "non-finite rotation");
        animation = moves;
        animation.times = {0.0, 0.2, 0.1, 0.3};
        expect_refused(good, animation, "decreasing times");
        animation.times = {0.0, 0.2, 0.2, 0.3};
        expect_refused(good, animation, "repeated times");
        animation.times = {0.0, 1e6, 1e6 + 0.01, 1e6 + 1};  // the same once rounded to float
        expect_refused(good, animation, "times equal in float");
        animation.times = {0.0, NAN, 0.2, 0.3};
        expect_refused(good, animation, "non-finite time");
        animation = MorphAnimation();
        animation.weights = moves.weights;
        expect_refused(good, animation, "weights without times");
        animation = MorphAnimation();
        animation.rotations = moves.rotations;
        expect_refused(good, animation, "rotations without times");
        // Times but nothing to animate: no targets, no pose.
        MorphMesh still = good;
        still.targets.clear();
        still.target_names.clear();
        animation = MorphAnimation();
        animation.times = moves.times;
        animation.weights.assign(4, {});
        expect_refused(still, animation, "nothing to animate");
    }
    // A refused write leaves an earlier file as it was.
    write_glb_morph(path, good, moves);
    const auto size = fs::file_size(path);
    MorphAnimation animation = moves;
    animation.weights[3].clear();
    EXPECT_THROW(write_glb_morph(path, good, animation), std::invalid_argument);
    EXPECT_EQ(fs::file_size(path), size);
    EXPECT_EQ(dir.entries(), 1u);
}
