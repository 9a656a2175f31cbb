// slice.h: a planar cut through the mesh, as an image.
//
// Image axes: for a plane normal to x, (y, z); to y, (x, z); to z, (x, y).
// Each hex crossing the plane x_a = value is cut along its 12 edges; the cut is a convex
// polygon, filled into the pixels whose centres it holds (the lowest hex index wins on a
// shared border, so the image is the same for any thread count). Pixels also record
// whether a hex border passes through them, for drawing the cells. Parallel over hexes.
#pragma once

#include <cstdint>
#include <vector>

#include "core/mesh.h"

namespace hexrefine {

struct SliceSpec {
    int axis = 2;        // 0:x 1:y 2:z, the plane's normal
    double value = 0;    // world coordinate of the plane
    int maxPixels = 2048;  // along the longer image side
};

struct SliceImage {
    int axis = 2, width = 0, height = 0;
    double value = 0;
    double u0 = 0, v0 = 0, pixel = 1;  // world position of pixel (0,0)'s corner, pixel size
    std::vector<int32_t> hex;          // row-major from (u0, v0); -1 where no hex
    std::vector<uint8_t> border;       // 1 where a hex border crosses the pixel
    std::vector<float> sdf;            // optional: the level set at each pixel centre
    std::vector<uint8_t> surface;      // optional: 1 where the zero level set crosses the pixel
};

SliceImage sliceMesh(const HexMesh& mesh, const SliceSpec& spec);

}  // namespace hexrefine
