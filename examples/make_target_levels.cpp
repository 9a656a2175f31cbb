// make_target_levels: write a target-level grid for `hexrefine refine --target-levels`.
//
// Target levels are an OpenVDB grid in base-cell index space: voxel (i,j,k) holds the
// level base cell (i,j,k) must reach. This one asks for level 1 in a ball and level 2
// in a thin shell inside it, on an N^3 grid.
//
//   make_target_levels OUT.vdb [N]
#include <openvdb/openvdb.h>

#include <cmath>
#include <cstdlib>
#include <iostream>

int main(int argc, char** argv) {
    if (argc < 2) {
        std::cerr << "usage: make_target_levels OUT.vdb [N]\n";
        return 2;
    }
    const int n = argc > 2 ? std::atoi(argv[2]) : 32;
    openvdb::initialize();
    auto grid = openvdb::Int32Grid::create(0);
    grid->setName("target_level");
    auto acc = grid->getAccessor();
    const double c = n / 2.0, ball = 0.4 * n, shell = 0.25 * n;
    for (int k = 0; k < n; ++k)
        for (int j = 0; j < n; ++j)
            for (int i = 0; i < n; ++i) {
                const double r = std::sqrt((i + .5 - c) * (i + .5 - c) + (j + .5 - c) * (j + .5 - c) + (k + .5 - c) * (k + .5 - c));
                if (std::abs(r - shell) < 1.0) acc.setValue(openvdb::Coord(i, j, k), 2);
                else if (r < ball) acc.setValue(openvdb::Coord(i, j, k), 1);
            }
    openvdb::io::File(argv[1]).write({grid});
    std::cout << "wrote " << argv[1] << ": " << grid->activeVoxelCount() << " marked cells of a " << n << "^3 grid\n";
    return 0;
}
