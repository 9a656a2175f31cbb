// make_volumes: the example volumes, made with OpenVDB's own tools.
//
//   make_volumes OUT_DIR [VOXEL]
//
// (VOXEL, 0.01 by default, sets the resolution: 0.002 makes a sphere about 1,000 voxels
// across, for measuring large inputs.)
// writes OUT_DIR/sphere.vdb (createLevelSetSphere), torus.vdb (an analytic signed
// distance, sign-flood-filled), csg_part.vdb (a block with a boss, minus two bores:
// csgUnion / csgDifference of level sets) and density.vdb (a fog volume: two Gaussian
// blobs, for --feature-grid).
#include <openvdb/openvdb.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/SignedFloodFill.h>

#include <cmath>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <string>

using openvdb::Coord;
using openvdb::FloatGrid;
using openvdb::Vec3d;

namespace {

// A narrow-band level set sampled from a signed distance function over a box.
FloatGrid::Ptr levelSetOf(const std::function<double(const Vec3d&)>& sdf, Vec3d lo, Vec3d hi, double voxel,
                          double halfWidth = 3.0) {
    auto grid = FloatGrid::create(float(halfWidth * voxel));
    grid->setTransform(openvdb::math::Transform::createLinearTransform(voxel));
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    auto acc = grid->getAccessor();
    const Coord a = grid->transform().worldToIndexCellCentered(lo), b = grid->transform().worldToIndexCellCentered(hi);
    for (int k = a.z(); k <= b.z(); ++k)
        for (int j = a.y(); j <= b.y(); ++j)
            for (int i = a.x(); i <= b.x(); ++i) {
                const double d = sdf(grid->transform().indexToWorld(Coord(i, j, k)));
                if (std::abs(d) < halfWidth * voxel) acc.setValue(Coord(i, j, k), float(d));
            }
    openvdb::tools::signedFloodFill(grid->tree());
    return grid;
}

FloatGrid::Ptr box(Vec3d lo, Vec3d hi, double voxel) {
    std::vector<openvdb::Vec3s> corners;
    for (int c = 0; c < 8; ++c) corners.emplace_back(c & 1 ? hi.x() : lo.x(), c & 2 ? hi.y() : lo.y(), c & 4 ? hi.z() : lo.z());
    const std::vector<openvdb::Vec4I> faces = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                               {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    auto xf = openvdb::math::Transform::createLinearTransform(voxel);
    return openvdb::tools::meshToLevelSet<FloatGrid>(*xf, corners, std::vector<openvdb::Vec3I>{}, faces, 3.0f);
}

void write(const std::string& path, FloatGrid::Ptr g, const std::string& name) {
    g->setName(name);
    openvdb::io::File(path).write({g});
    std::cout << "wrote " << path << " (" << name << ", " << g->activeVoxelCount() << " voxels)\n";
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) {
        std::cerr << "usage: make_volumes OUT_DIR [VOXEL]\n";
        return 2;
    }
    const std::string dir = argv[1];
    openvdb::initialize();
    const double v = argc > 2 ? std::atof(argv[2]) : 0.01;
    if (!(v >= 1e-4 && v <= 0.1)) {
        std::cerr << "make_volumes: VOXEL must lie in [0.0001, 0.1]\n";
        return 2;
    }

    write(dir + "/sphere.vdb", openvdb::tools::createLevelSetSphere<FloatGrid>(1.0f, openvdb::Vec3f(0), float(v)), "sphere");

    const double R = 1.0, r = 0.3;
    write(dir + "/torus.vdb",
          levelSetOf([&](const Vec3d& p) { return std::hypot(std::hypot(p.x(), p.z()) - R, p.y()) - r; },
                     Vec3d(-1.4, -0.4, -1.4), Vec3d(1.4, 0.4, 1.4), v),
          "torus");

    // A block with a round boss on top, two bores through it.
    auto part = box(Vec3d(-1.0, -0.6, -0.25), Vec3d(1.0, 0.6, 0.25), v);
    auto boss = openvdb::tools::createLevelSetSphere<FloatGrid>(0.45f, openvdb::Vec3f(0, 0, 0.25f), float(v));
    openvdb::tools::csgUnion(*part, *boss);
    for (double x : {-0.6, 0.6}) {
        auto bore = levelSetOf([&](const Vec3d& p) { return std::hypot(p.x() - x, p.y()) - 0.18; },
                               Vec3d(x - 0.3, -0.3, -0.5), Vec3d(x + 0.3, 0.3, 0.8), v);
        openvdb::tools::csgDifference(*part, *bore);
    }
    write(dir + "/csg_part.vdb", part, "part");

    // A fog volume: two Gaussian blobs of "density" in [0, 1].
    auto fog = FloatGrid::create(0.f);
    fog->setTransform(openvdb::math::Transform::createLinearTransform(0.05));
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    auto acc = fog->getAccessor();
    for (int k = -30; k <= 30; ++k)
        for (int j = -30; j <= 30; ++j)
            for (int i = -40; i <= 40; ++i) {
                const Vec3d p = fog->transform().indexToWorld(Coord(i, j, k));
                const double a = std::exp(-((p - Vec3d(-0.8, 0, 0)).lengthSqr()) / 0.3);
                const double b = std::exp(-((p - Vec3d(0.9, 0.2, 0)).lengthSqr()) / 0.08);
                const double d = std::max(a, b);
                if (d > 0.05) acc.setValue(Coord(i, j, k), float(d));
            }
    write(dir + "/density.vdb", fog, "density");
    return 0;
}
