// write_glb_skinned: a skinned, animated .glb read back with tinygltf. (The Khronos validator
// checks it in test_io_gltf_validator.cpp.)
#include <gtest/gtest.h>

#include "tests/temp_dir.hpp"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <tiny_gltf.h>

#include "io/gltf_skin.hpp"

namespace fs = std::filesystem;
using namespace vscan;

namespace {

using vscan::test_util::TempDir;

/// An axis-aligned box [lo, hi] moving with `joint`: 8 corners (normals pointing out of the
/// centre), 12 triangles.
void add_box(SkinnedMesh& mesh, const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, int joint) {
    const auto base = uint32_t(mesh.positions.size());
    const Eigen::Vector3f centre = (lo + hi) / 2;
    for (int i = 0; i < 8; ++i) {
        const Eigen::Vector3f p((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(),
                                (i & 4) ? hi.z() : lo.z());
        mesh.positions.push_back(p);
        mesh.normals.push_back((p - centre).normalized());
        mesh.colors.emplace_back(uint8_t(80 * joint), uint8_t(200 - 50 * joint), uint8_t(i * 30));
        mesh.joint.push_back(joint);
    }
    const uint32_t quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                  {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& q : quads) {
        mesh.triangles.push_back({base + q[0], base + q[1], base + q[2]});
        mesh.triangles.push_back({base + q[0], base + q[2], base + q[3]});
    }
}

/// Three joints in a chain along +y, one unit apart, a box around each segment.
SkinnedMesh chain() {
    SkinnedMesh mesh;
    const char* names[3] = {"root", "middle", "tip"};
    for (int j = 0; j < 3; ++j) {
        SkinJoint joint;
        joint.name = names[j];
        joint.parent = j - 1;
        joint.rest_translation = j == 0 ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0, 1, 0);
        mesh.joints.push_back(joint);
        add_box(mesh, Eigen::Vector3f(-0.2f, float(j) + 0.1f, -0.2f),
                Eigen::Vector3f(0.2f, float(j) + 0.9f, 0.2f), j);
    }
    return mesh;
}

Eigen::Quaterniond about_z(double degrees) {
    return Eigen::Quaterniond(Eigen::AngleAxisd(degrees * M_PI / 180, Eigen::Vector3d::UnitZ()));
}

/// Three frames bending the chain a bit more each time, the root drifting along x.
SkinAnimation bend() {
    SkinAnimation animation;
    animation.times = {0.0, 0.5, 1.25};
    for (int k = 0; k < 3; ++k) {
        animation.rotations.push_back({about_z(5 * k), about_z(20 * k),
                                       Eigen::Quaterniond(Eigen::AngleAxisd(
                                           0.3 * k, Eigen::Vector3d(1, 1, 0).normalized()))});
        animation.root_translations.emplace_back(0.1 * k, 0, -0.05 * k);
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
                case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
                    uint16_t s;
                    std::memcpy(&s, p, 2);
                    out.push_back(s);
                    break;
                }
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

/// The column-major matrices of an inverse-bind-matrix accessor.
std::vector<Eigen::Matrix4d> matrices(const tinygltf::Model& model, int index) {
    const std::vector<double> v = values(model, index);
    std::vector<Eigen::Matrix4d> out(v.size() / 16);
    for (size_t j = 0; j < out.size(); ++j) out[j] = Eigen::Map<const Eigen::Matrix4d>(&v[16 * j]);
    return out;
}

Eigen::Matrix4d translation(double x, double y, double z) {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.col(3).head<3>() << x, y, z;
    return m;
}

const tinygltf::AnimationChannel* find_channel(const tinygltf::Animation& animation, int node,
                                               const std::string& what) {
    for (const auto& channel : animation.channels)
        if (channel.target_node == node && channel.target_path == what) return &channel;
    return nullptr;
}

}  // namespace

TEST(GltfSkin, RoundTripChain) {
    TempDir dir("gltf_skin_round_trip");
    const SkinnedMesh mesh = chain();
    SkinAnimation animation = bend();
    // Not normalised, and the tip's last key on the far hemisphere: written as the unit
    // quaternion next to the previous key.
    animation.rotations[1][0].coeffs() *= 3.0;
    animation.rotations[2][2].coeffs() *= -1.0;
    write_glb_skinned(dir.file("chain.glb"), mesh, animation);
    const tinygltf::Model model = load(dir.file("chain.glb"));

    // Nodes 0..2: the joints, named, in a chain; node 3: the mesh, at the scene root.
    ASSERT_EQ(model.nodes.size(), 4u);
    ASSERT_EQ(model.skins.size(), 1u);
    const tinygltf::Skin& skin = model.skins[0];
    EXPECT_EQ(skin.joints, (std::vector<int>{0, 1, 2}));
    EXPECT_EQ(skin.skeleton, 0);
    EXPECT_EQ(model.nodes[0].name, "root");
    EXPECT_EQ(model.nodes[1].name, "middle");
    EXPECT_EQ(model.nodes[2].name, "tip");
    EXPECT_EQ(model.nodes[0].children, std::vector<int>{1});
    EXPECT_EQ(model.nodes[1].children, std::vector<int>{2});
    EXPECT_TRUE(model.nodes[2].children.empty());
    EXPECT_EQ(model.nodes[1].translation, (std::vector<double>{0, 1, 0}));
    EXPECT_EQ(model.nodes[2].rotation, (std::vector<double>{0, 0, 0, 1}));
    const tinygltf::Node& node = model.nodes[3];
    EXPECT_EQ(node.mesh, 0);
    EXPECT_EQ(node.skin, 0);
    EXPECT_TRUE(node.children.empty());
    EXPECT_TRUE(node.translation.empty() && node.rotation.empty() && node.scale.empty() &&
                node.matrix.empty());
    ASSERT_EQ(model.scenes.size(), 1u);
    EXPECT_EQ(model.defaultScene, 0);
    EXPECT_EQ(model.scenes[0].nodes, (std::vector<int>{3, 0}));

    // Inverse bind matrices: the inverses of the rest globals (0,0,0), (0,1,0), (0,2,0).
    const auto& ibm_accessor = model.accessors.at(size_t(skin.inverseBindMatrices));
    EXPECT_EQ(ibm_accessor.type, TINYGLTF_TYPE_MAT4);
    EXPECT_EQ(ibm_accessor.componentType, TINYGLTF_COMPONENT_TYPE_FLOAT);
    const auto ibm = matrices(model, skin.inverseBindMatrices);
    ASSERT_EQ(ibm.size(), 3u);
    for (int j = 0; j < 3; ++j)
        EXPECT_TRUE(ibm[size_t(j)].isApprox(translation(0, -j, 0), 1e-7)) << j << "\n"
                                                                          << ibm[size_t(j)];

    // The primitive: every vertex with its joint, weight 1.
    ASSERT_EQ(model.meshes.size(), 1u);
    ASSERT_EQ(model.meshes[0].primitives.size(), 1u);
    const tinygltf::Primitive& primitive = model.meshes[0].primitives[0];
    EXPECT_EQ(primitive.mode, TINYGLTF_MODE_TRIANGLES);
    const size_t n = mesh.positions.size();
    const int joints_accessor = primitive.attributes.at("JOINTS_0");
    EXPECT_EQ(model.accessors[size_t(joints_accessor)].componentType,
              TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
    EXPECT_EQ(model.accessors[size_t(joints_accessor)].type, TINYGLTF_TYPE_VEC4);
    const auto joints = values(model, joints_accessor);
    const auto weights = values(model, primitive.attributes.at("WEIGHTS_0"));
    const auto positions = values(model, primitive.attributes.at("POSITION"));
    const auto normals = values(model, primitive.attributes.at("NORMAL"));
    const auto colors = values(model, primitive.attributes.at("COLOR_0"));
    ASSERT_EQ(joints.size(), 4 * n);
    ASSERT_EQ(weights.size(), 4 * n);
    ASSERT_EQ(positions.size(), 3 * n);
    ASSERT_EQ(normals.size(), 3 * n);
    ASSERT_EQ(colors.size(), 3 * n);
    for (size_t i = 0; i < n; ++i) {
        EXPECT_EQ(joints[4 * i], mesh.joint[i]) << i;
        EXPECT_EQ(weights[4 * i], 1.0) << i;
        for (size_t c = 1; c < 4; ++c) {
            EXPECT_EQ(joints[4 * i + c], 0.0) << i;
            EXPECT_EQ(weights[4 * i + c], 0.0) << i;
        }
        for (size_t c = 0; c < 3; ++c) {
            EXPECT_EQ(positions[3 * i + c], mesh.positions[i][int(c)]);
            EXPECT_NEAR(normals[3 * i + c], mesh.normals[i][int(c)], 1e-6);
            EXPECT_EQ(colors[3 * i + c], mesh.colors[i][int(c)]);
        }
    }
    const auto& position_accessor = model.accessors[size_t(primitive.attributes.at("POSITION"))];
    EXPECT_EQ(position_accessor.minValues, (std::vector<double>{-0.2f, 0.1f, -0.2f}));
    EXPECT_EQ(position_accessor.maxValues, (std::vector<double>{0.2f, 2.0f + 0.9f, 0.2f}));
    const auto indices = values(model, primitive.indices);
    ASSERT_EQ(indices.size(), 3 * mesh.triangles.size());
    for (size_t t = 0; t < mesh.triangles.size(); ++t)
        for (size_t c = 0; c < 3; ++c) EXPECT_EQ(indices[3 * t + c], mesh.triangles[t][c]);

    // The animation: the times, a rotation channel per joint and the root's translation.
    ASSERT_EQ(model.animations.size(), 1u);
    const tinygltf::Animation& gltf = model.animations[0];
    EXPECT_EQ(gltf.name, "tracking");
    EXPECT_EQ(gltf.channels.size(), 4u);
    for (int j = 0; j < 3; ++j) {
        const auto* channel = find_channel(gltf, j, "rotation");
        ASSERT_NE(channel, nullptr) << j;
        const tinygltf::AnimationSampler& sampler = gltf.samplers.at(size_t(channel->sampler));
        EXPECT_EQ(sampler.interpolation, "LINEAR");
        const auto times = values(model, sampler.input);
        ASSERT_EQ(times.size(), 3u);
        for (size_t k = 0; k < 3; ++k) EXPECT_EQ(times[k], float(animation.times[k]));
        EXPECT_EQ(model.accessors[size_t(sampler.input)].minValues, std::vector<double>{0.0});
        EXPECT_EQ(model.accessors[size_t(sampler.input)].maxValues, std::vector<double>{1.25});
        const auto rotations = values(model, sampler.output);
        ASSERT_EQ(rotations.size(), 12u);
        for (size_t k = 0; k < 3; ++k) {
            Eigen::Quaterniond expected = bend().rotations[k][size_t(j)];
            for (int c = 0; c < 4; ++c)
                EXPECT_NEAR(rotations[4 * k + size_t(c)], expected.coeffs()[c], 1e-6)
                    << "joint " << j << " frame " << k;
        }
    }
    EXPECT_EQ(find_channel(gltf, 1, "translation"), nullptr);
    const auto* channel = find_channel(gltf, 0, "translation");
    ASSERT_NE(channel, nullptr);
    const auto translations = values(model, gltf.samplers.at(size_t(channel->sampler)).output);
    ASSERT_EQ(translations.size(), 9u);
    for (size_t k = 0; k < 3; ++k)
        for (int c = 0; c < 3; ++c)
            EXPECT_EQ(translations[3 * k + size_t(c)], float(animation.root_translations[k][c]));

    // No target on the inverse-bind-matrix and animation views, a target on the vertex ones;
    // every view 4-byte aligned.
    const auto view_of = [&](int accessor) {
        return model.bufferViews[size_t(model.accessors[size_t(accessor)].bufferView)];
    };
    EXPECT_EQ(view_of(skin.inverseBindMatrices).target, 0);
    EXPECT_EQ(view_of(skin.inverseBindMatrices).byteStride, 0u);
    for (const auto& sampler : gltf.samplers) {
        EXPECT_EQ(view_of(sampler.input).target, 0);
        EXPECT_EQ(view_of(sampler.output).target, 0);
    }
    for (const auto& [name, accessor] : primitive.attributes)
        EXPECT_EQ(view_of(accessor).target, TINYGLTF_TARGET_ARRAY_BUFFER) << name;
    EXPECT_EQ(view_of(primitive.indices).target, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    for (const auto& view : model.bufferViews) EXPECT_EQ(view.byteOffset % 4, 0u);
}

TEST(GltfSkin, InverseBindMatricesOfARotatedChain) {
    TempDir dir("gltf_skin_rotated");
    SkinnedMesh mesh = chain();
    // The middle joint turned 90 degrees about z: the tip's rest global is a quarter turn at
    // (0,1,0) + Rz(90) (0,1,0) = (-1,1,0), whose inverse is Rz(-90) then (-1,-1,0).
    mesh.joints[1].rest_rotation = about_z(90);
    write_glb_skinned(dir.file("rotated.glb"), mesh);
    const tinygltf::Model model = load(dir.file("rotated.glb"));
    EXPECT_TRUE(model.animations.empty());
    const auto ibm = matrices(model, model.skins.at(0).inverseBindMatrices);
    ASSERT_EQ(ibm.size(), 3u);
    Eigen::Matrix4d expected = Eigen::Matrix4d::Identity();
    expected.topLeftCorner<3, 3>() = about_z(-90).toRotationMatrix();
    expected.col(3).head<3>() << -1, -1, 0;
    EXPECT_TRUE(ibm[2].isApprox(expected, 1e-6)) << ibm[2];
    expected.col(3).head<3>() << -1, 0, 0;  // the middle joint's: Rz(-90) (0,-1,0)
    EXPECT_TRUE(ibm[1].isApprox(expected, 1e-6)) << ibm[1];
    EXPECT_EQ(ibm[0], Eigen::Matrix4d::Identity());
    EXPECT_EQ(ibm[2].row(3), Eigen::RowVector4d(0, 0, 0, 1));
}

TEST(GltfSkin, TimesStartAtZeroAndManyJointsUseShorts) {
    TempDir dir("gltf_skin_times");
    SkinnedMesh mesh = chain();
    // 300 joints: JOINTS_0 no longer fits in bytes.
    for (int j = 3; j < 300; ++j) {
        SkinJoint joint;
        joint.parent = j - 1;
        joint.rest_translation = Eigen::Vector3d(0, 0.01, 0);
        mesh.joints.push_back(joint);
    }
    mesh.joint[0] = 299;
    SkinAnimation animation;
    animation.times = {1.7e9, 1.7e9 + 0.5};  // e.g. sensor timestamps
    animation.rotations.assign(2, std::vector<Eigen::Quaterniond>(300, about_z(10)));
    animation.root_translations.assign(2, Eigen::Vector3d::Zero());
    write_glb_skinned(dir.file("long.glb"), mesh, animation);
    const tinygltf::Model model = load(dir.file("long.glb"));
    ASSERT_EQ(model.animations.size(), 1u);
    EXPECT_EQ(model.animations[0].channels.size(), 301u);
    const auto times = values(model, model.animations[0].samplers.at(0).input);
    EXPECT_EQ(times, (std::vector<double>{0.0, 0.5}));
    const int joints = model.meshes.at(0).primitives.at(0).attributes.at("JOINTS_0");
    EXPECT_EQ(model.accessors[size_t(joints)].componentType,
              TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
    EXPECT_EQ(values(model, joints)[0], 299.0);
    EXPECT_EQ(values(model, joints)[4], 0.0);
}

TEST(GltfSkin, BadInputThrowsAndWritesNothing) {
    TempDir dir("gltf_skin_bad");
    const std::string path = dir.file("bad.glb");
    const auto expect_refused = [&](const SkinnedMesh& mesh, const SkinAnimation& animation,
                                    const std::string& what) {
        try {
            write_glb_skinned(path, mesh, animation);
            ADD_FAILURE() << what << ": no exception";
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
        } catch (const std::exception& e) {
            ADD_FAILURE() << what << ": " << e.what();
        }
        EXPECT_EQ(dir.entries(), 0u) << what;
    };
    const SkinnedMesh good = chain();
    const SkinAnimation moves = bend();
    {
        SkinnedMesh mesh = good;
        mesh.joints[1].parent = 2;
        expect_refused(mesh, moves, "parent not earlier");
        mesh.joints[1].parent = 1;
        expect_refused(mesh, moves, "own parent");
        mesh.joints[1].parent = -1;
        expect_refused(mesh, moves, "second root");
        mesh = good;
        mesh.joints[0].parent = 0;
        expect_refused(mesh, moves, "root with a parent");
        mesh = good;
        mesh.joints.clear();
        expect_refused(mesh, {}, "no joints");
        mesh = good;
        mesh.joints[2].rest_rotation.coeffs().setZero();
        expect_refused(mesh, moves, "zero rest rotation");
        mesh = good;
        mesh.joints[2].rest_translation.x() = NAN;
        expect_refused(mesh, moves, "non-finite rest translation");
    }
    {
        SkinnedMesh mesh = good;
        mesh.normals.pop_back();
        expect_refused(mesh, moves, "normals");
        mesh = good;
        mesh.colors.pop_back();
        expect_refused(mesh, moves, "colours");
        mesh = good;
        mesh.joint.pop_back();
        expect_refused(mesh, moves, "vertex joints");
        mesh = good;
        mesh.joint[5] = 3;
        expect_refused(mesh, moves, "vertex joint out of range");
        mesh = good;
        mesh.triangles[4][1] = uint32_t(mesh.positions.size());
        expect_refused(mesh, moves, "triangle index out of range");
        mesh = good;
        mesh.positions[2].y() = INFINITY;
        expect_refused(mesh, moves, "non-finite position");
        mesh = SkinnedMesh();
        mesh.joints = good.joints;
        expect_refused(mesh, {}, "no vertices");
    }
    {
        SkinAnimation animation = moves;
        animation.times.pop_back();
        expect_refused(good, animation, "times count");
        animation = moves;
        animation.root_translations.pop_back();
        expect_refused(good, animation, "translations count");
        animation = moves;
        animation.rotations[1].pop_back();
        expect_refused(good, animation, "rotations per frame");
        animation = moves;
        animation.times = {0.0, 0.6, 0.5};
        expect_refused(good, animation, "decreasing times");
        animation.times = {0.0, 0.5, 0.5};
        expect_refused(good, animation, "repeated times");
        animation.times = {0.0, 1e6, 1e6 + 0.01};  // the same once rounded to float
        expect_refused(good, animation, "times equal in float");
        animation = moves;
        animation.rotations[2][1].coeffs().setZero();
        expect_refused(good, animation, "zero rotation");
        animation = moves;
        animation.root_translations[0].z() = NAN;
        expect_refused(good, animation, "non-finite translation");
    }
    // A refused write leaves an earlier file as it was.
    write_glb_skinned(path, good, moves);
    const auto size = fs::file_size(path);
    SkinnedMesh mesh = good;
    mesh.joints[2].parent = 5;
    EXPECT_THROW(write_glb_skinned(path, mesh, moves), std::invalid_argument);
    EXPECT_EQ(fs::file_size(path), size);
    EXPECT_EQ(dir.entries(), 1u);
}
