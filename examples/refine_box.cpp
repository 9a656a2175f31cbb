// refine_box: the library in a dozen lines. Refine a box of base cells to level 2,
// check the mesh, write it as VTU.
//
//   refine_box OUT.vtu
#include <iostream>

#include "core/refiner.h"
#include "core/validate.h"
#include "io/atomic_file.h"
#include "io/vtu.h"

int main(int argc, char** argv) {
    using namespace hexrefine;
    if (argc < 2) {
        std::cerr << "usage: refine_box OUT.vtu\n";
        return 2;
    }
    GridSpec grid;
    grid.dims = {16, 16, 16};
    grid.cellSize = 0.5;
    auto targets = std::make_shared<Int32Tree>(0);
    targets->fill(CoordBBox(Coord(6, 6, 6), Coord(9, 9, 9)), 2, true);  // cells 6..9 at level 2

    RefineOutput out = refine(grid, *targets, RefineOptions{});
    ValidationReport check = validateMesh(out.mesh, nullptr, &out.scaledJacobian);
    std::cout << out.mesh.hexCount() << " hexes\n" << formatValidation(check);

    io::AtomicFile file(argv[1]);  // appears whole or not at all
    io::writeVtu(file.tempPath(), out.mesh, out.scaledJacobian, {});
    file.commit();
    return check.ok() ? 0 : 1;
}
