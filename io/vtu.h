// vtu.h: VTK XML unstructured grids (.vtu), written and read back.
//
// Writing streams the mesh in one pass as raw appended binary (UInt64 block headers,
// so files beyond 4 GiB work): Float64 points, Int32 or Int64 connectivity as the node
// count requires, VTK_HEXAHEDRON cells, and cell data `level`, `template` and
// `scaled_jacobian`. Field data records the base grid and the cells each level had to
// split so that
// `hexrefine check` can verify coverage from the file alone.
//
// Reading accepts what VTK and meshio write: appended raw or base64, inline binary
// (base64) or ascii, zlib-compressed or not, UInt32 or UInt64 headers, either byte order;
// one piece of hexahedra (or voxels). The XML is parsed in full, closing tags included,
// and every array must have exactly the length the piece's counts give: a cut-off or
// damaged file is an IoError naming what is wrong, never a partial mesh.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/comm.h"
#include "core/mesh.h"

namespace hexrefine::dist {
struct FePiece;
}

namespace hexrefine::io {

using Progress = std::function<void(double fraction)>;

using SplitCell = std::array<int32_t, 4>;  // (L, i, j, k): level-L cell (i,j,k) must be split

// Writes exactly `path`; wrap in an AtomicFile (io/atomic_file.h) for all-or-nothing.
// wholeDomain: the mesh fills its base grid's box (false for the hexes kept inside or
// outside a surface), recorded so that `check` knows which faces may be open.
// A piece of a distributed mesh (io/pvtu) also carries each node's and hex's id in the
// whole mesh, as point data GlobalNodeId and cell data GlobalCellId (Int64).
struct VtuGlobalIds {
    const BigVector<int64_t>* nodes = nullptr;
    const BigVector<int64_t>* hexes = nullptr;
};
void writeVtu(const std::string& path, const HexMesh& mesh, const BigVector<float>& scaledJacobian,
              const std::vector<SplitCell>& targets, const Progress& progress = {}, bool wholeDomain = true,
              const VtuGlobalIds* globalIds = nullptr);

// The same file for the whole FE model, streamed from the ranks' pieces
// (dist/joined_model.h): rank 0 writes `path` (read there only) while the others send
// their nodes and hexes window by window. The bytes are writeVtu's of the whole model.
// Collective; returns, on rank 0, the most bytes one window took.
int64_t writeVtuJoined(const std::string& path, const dist::FePiece& piece, const std::vector<SplitCell>& targets,
                       bool wholeDomain, Comm* comm, uint64_t window = uint64_t(1) << 18);

// The .pvtu that lists pieces written by writeVtu with global ids (file names relative
// to the .pvtu's folder), as ParaView opens it.
void writePvtu(const std::string& path, const std::vector<std::string>& pieces);

struct VtuContents {
    HexMesh mesh;  // nodes as exact keys: from the recorded lattice, or quantised
    bool hexrefineGrid = false;  // the file carries hexrefine's base grid and lattice
    bool wholeDomain = false;    // ... and the mesh fills that grid's box
    std::vector<SplitCell> targets;  // the refinement request, when recorded
    bool hasTargets = false;
    bool hasLevels = false;           // cell data level and template were stored (in mesh)
    BigVector<float> scaledJacobian;  // as stored, when present
    double maxSnapError = 0;  // largest distance of a point from its lattice key, in cells
    int64_t offLattice = 0;   // hexrefine grid: points not exactly at their key's position
    // Distance in units within which two points may be the same (0 on hexrefine's exact
    // lattice; for a foreign file, the rounding of its coordinates).
    double tolerance = 0;
};

VtuContents readVtu(const std::string& path);

}  // namespace hexrefine::io
