// face_table.h: every hex face of a mesh, grouped by the faces they match.
//
// Faces are bucketed by their smallest node id, so building the table is two parallel
// passes over the hexes and one sort per (small) bucket, ~24 bytes per hex face; no
// global hash. The validator uses it for conformity, the FE model for boundary faces.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "core/mesh.h"

namespace hexrefine {

struct FaceEntry {
    uint32_t o[3];       // the face's other three nodes, sorted
    uint8_t succ, pred;  // positions in o of the loop neighbours of the smallest node
    uint8_t face;        // local face (0:-x 1:+x 2:-y 3:+y 4:-z 5:+z)
    uint32_t hex;
};

class FaceTable {
public:
    // Hexes that repeat a node are skipped (and counted).
    explicit FaceTable(const HexMesh& mesh);

    int64_t degenerateHexes() const { return degenerate_; }

    // Calls fn(smallestNode, group, size) for each set of coinciding faces, in parallel
    // over buckets; a group of size 1 is a face with a single hex.
    void forEachGroup(const std::function<void(uint32_t, const FaceEntry*, size_t)>& fn) const;

private:
    BigVector<uint64_t> start_;  // bucket n holds entries [start_[n], start_[n + 1])
    BigVector<FaceEntry> entries_;  // sized without a zero fill: every entry is written
    int64_t degenerate_ = 0;
};

// Faces used by exactly one hex, as (hex, local face), sorted.
std::vector<std::pair<uint32_t, uint8_t>> boundaryFaces(const HexMesh& mesh);

// Boundary faces that another boundary face touches: a node of it, or its centre, lies on
// the face's edge or inside it without being one of its corners. A conformal mesh has
// none whatever its domain (its faces meet only in shared edges and corners), so this
// finds hanging nodes and T-junctions without knowing the domain: a hex split 1-to-8
// beside an unsplit one leaves the coarse face with the fine faces' nodes on it.
struct FaceContact {
    uint32_t face;   // index into the boundary face list
    uint32_t other;  // the node, or the index of the face whose centre it is
    bool centre;
    bool onEdge;     // on an edge of the face, else inside it
};
struct ContactSearch {
    int64_t faces = 0;               // boundary faces that are touched
    std::vector<FaceContact> first;  // one contact of each of the first few, by face index
};
// `tolerance` in units: 0 for exact lattice keys (exact integer tests), else the distance
// within which a point counts as on a face (keys snapped from floating-point points).
ContactSearch findBoundaryContacts(const HexMesh& mesh, const std::vector<std::pair<uint32_t, uint8_t>>& faces,
                                   double tolerance, size_t keep);

}  // namespace hexrefine
