// fe_writers.h: the FE model in the formats simulation codes read.
//
// - Exodus II (.exo, .e) through the Exodus library, netCDF-4 storage: coordinates, one HEX8 block per
//   element block, node sets and side sets with their names, element variables `level`,
//   `template` and `scaled_jacobian`, QA and info records; for a per-rank set, the
//   Nemesis I maps too.
// - Gmsh .msh 4.1 (binary): one volume entity and physical group per block, one physical
//   group per side set; each boundary quad (type 3) written once, in the surface entity of
//   exactly the side sets it belongs to, which is in each of their groups.
// - Abaqus .inp: C3D8 elements with one element set per block, node sets, and element
//   surfaces for the side sets.
// Each writes exactly `path` (wrap it in an AtomicFile for all-or-nothing), streaming from
// the model with working memory of one coordinate or one block at a time.
#pragma once

#include <string>
#include <vector>

#include "core/fe_model.h"

#include "core/comm.h"

namespace hexrefine::dist {
struct FeShare;
struct FePiece;
}

namespace hexrefine::io {

struct FeWriteInfo {
    std::string title = "hexrefine mesh";
    std::vector<std::string> info;  // free text (command line, inputs)
    // Items per partial Exodus write, and per window of a file streamed from the ranks
    // (tests make it small).
    uint64_t writeChunk = uint64_t(1) << 18;
    // A joined file of this many nodes or hexes or more stores 64-bit ids (tests lower it
    // to take that path with a small mesh).
    int64_t wideFrom = int64_t(1) << 31;
};

// With `share`, the file is one rank's of a per-rank set (Nemesis I, as SEACAS writes
// base.e.P.r): it adds the node and element id maps into the whole model, the whole
// model's sizes, the rank's internal and border nodes and elements, and its node and
// element communication maps.
void writeExodus(const std::string& path, const FeModel& model, const FeWriteInfo& info,
                 const dist::FeShare* share = nullptr);
// One file of the whole model, streamed from the ranks' pieces (dist/fe_piece.h): rank 0
// writes `path` (read there only) while every rank sends its nodes and hexes window by
// window (dist/ordered_gather.h), so that no rank holds more than its piece and a window
// of chunk items. The bytes are those writeExodus gives for the whole model in memory,
// for any number of ranks (the same partial writes in the same order). Past 2^31 nodes
// or hexes the file and its ids are 64-bit. Collective. Returns, on rank 0, the most
// bytes one window took there.
int64_t writeExodusJoined(const std::string& path, const dist::FePiece& piece, const FeWriteInfo& info, Comm* comm);
void writeGmsh(const std::string& path, const FeModel& model, const FeWriteInfo& info);
// The same .msh streamed from the ranks' pieces (collective); the surface entities and
// the boxes come from reductions over the ranks.
int64_t writeGmshJoined(const std::string& path, const dist::FePiece& piece, const FeWriteInfo& info, Comm* comm);
void writeAbaqus(const std::string& path, const FeModel& model, const FeWriteInfo& info);
// The same .inp streamed from the ranks' pieces, as writeExodusJoined (same bytes as
// writeAbaqus of the whole model; collective).
int64_t writeAbaqusJoined(const std::string& path, const dist::FePiece& piece, const FeWriteInfo& info, Comm* comm);

// Local face (0:-x 1:+x 2:-y 3:+y 4:-z 5:+z) to each format's face number.
int exodusSide(int face);
int abaqusFace(int face);

}  // namespace hexrefine::io
