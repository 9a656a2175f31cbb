#include "dist/validate_parts.h"

#include <algorithm>

#include "core/errors.h"
#include "dist/cut_faces.h"
#include "dist/piece.h"

namespace hexrefine::dist {

ValidationReport validateParts(const Partition& part, const RefineOutput& out, ValidateOptions options) {
    if (!part.distributed()) return validate(out.mesh, options);
    Comm& comm = *part.comm;
    const MeshPiece piece = pieceOf(out);
    const BigVector<uint8_t> sharing = nodeSharing(part, piece, out.foreignIds);
    const std::vector<CutFace> cut = matchCutFaces(part, piece, sharing, [](size_t) { return true; });
    std::vector<std::pair<uint32_t, uint8_t>> across;
    for (const CutFace& c : cut)
        if (c.across >= 0) across.push_back({c.hex, c.face});
    std::sort(across.begin(), across.end());
    options.acrossCut = &across;
    options.hexIds = &piece.hexIds;
    if (options.sj) options.sj = &piece.scaledJacobian;
    ValidationReport r = validate(piece.mesh, options);

    // Unused nodes: an owned node no hex here uses may be used by another rank's.
    const HexMesh& m = piece.mesh;
    std::vector<uint8_t> used(m.nodes.size(), 0);
    for (const auto& hex : m.hexes)
        for (uint32_t n : hex) used[n] = 1;
    int64_t usedElsewhere = 0;
    for (size_t n = 0; n < used.size(); ++n) usedElsewhere += !used[n] && (sharing[n] & kUsedElsewhere);

    // Counts summed; quality and volume exactly; problems gathered by rank.
    std::vector<int64_t> c = {int64_t(m.hexCount()), int64_t(out.mesh.nodes.size()), r.duplicateNodes,
                              r.unusedNodes - usedElsewhere, r.degenerateHexes, r.boundaryFaces, r.unmatchedInteriorFaces,
                              r.overSharedFaces, r.misorientedFaces, r.hangingFaces, r.invertedHexes, r.oversizedHexes,
                              r.sjMismatches, r.levelMismatches, r.coverageViolations};
    comm.sum(c);
    size_t k = 0;
    for (int64_t* f : {&r.hexes, &r.nodes, &r.duplicateNodes, &r.unusedNodes, &r.degenerateHexes, &r.boundaryFaces,
                       &r.unmatchedInteriorFaces, &r.overSharedFaces, &r.misorientedFaces, &r.hangingFaces,
                       &r.invertedHexes, &r.oversizedHexes, &r.sjMismatches, &r.levelMismatches, &r.coverageViolations})
        *f = c[k++];
    Bytes mine;
    put(mine, r.qualitySums);
    put(mine, r.volume12);
    for (const std::string& p : r.problems) {
        put(mine, uint32_t(p.size()));
        mine.insert(mine.end(), p.begin(), p.end());
    }
    const std::vector<Bytes> all = comm.gather(std::move(mine), 0);
    if (part.rank != 0) return r;  // incomplete: rank 0 has the figures
    QualitySums q;
    ExactSum volume;
    std::vector<std::string> problems;
    for (const Bytes& b : all) {
        Reader rd(b);
        q.add(rd.get<QualitySums>());
        volume.add(rd.get<ExactSum>());
        while (!rd.done()) {
            const uint32_t n = rd.get<uint32_t>();
            const Bytes text = rd.bytes(n);
            if (problems.size() < kProblemsListed) problems.emplace_back(text.begin(), text.end());
        }
    }
    r.qualitySums = q;
    r.quality = q.stats();
    r.volume12 = volume;
    setVolumes(r, out.mesh.grid, out.mesh.unitShift);
    r.problems = problems;
    return r;
}

}  // namespace hexrefine::dist
