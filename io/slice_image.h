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

void writeSliceExr(const std::string& path, const SliceImage& image, const HexMesh& mesh, const BigVector<float>& sj);
void writeSlicePng(const std::string& path, const SliceImage& image, const HexMesh& mesh, const BigVector<float>& sj);

}  // namespace hexrefine::io
