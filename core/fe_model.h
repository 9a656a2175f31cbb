// fe_model.h: the mesh as a simulation code wants it.
//
// The kept hexes (all, or those inside or outside a level set, decided at each hex's
// centroid: the stair-stepped solid overlay-grid meshers start from), ordered by element
// block (one per level, or inside/outside), nodes renumbered in their original order,
// and node sets and side sets for the six domain faces, for the kept region's cut
// surface and for its whole boundary.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/mesh.h"

namespace hexrefine {

enum class Keep { All, Inside, Outside };
enum class BlockMode { Level, Region };

struct ElementBlock {
    int id = 0;
    std::string name;
    uint64_t begin = 0, count = 0;  // hexes [begin, begin + count)
};

struct SideSet {
    int id = 0;
    std::string name;
    std::vector<std::pair<uint32_t, uint8_t>> sides;  // (hex, local face 0:-x 1:+x 2:-y 3:+y 4:-z 5:+z)
};

struct NodeSet {
    int id = 0;
    std::string name;
    std::vector<uint32_t> nodes;
};

struct FeModel {
    HexMesh mesh;
    BigVector<float> scaledJacobian;
    std::vector<ElementBlock> blocks;
    std::vector<SideSet> sideSets;
    std::vector<NodeSet> nodeSets;
};

// inside: per hex, 1 inside the level set, 0 outside; empty when there is none (then
// only Keep::All and BlockMode::Level make sense).
FeModel buildFeModel(const HexMesh& mesh, const BigVector<float>& sj, const std::vector<uint8_t>& inside,
                     Keep keep, BlockMode blocks);

// The same model from a refined mesh given up (moved in): each of its arrays is freed as
// soon as it is copied, so the model reuses that memory and the peak is about the
// refined mesh plus the largest kept array, not both meshes. `mesh` and `sj` are empty
// afterwards.
FeModel buildFeModel(HexMesh&& mesh, BigVector<float>&& sj, const std::vector<uint8_t>& inside, Keep keep,
                     BlockMode blocks);

// One rank's part of the model (dist/fe_piece.h) differs from a whole mesh's in what the
// other ranks know: which blocks the whole model has (each piece lists them all, empty or
// not, so that block ids agree across files) and which kept faces on the rank's cut are
// on the kept region's surface because the hex across, on another rank, is dropped. A
// piece may keep no hex. The model's order is returned for the caller's id maps.
struct FePieceContext {
    std::vector<uint8_t> blocks;                            // per block (id - 1): 1 if the whole model has it
    std::vector<std::pair<uint32_t, uint8_t>> cutSurface;  // (mesh hex, local face)
    // Optional, per mesh node: nonzero where a kept hex uses it (the caller has it made;
    // a pass over every hex's corners not made twice).
    const BigVector<uint8_t>* used = nullptr;
    // Out: model hex/node i is mesh hex/node [i]; with sameHexes, model hex i is mesh hex
    // i (every hex kept, in block order) and hexOrder is left empty: no copy of the identity.
    BigVector<uint32_t> hexOrder, nodeOrder;
    bool sameHexes = false;
};
FeModel buildFeModelPiece(const HexMesh& mesh, const BigVector<float>& sj, const std::vector<uint8_t>& inside,
                          Keep keep, BlockMode blocks, FePieceContext& piece);
// The same, freeing each of the mesh's arrays once copied (as the serial buildFeModel).
FeModel buildFeModelPiece(HexMesh&& mesh, BigVector<float>&& sj, const std::vector<uint8_t>& inside, Keep keep,
                          BlockMode blocks, FePieceContext& piece);

const char* keepName(Keep k);

// Edges of the kept region's boundary where kept hexes meet along the edge only (four
// boundary faces share it instead of two): legal in a conformal mesh, but a solver's
// contact search or a remesher may trip on them. `where` is one of them (the model's
// node ids).
struct NonManifoldEdges {
    uint64_t count = 0;
    uint32_t where[2] = {0, 0};
};
NonManifoldEdges nonManifoldEdges(const FeModel& model);

}  // namespace hexrefine
