// slice.h: a planar cut through the mesh, as an image.
//
// Image axes: for a plane normal to x, (y, z); to y, (x, z); to z, (x, y).
// Each hex crossing the plane x_a = value is cut along its 12 edges; the cut is a convex
// polygon, filled into the pixels whose centres it holds (the lowest hex id wins on a
// shared border, so the image is the same for any thread count). Pixels also record
// whether a hex border passes through them, for drawing the cells. Parallel over hexes.
// The frame depends on the grid and the finest level drawn only, so ranks can each draw
// their own hexes into the same frame and rank 0 merges them (dist/join: joinSliceOnRoot):
// per pixel the lowest id, the borders or'ed, exactly the image of the whole mesh.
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
    // Per pixel, row-major from (u0, v0): the hex that holds its centre (its id; -1 where
    // none) and that hex's level, template and scaled Jacobian.
    std::vector<int64_t> hex;
    std::vector<uint8_t> level, tmpl;
    std::vector<float> quality;
    std::vector<uint8_t> border;       // 1 where a hex border crosses the pixel
    std::vector<float> sdf;            // optional: the level set at each pixel centre
    std::vector<uint8_t> surface;      // optional: 1 where the zero level set crosses the pixel
    size_t pixels() const { return size_t(width) * size_t(height); }
    void clearPixels() {  // no hex drawn anywhere
        hex.assign(pixels(), -1);
        level.assign(pixels(), 0);
        tmpl.assign(pixels(), 0);
        quality.assign(pixels(), 0.f);
        border.assign(pixels(), 0);
    }
};

// The deepest level among a mesh's hexes (0 for none).
int finestLevel(const HexMesh& mesh);

// The frame of a slice of `grid` (its per-pixel arrays empty): pixels of an eighth of the
// finest cell drawn (finestLevel: the deepest level among all the hexes to be drawn, on
// every rank), no more than maxPixels along a side. InputError if the plane misses the
// grid.
SliceImage sliceFrame(const GridSpec& grid, int unitShift, const SliceSpec& spec, int finestLevel);
// Draws the mesh's hexes into a frame (which gets its per-pixel arrays). `ids`: each
// hex's id in the whole model, ascending with the index (null: the index itself).
void drawSlice(SliceImage& img, const HexMesh& mesh, const BigVector<float>& sj, const BigVector<int64_t>* ids);
// Both, for a whole mesh.
SliceImage sliceMesh(const HexMesh& mesh, const BigVector<float>& sj, const SliceSpec& spec);

}  // namespace hexrefine
