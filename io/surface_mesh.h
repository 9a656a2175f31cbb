// surface_mesh.h: triangle surfaces from STL (ascii and binary), OBJ, OFF and PLY
// (ascii and binary).
//
// Polygons are split into triangle fans; STL's unshared corners are welded by exact
// position. A file that ends before its declared content, refers to missing vertices
// or holds no triangle is an IoError that says so.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace hexrefine::io {

struct TriangleMesh {
    std::vector<std::array<float, 3>> points;
    std::vector<std::array<uint32_t, 3>> triangles;
};

TriangleMesh readSurfaceMesh(const std::string& path);

bool isSurfaceMeshPath(const std::string& path);

}  // namespace hexrefine::io
