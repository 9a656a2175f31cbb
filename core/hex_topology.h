// hex_topology.h: the fixed topology of one hexahedron as hexrefine uses it.
//
// Vertex order is VTK_HEXAHEDRON (= Exodus HEX8 = Gmsh type 5): bottom face 0-1-2-3
// counter-clockwise seen from +z, then 4-7 above them. Vertex i sits at the parametric
// corner kCorner[i]. Faces are numbered by axis and side (0:-x 1:+x 2:-y 3:+y 4:-z 5:+z),
// so the opposite face of f is f^1; their vertex loops are outward-oriented.
#pragma once

#include <array>
#include <cstdint>

namespace hexrefine {

inline constexpr int kCorner[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                      {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};

inline constexpr int kFace[6][4] = {{0, 4, 7, 3}, {1, 2, 6, 5}, {0, 1, 5, 4},
                                    {3, 7, 6, 2}, {0, 3, 2, 1}, {4, 5, 6, 7}};

// The 12 edges, as vertex pairs.
inline constexpr int kEdge[12][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}, {5, 6},
                                     {6, 7}, {7, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};

// Index of the corner with parametric coordinates (x,y,z) in {0,1}^3.
constexpr int cornerIndex(int x, int y, int z) {
    // Bottom loop 0,1,2,3 = (0,0),(1,0),(1,1),(0,1); top adds 4.
    return (z ? 4 : 0) + (y ? (x ? 2 : 3) : (x ? 1 : 0));
}

// Bit mask of the corners of face f.
constexpr uint8_t faceMask(int f) {
    return uint8_t((1u << kFace[f][0]) | (1u << kFace[f][1]) | (1u << kFace[f][2]) |
                   (1u << kFace[f][3]));
}

// Reordering that turns a negatively oriented hex into a positively oriented one with
// the same faces (reverses both loops).
inline constexpr int kFlipOrder[8] = {0, 3, 2, 1, 4, 7, 6, 5};

}  // namespace hexrefine
