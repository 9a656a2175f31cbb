// job_pieces.cpp: every rank's own files, written from its part of the mesh alone (no
// gather): its piece of each .pvtu, and with --per-rank its file of each Exodus set.
#include <string>

#include "core/errors.h"
#include "dist/fe_piece.h"
#include "dist/piece.h"
#include "io/fe_writers.h"
#include "io/job_stages.h"
#include "io/paths.h"
#include "io/vtu.h"

namespace hexrefine::io::stage {

FeWriteInfo feWriteInfo(const JobSpec& s, const RunSummary& sum, const GridSpec& grid) {
    FeWriteInfo info;
    info.title = "hexrefine mesh of " + (s.input.empty() ? sum.targetSource : s.input);
    for (const auto& [k, v] : sum.notes) info.info.push_back(k + ": " + v);
    info.info.push_back("base grid " + std::to_string(grid.dims[0]) + "x" + std::to_string(grid.dims[1]) + "x" +
                        std::to_string(grid.dims[2]) + ", cell " + fmt(grid.cellSize) + ", origin " + fmt3(grid.origin) +
                        ", keep " + keepName(s.keep));
    return info;
}

bool isExodusPath(const std::string& path) {
    const std::string e = extensionOf(path);
    return e == ".exo" || e == ".e";
}

void writeRankFiles(const JobSpec& s, const JobInput& in, const Partition& part, const RefineOutput& out,
                    const RunSummary& sum, CommitGroup& files) {
    std::vector<std::string> pvtus, sets;
    for (const std::string& o : s.outputs) {
        if (extensionOf(o) == ".pvtu") pvtus.push_back(o);
        if (s.perRank && isExodusPath(o)) sets.push_back(o);
    }
    if (pvtus.empty() && sets.empty()) return;
    const int P = int(part.boxes.size());
    dist::MeshPiece piece = dist::pieceOf(out);
    std::vector<uint8_t> inside;
    if (s.keep != Keep::All || s.blocks == BlockMode::Region) {
        if (!in.levelSet) throw InternalError("inside test without a level set (refused before reading)");
        inside = insideAtCentroids(piece.mesh, *in.levelSet, in.lsScale);
    }
    if (!sets.empty()) {  // collective
        const dist::FePiece fe = dist::buildFePiece(part, piece, out.foreignIds, inside, s.keep, s.blocks);
        const FeWriteInfo info = feWriteInfo(s, sum, in.grid);
        for (const std::string& o : sets) writeExodus(files.add(rankFileName(o, part.rank, P)).tempPath(), fe.model, info, &fe.share);
    }
    if (!pvtus.empty()) {
        // One compaction: the kept hexes, and only the nodes they use (a rank owns some
        // nodes that only its neighbours' hexes use).
        std::vector<uint8_t> keep(piece.mesh.hexCount(), 1);
        if (s.keep != Keep::All)
            for (size_t h = 0; h < keep.size(); ++h) keep[h] = (s.keep == Keep::Inside) == (inside[h] != 0);
        piece = dist::keptPiece(piece, keep);
        const VtuGlobalIds ids{&piece.nodeIds, &piece.hexIds};
        for (const std::string& o : pvtus) {
            const std::string name = folderOf(o) + pieceName(o, part.rank, P);
            // A piece never fills the grid's box: its faces on the cut are open.
            writeVtu(files.add(name).tempPath(), piece.mesh, piece.scaledJacobian, {}, {}, false, &ids);
        }
    }
}

}  // namespace hexrefine::io::stage
