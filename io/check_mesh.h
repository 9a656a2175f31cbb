// check_mesh.h: `hexrefine check`: a .vtu mesh read back and put through every validator
// (conformity with hanging nodes, Jacobians, scaled Jacobian, the stored cell fields,
// coverage of the targets it records, volume): exactly on hexrefine's lattice, within
// the coordinates' rounding for another tool's file.
#pragma once

#include <ostream>
#include <string>

namespace hexrefine::io {

// Writes the verdict to `out`; returns 0 when the mesh passes, 1 when it does not (and
// `minSJ` > 0 is a required minimum scaled Jacobian). A file that cannot be read as a
// hex mesh is an InputError.
int checkMeshFile(const std::string& path, double minSJ, std::ostream& out);

}  // namespace hexrefine::io
