// job_pieces.cpp: every rank's own files, written from its part of the mesh alone (no
// gather): its piece of each .pvtu, and with --per-rank its file of each Exodus set; and
// when those are all the outputs, the run's summary from the parts by reductions.
#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <string>

#include "core/cell_quality.h"
#include "core/errors.h"
#include "core/slice.h"
#include "core/validate.h"
#include "dist/fe_piece.h"
#include "dist/join.h"
#include "dist/piece.h"
#include "io/fe_writers.h"
#include "io/job_stages.h"
#include "io/paths.h"
#include "io/slice_image.h"
#include "io/vdb_io.h"
#include "io/vtu.h"

namespace hexrefine::io::stage {

FeWriteInfo feWriteInfo(const JobSpec& s, const RunSummary& sum, const GridSpec& grid) {
    FeWriteInfo info;
    // Test-only: small partial writes, so that a small mesh takes many of them.
    if (const char* c = std::getenv("HEXREFINE_WRITE_CHUNK")) info.writeChunk = std::max(1ull, std::strtoull(c, nullptr, 10));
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

bool isStreamed(const JobSpec& s, const std::string& o) {
    // Everything but a rank's own files (.pvtu pieces, --per-rank Exodus sets).
    return extensionOf(o) != ".pvtu" && !(isExodusPath(o) && s.perRank);
}

bool writesFromWholeMesh(const JobSpec& s, bool distributed) {
    if (distributed) return false;
    for (const std::string& o : s.outputs)
        if (isStreamed(s, o)) return true;
    return false;
}

SliceSpec sliceSpecOf(const JobSpec& s, const GridSpec& grid) {
    if (s.slice) return *s.slice;
    SliceSpec sl;
    sl.value = grid.origin[2] + 0.5 * double(grid.dims[2]) * grid.cellSize;
    return sl;
}

namespace {

// The slice of the whole FE model on rank 0, from every rank's piece (collective).
SliceImage slicedPieces(const JobSpec& s, const JobInput& in, const Partition& part, const dist::FePiece& fe) {
    const HexMesh& mesh = fe.model.mesh;
    int finest = finestLevel(mesh);
    if (part.distributed()) finest = int(part.comm->max(int64_t(finest)));
    SliceImage img = sliceFrame(in.grid, mesh.unitShift, sliceSpecOf(s, in.grid), finest);
    // The level set where the image samples it: the plane, over the image's extent (the
    // same frame on every rank).
    const int a = img.axis, ua = a == 0 ? 1 : 0, va = a == 2 ? 1 : 2;
    WorldBox plane;
    plane.lo[size_t(a)] = plane.hi[size_t(a)] = img.value;
    plane.lo[size_t(ua)] = img.u0;
    plane.hi[size_t(ua)] = img.u0 + double(img.width) * img.pixel;
    plane.lo[size_t(va)] = img.v0;
    plane.hi[size_t(va)] = img.v0 + double(img.height) * img.pixel;
    drawSlice(img, mesh, fe.model.scaledJacobian, &fe.share.hexIds);
    dist::joinSliceOnRoot(part, img);
    const openvdb::FloatGrid::Ptr ls = levelSetOverAll(in, &plane, part.rank == 0);  // collective
    if (part.rank != 0) return img;
    if (ls) overlaySurface(img, *ls, in.lsScale);
    return img;
}

}  // namespace

int64_t writeStreamedOutputs(const JobSpec& s, const JobInput& in, const Partition& part, const dist::FePiece& fe,
                             const FeWriteInfo& info, const VdbSources& vdb, CommitGroup& files, JobLog& log) {
    Comm* comm = part.distributed() ? part.comm : nullptr;
    const RefinementTargets& targets = in.targets;
    int64_t window = 0;
    std::optional<SliceImage> slice;  // made once for .exr and .png alike
    for (const std::string& o : s.outputs) {
        if (!isStreamed(s, o)) continue;
        const auto t0 = Clock::now();
        log.cpuMark = processCpuSeconds();
        const std::string tmp = part.rank == 0 ? files.add(o).tempPath() : std::string();
        injectFault(comm, "output");  // tests: rank 0's temporary exists
        try {
            const std::string e = extensionOf(o);
            if (e == ".vdb") {  // from rank 0's grids alone
                if (part.rank == 0) writeRefinementVdb(tmp, in.grid, targets, vdb.artifacts, vdb.lowCells);
                log.phase("write " + o, t0);
                continue;
            }
            if (e == ".exr" || e == ".png") {
                if (!slice) slice = slicedPieces(s, in, part, fe);
                if (part.rank == 0 && e == ".exr") writeSliceExr(tmp, *slice);
                else if (part.rank == 0) writeSlicePng(tmp, *slice);
                log.phase("write " + o, t0);
                continue;
            }
            const int64_t w = isExodusPath(o) ? writeExodusJoined(tmp, fe, info, comm)
                              : e == ".inp"   ? writeAbaqusJoined(tmp, fe, info, comm)
                              : e == ".msh"   ? writeGmshJoined(tmp, fe, info, comm)
                                              : writeVtuJoined(tmp, fe, splitRecords(targets), s.keep == Keep::All, comm,
                                                               info.writeChunk);
            window = std::max(window, w);
        } catch (const IoError& err) {  // name the file the user asked for, not its temporary
            std::string m = err.what();
            for (size_t at; !tmp.empty() && (at = m.find(tmp)) != std::string::npos;) m.replace(at, tmp.size(), o);
            throw IoError(m);
        }
        log.phase("write " + o, t0);
    }
    return window;
}

std::optional<dist::FePiece> writeRankFiles(const JobSpec& s, const JobInput& in, const Partition& part,
                                            RefineOutput& out, const RunSummary& sum, CommitGroup& files,
                                            bool wantFe, std::vector<std::pair<int64_t, float>>* lowCells, JobLog& log) {
    std::vector<std::string> pvtus, sets;
    for (const std::string& o : s.outputs) {
        if (extensionOf(o) == ".pvtu") pvtus.push_back(o);
        if (s.perRank && isExodusPath(o)) sets.push_back(o);
    }
    std::optional<dist::FePiece> fe;
    if (pvtus.empty() && sets.empty() && !wantFe && !lowCells) return fe;
    const int P = int(part.boxes.size());
    auto t0 = Clock::now();
    log.cpuMark = processCpuSeconds();
    // With no join to follow, the piece takes the part's arrays over: only its levels and
    // templates are read after this (summarizeParts).
    dist::MeshPiece piece = wantFe ? dist::pieceOf(std::move(out)) : dist::pieceOf(out);
    if (lowCells) *lowCells = lowQualityCells(piece.mesh, piece.scaledJacobian, in.grid.dims, part.owned());
    log.phase("rank's piece", t0);
    std::vector<uint8_t> inside;
    if (s.keep != Keep::All || s.blocks == BlockMode::Region) {
        t0 = Clock::now();
        // Every centroid of the piece lies in the rank's box: only that part is read.
        WorldBox box;
        for (size_t a = 0; a < 3; ++a) {
            box.lo[a] = in.grid.origin[a] + double(part.owned().lo[a]) * in.grid.cellSize;
            box.hi[a] = in.grid.origin[a] + double(part.owned().hi[a]) * in.grid.cellSize;
        }
        const openvdb::FloatGrid::Ptr ls = levelSetOverAll(in, &box, piece.mesh.hexCount() > 0);  // collective
        if (piece.mesh.hexCount() && !ls) throw InternalError("inside test without a level set (refused before reading)");
        if (ls) inside = insideAtCentroids(piece.mesh, *ls, in.lsScale);
        log.phase("inside test", t0);
    }
    if (!sets.empty() || wantFe) {  // collective
        t0 = Clock::now();
        // The .pvtu pieces below read the piece; otherwise the model takes its mesh over.
        // Communication maps for the per-rank Exodus files only.
        const bool maps = !sets.empty();
        fe = pvtus.empty() ? dist::buildFePiece(part, std::move(piece), out.foreignIds, inside, s.keep, s.blocks, maps)
                           : dist::buildFePiece(part, piece, out.foreignIds, inside, s.keep, s.blocks, maps);
        log.phase("rank's FE piece", t0);
        const FeWriteInfo info = feWriteInfo(s, sum, in.grid);
        for (const std::string& o : sets) {
            t0 = Clock::now();
            writeExodus(files.add(rankFileName(o, part.rank, P)).tempPath(), fe->model, info, &fe->share);
            log.phase("write the rank's " + o, t0);
        }
    }
    if (!pvtus.empty()) {
        // One compaction: the kept hexes, and only the nodes they use (a rank owns some
        // nodes that only its neighbours' hexes use).
        std::vector<uint8_t> keep(piece.mesh.hexCount(), 1);
        if (s.keep != Keep::All)
            for (size_t h = 0; h < keep.size(); ++h) keep[h] = (s.keep == Keep::Inside) == (inside[h] != 0);
        piece = dist::keptPiece(piece, keep);
        const VtuGlobalIds ids{&piece.nodeIds, &piece.hexIds};
        t0 = Clock::now();
        for (const std::string& o : pvtus) {
            const std::string name = folderOf(o) + pieceName(o, part.rank, P);
            // A piece never fills the grid's box: its faces on the cut are open.
            writeVtu(files.add(name).tempPath(), piece.mesh, piece.scaledJacobian, {}, {}, false, &ids);
        }
        log.phase("write the rank's .pvtu pieces", t0);
    }
    return fe;
}

std::string nonManifoldWarning(int64_t count, const std::array<double, 3>& a, const std::array<double, 3>& b) {
    return "the kept region has " + std::to_string(count) + " non-manifold edges, where kept hexes meet along an "
           "edge only (e.g. " + fmt3(a) + " to " + fmt3(b) + "); solvers accept them, contact searches and remeshers may not";
}

void summarizeParts(const JobSpec& s, const Partition& part, const RefineOutput& out, const dist::FePiece& fe,
                    JobLog& log) {
    RunSummary& sum = log.sum();
    Comm* comm = part.distributed() ? part.comm : nullptr;
    const auto t0 = Clock::now();
    log.cpuMark = processCpuSeconds();
    sum.refine = out.report;  // already summed over the ranks
    sum.hexes = out.totalHexes;
    sum.nodes = out.totalNodes;
    // This rank's hexes per level and per template (summarize reads only their levels and
    // templates, which writeRankFiles leaves), summed over the ranks.
    const RunSummary mine = summarize(out.mesh.grid, out.mesh, out.report);
    std::vector<int64_t> counts(256 + kHexOriginCount, 0);
    std::copy(mine.hexesPerLevel.begin(), mine.hexesPerLevel.end(), counts.begin());
    std::copy(mine.hexesPerOrigin.begin(), mine.hexesPerOrigin.end(), counts.begin() + 256);
    if (comm) comm->sum(counts);
    sum.hexesPerLevel.clear();
    for (size_t L = 0; L < 256; ++L)
        if (counts[L]) sum.hexesPerLevel.resize(L + 1, 0);
    for (size_t L = 0; L < sum.hexesPerLevel.size(); ++L) sum.hexesPerLevel[L] = counts[L];
    for (size_t o = 0; o < size_t(kHexOriginCount); ++o) sum.hexesPerOrigin[o] = counts[256 + o];

    const dist::FeShare& sh = fe.share;
    sum.keep = keepName(s.keep);
    sum.keptHexes = sh.globalHexes;
    sum.keptNodes = sh.globalNodes;
    sum.blocks.clear();
    sum.sideSets.clear();
    sum.nodeSets.clear();
    for (size_t b = 0; b < fe.model.blocks.size(); ++b) sum.blocks.push_back({fe.model.blocks[b].name, sh.blockCounts[b]});
    for (size_t k = 0; k < fe.model.sideSets.size(); ++k) sum.sideSets.push_back({fe.model.sideSets[k].name, sh.sideSetCounts[k]});
    for (size_t k = 0; k < fe.model.nodeSets.size(); ++k) sum.nodeSets.push_back({fe.model.nodeSets[k].name, sh.nodeSetCounts[k]});
    QualitySums q = qualitySums(fe.model.scaledJacobian);
    if (comm) {
        Bytes b;
        put(b, q);
        const std::vector<Bytes> all = comm->gather(std::move(b), 0);
        q = QualitySums{};
        for (const Bytes& x : all) {  // rank 0 only
            Reader rd(x);
            q.add(rd.get<QualitySums>());
        }
    }
    sum.quality = q.stats();  // of what the user gets
    const dist::NonManifoldAll nm = dist::nonManifoldEdges(part, fe);
    sum.nonManifoldEdges = nm.count;
    if (nm.count && part.rank == 0) log.warn(nonManifoldWarning(nm.count, nm.at[0], nm.at[1]));
    log.phase("blocks and sets", t0);
}

void writePvtuIndex(const std::string& tmp, const std::string& output, int ranks) {
    std::vector<std::string> pieces;
    for (int r = 0; r < ranks; ++r) pieces.push_back(pieceName(output, r, ranks));
    writePvtu(tmp, pieces);
}

void writePvtuIndexes(const JobSpec& s, int ranks, CommitGroup& files) {
    for (const std::string& o : s.outputs)
        if (extensionOf(o) == ".pvtu") writePvtuIndex(files.add(o).tempPath(), o, ranks);
}

void commitWithReport(const JobSpec& s, CommitGroup& files, CommitGroup& pieceFiles, JobResult& result,
                      Clock::time_point start) {
    RunSummary& sum = result.summary;
    sum.outputs = s.outputs;
    sum.warnings = result.warnings;
    sum.totalSeconds = JobLog::seconds(start);
    if (!s.report.empty()) {
        std::ofstream r(files.add(s.report).tempPath());
        r << toJson(sum, result.validated ? &result.validation : nullptr);
        r.close();
        if (!r) throw IoError("cannot write " + s.report);
    }
    pieceFiles.commitAll();  // first: a .pvtu never lists a piece that is not there
    files.commitAll();
}

}  // namespace hexrefine::io::stage
