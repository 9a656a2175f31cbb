// surface_mesh.h: triangle surfaces from STL (ascii and binary), OBJ, OFF and PLY
// (ascii and binary).
//
// Polygons are split into triangle fans; STL's unshared corners are welded by exact
// position. Coordinates are kept in double precision: georeferenced models sit at
// 1e6 and beyond, where a float's step is 0.06. A file that ends before its declared
// content, refers to missing vertices, holds no triangle or only triangles of zero
// area, lies in one plane (encloses no volume), or is not a regular file is an
// IoError that says so. Text files may start
// with a UTF-8 byte-order mark.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace hexrefine::io {

struct TriangleMesh {
    std::vector<std::array<double, 3>> points;
    std::vector<std::array<uint32_t, 3>> triangles;
};

// The largest coordinate magnitude read: beyond it the checks' products of three
// coordinate differences could overflow, and no model needs it.
constexpr double kMaxCoordinate = 1e15;

TriangleMesh readSurfaceMesh(const std::string& path);

bool isSurfaceMeshPath(const std::string& path);

}  // namespace hexrefine::io
