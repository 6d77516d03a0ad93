#pragma once
/// @brief Marching-cubes case tables (Lorensen & Cline 1987), generated at compile time.
///
/// Instead of the usual hand-typed 256 x 16 triangle table, the table is derived from the cube
/// itself: on each cube face, every maximal run of inside corners (value < 0) is cut off by one
/// directed segment; the segments chain into closed loops around the inside corners, and each
/// loop is fanned into triangles. Because an ambiguous face (inside corners on a diagonal) is
/// resolved from the face's own corner signs only ("inside corners are separated"), the two cubes
/// sharing a face always cut it the same way, so the surface is crack-free (the classic table's
/// ambiguous-face holes cannot occur). Triangles wind counter-clockwise seen from outside
/// (value >= 0), i.e. their normals point towards positive distance.
#include <array>
#include <cstdint>

namespace vscan::tsdf::mc {

/// Corner c of a cube sits at offset (c & 1, (c >> 1) & 1, (c >> 2) & 1) from its min corner.
inline constexpr int kCornerOffset[8][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0},
                                            {0, 0, 1}, {1, 0, 1}, {0, 1, 1}, {1, 1, 1}};

/// Edge e joins corners kEdgeCorners[e][0] (the lower one) and kEdgeCorners[e][1];
/// edges 0-3 run along x, 4-7 along y, 8-11 along z.
inline constexpr int kEdgeCorners[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                                            {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
[[nodiscard]] constexpr int edge_axis(int e) { return e / 4; }

/// Face corners in counter-clockwise order seen from outside the cube:
/// -x, +x, -y, +y, -z, +z.
inline constexpr int kFaceCorners[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                                           {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};

/// Most triangles any case produces (5, as in the classic table; checked when it is built).
inline constexpr int kMaxTriangles = 5;

struct CaseTable {
    /// triangles[c]: edge triples of case c (bit k of c set = corner k inside), -1 terminated.
    std::array<std::array<int8_t, 3 * kMaxTriangles + 1>, 256> triangles{};
    /// edges[c]: bit e set when edge e is cut in case c (the classic edgeTable).
    std::array<uint16_t, 256> edges{};
};

[[nodiscard]] constexpr int edge_between(int a, int b) {
    for (int e = 0; e < 12; ++e) {
        if ((kEdgeCorners[e][0] == a && kEdgeCorners[e][1] == b) ||
            (kEdgeCorners[e][0] == b && kEdgeCorners[e][1] == a)) {
            return e;
        }
    }
    return -1;
}

[[nodiscard]] constexpr CaseTable make_case_table() {
    CaseTable table;
    for (int config = 0; config < 256; ++config) {
        auto inside = [config](int corner) { return (config >> corner) & 1; };
        // next[e]: the edge that the loop reaches after edge e (each cut edge starts exactly one
        // segment on one of its two faces and ends one on the other: faces wind oppositely).
        int next[12] = {-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1};
        for (const auto& face : kFaceCorners) {
            for (int i = 0; i < 4; ++i) {
                if (inside(face[i]) || !inside(face[(i + 1) % 4])) continue;
                // A run of inside corners starts at i + 1: cut it off at its far end.
                int j = (i + 1) % 4;
                while (inside(face[(j + 1) % 4])) j = (j + 1) % 4;
                const int start = edge_between(face[i], face[(i + 1) % 4]);
                next[start] = edge_between(face[j], face[(j + 1) % 4]);
            }
        }
        uint16_t cut = 0;
        for (int e = 0; e < 12; ++e) {
            if (inside(kEdgeCorners[e][0]) != inside(kEdgeCorners[e][1])) cut |= uint16_t(1u << e);
        }
        table.edges[config] = cut;
        int n = 0;
        bool visited[12] = {};
        for (int e0 = 0; e0 < 12; ++e0) {
            if (next[e0] < 0 || visited[e0]) continue;
            int loop[12] = {};
            int len = 0;
            for (int e = e0; !visited[e]; e = next[e]) {
                visited[e] = true;
                loop[len++] = e;
            }
            for (int k = 1; k + 1 < len; ++k) {  // fan around the loop's first vertex
                if (n + 3 > 3 * kMaxTriangles) throw "marching cubes: kMaxTriangles too small";
                table.triangles[config][n++] = int8_t(loop[0]);
                table.triangles[config][n++] = int8_t(loop[k]);
                table.triangles[config][n++] = int8_t(loop[k + 1]);
            }
        }
        for (int k = n; k < 3 * kMaxTriangles + 1; ++k) table.triangles[config][k] = -1;
    }
    return table;
}

inline constexpr CaseTable kCaseTable = make_case_table();

}  // namespace vscan::tsdf::mc
