// slice_image.h: slice images a person can look at without a mesh viewer.
//
// .exr (OpenEXR, float channels): `level`, `template`, `quality` (scaled Jacobian), NaN
// outside the mesh, `sdf` (the level set, when there is one), plus R, G, B: colour by
// level, cell borders dark, the surface red. .png: the RGB picture alone (for
// documents). The image's up direction is the plane's second axis.
#pragma once

#include <string>

#include "core/mesh.h"
#include "core/slice.h"

namespace hexrefine::io {

// From the image alone (core/slice.h: its pixels carry their hex's fields).
void writeSliceExr(const std::string& path, const SliceImage& image);
void writeSlicePng(const std::string& path, const SliceImage& image);

}  // namespace hexrefine::io
