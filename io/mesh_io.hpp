#pragma once
/// @brief Mesh files: binary PLY (positions, normals, colours), glTF 2.0 binary (.glb), and
/// reading PLY / OBJ / OFF through OpenMesh. Writers are atomic.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "io/mesh.hpp"

namespace vscan {

/// @brief An indexed triangle mesh held in flat arrays elsewhere: 3 floats of position and of
/// normal and 3 bytes of colour per vertex, 3 vertex indices per triangle. Marching cubes makes
/// its mesh in this form (tsdf::MeshArrays), and the writers take it as it is, so a scan's mesh
/// reaches its files without an OpenMesh copy (whose half-edges cost several times the arrays).
struct MeshView {
    const float* positions = nullptr;
    const float* normals = nullptr;
    const uint8_t* colors = nullptr;
    const uint32_t* indices = nullptr;
    size_t vertices = 0, triangles = 0;
};

void write_ply(const std::string& path, const TriMesh& mesh);
/// Binary PLY of the view, written to disk in pieces (no buffer of the whole file).
void write_ply(const std::string& path, const MeshView& mesh);
/// glTF 2.0 binary: POSITION (with min/max), NORMAL (unit), COLOR_0 (normalised unsigned byte);
/// passes the Khronos glTF-Validator without errors or warnings. A mesh with no faces is written
/// as POINTS.
void write_glb(const std::string& path, const TriMesh& mesh);
void write_glb(const std::string& path, const MeshView& mesh);
/// write_glb plus one morph target per frame (the frame's vertex positions, in `mesh`'s vertex
/// order, as displacements from `mesh`) and an animation "deformation" that blends from target
/// to target at `times` (seconds, increasing): plays in glTF viewers. A mesh without faces is
/// written still (write_glb). Positions only: normals are not morphed. Throws
/// std::invalid_argument naming the file on a frame of another vertex count or bad times.
void write_glb_animation(const std::string& path, const TriMesh& mesh,
                         const std::vector<std::vector<Eigen::Vector3f>>& frames,
                         const std::vector<double>& times);
/// The extension of `path` in lower case, with its dot (".ply"; empty when none).
[[nodiscard]] std::string lowercase_extension(const std::string& path);
/// Picks the writer from the extension (.ply, .glb, .obj, .off); throws on an unknown one.
void write_mesh(const std::string& path, const TriMesh& mesh);

/// Reads .ply, .obj, .off (and .glb written by write_glb); keeps normals and colours when
/// present. Throws std::runtime_error naming the file when missing or unreadable.
TriMesh read_mesh(const std::string& path);

}  // namespace vscan
