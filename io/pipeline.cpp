// pipeline.cpp: one run, its stages in order: the checks, the input and base grid and
// the criteria (io/job_stages.h), then the refinement, the FE model (what --keep keeps,
// blocks and sets), the outputs, validation, and the commit of every file together.
#include "io/pipeline.h"

#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <fstream>
#include <optional>

#include "core/cell_quality.h"
#include "core/errors.h"
#include "core/level_set.h"
#include "core/limits.h"
#include "core/refiner.h"
#include "core/targets.h"
#include "dist/join.h"
#include "dist/fe_piece.h"
#include "dist/piece.h"
#include "dist/validate_parts.h"
#include "io/atomic_file.h"
#include "io/fe_writers.h"
#include "io/job_stages.h"
#include "io/paths.h"
#include "io/slice_image.h"
#include "io/vtu.h"

namespace hexrefine::io {

using stage::Clock;
using stage::fmt;
using stage::fmt3;

void checkOutputPath(const std::string& path) {
    const std::string e = extensionOf(path);
    static const char* known[] = {".vtu", ".pvtu", ".vdb", ".exo", ".e", ".msh", ".inp", ".exr", ".png"};
    for (const char* k : known)
        if (e == k) return;
    throw InputError("unknown output extension '" + (e.empty() ? path : e) + "' for " + path +
                     "; hexrefine writes .exo/.e (Exodus II), .vtu (VTK), .pvtu (VTK, a piece per rank), "
                     ".msh (Gmsh 4.1), .inp (Abaqus), "
                     ".vdb (refinement grids), .exr/.png (slice images)");
}

namespace {

JobResult runJobHere(const JobSpec& s, const ProgressFn& progressIn, const std::function<void(const std::string&)>& warnIn,
                     Comm* comm);
void finishOnRoot(const JobSpec& s, const stage::JobPlan& plan, const stage::JobInput& in, const Partition& part,
                  RefineOutput& out, RefineArtifacts& artifacts, bool keepsRefined, CommitGroup& pieceFiles,
                  JobResult& result, stage::JobLog& log, Clock::time_point start);

}  // namespace

JobResult runJob(const JobSpec& s, const ProgressFn& progress, const std::function<void(const std::string&)>& warn,
                 Comm* comm) {
    // --threads bounds every stage, not only the refinement.
    if (s.refine.threads <= 0) return runJobHere(s, progress, warn, comm);
    tbb::task_arena arena(s.refine.threads);
    JobResult r;
    arena.execute([&] { r = runJobHere(s, progress, warn, comm); });
    return r;
}

namespace {

// What the writers read.
struct OutputSources {
    const FeModel& model;
    const FeWriteInfo& info;
    const std::vector<SplitCell>& records;
    const GridSpec& grid;
    const RefinementTargets& targets;
    const RefineArtifacts& artifacts;
    const RefineOutput& refined;              // the mesh before --keep, for .vdb
    const openvdb::FloatGrid* levelSet;       // drawn over slice images
    double lsScale;
    int ranks;                                // pieces of a .pvtu
};

// Every output into its temporary file (temps[k] for s.outputs[k]).
void writeOutputs(const JobSpec& s, const OutputSources& src, const std::vector<std::string>& temps, stage::JobLog& log) {
    const FeModel& model = src.model;
    const FeWriteInfo& info = src.info;
    const std::vector<SplitCell>& records = src.records;
    const GridSpec& grid = src.grid;
    const RefinementTargets& targets = src.targets;
    const RefineArtifacts& artifacts = src.artifacts;
    const RefineOutput& out = src.refined;
    const openvdb::FloatGrid* levelSet = src.levelSet;
    const double lsScale = src.lsScale;
    Clock::time_point t0;
    auto isExodus = [&](size_t k) { return stage::isExodusPath(s.outputs[k]); };
    std::optional<SliceImage> slice;  // made once for .png and .exr alike (never on the Exodus task)
    auto writeOutput = [&](size_t k) {
        const std::string e = extensionOf(s.outputs[k]);
        const std::string& tmp = temps[k];
        if (e == ".vtu") writeVtu(tmp, model.mesh, model.scaledJacobian, records, {}, s.keep == Keep::All);
        else if (e == ".pvtu") stage::writePvtuIndex(tmp, s.outputs[k], src.ranks);
        else if (isExodus(k)) writeExodus(tmp, model, info);
        else if (e == ".msh") writeGmsh(tmp, model, info);
        else if (e == ".inp") writeAbaqus(tmp, model, info);
        else if (e == ".vdb")
            writeRefinementVdb(tmp, grid, targets, artifacts,
                               lowQualityCells(out.mesh, out.scaledJacobian, grid.dims, CellBox{{0, 0, 0}, grid.dims}));
        else {
            if (!slice) {
                slice = sliceMesh(model.mesh, model.scaledJacobian, stage::sliceSpecOf(s, grid));
                if (levelSet) overlaySurface(*slice, *levelSet, lsScale);
            }
            if (e == ".exr") writeSliceExr(tmp, *slice);
            else writeSlicePng(tmp, *slice);
        }
    };
    auto writeOne = [&](size_t k) {
        try {
            writeOutput(k);
        } catch (const IoError& err) {  // name the file the user asked for, not its temporary
            std::string m = err.what();
            for (size_t at; (at = m.find(temps[k])) != std::string::npos;) m.replace(at, temps[k].size(), s.outputs[k]);
            throw IoError(m);
        }
    };
    // Exodus goes through HDF5, which writes on one thread and must not be entered from
    // two. With other outputs, the Exodus files are written in one task while this thread
    // writes the rest, so no core waits on HDF5. Every writer only reads the model: the
    // files are the same either way.
    std::vector<size_t> exodus, others;
    for (size_t k = 0; k < s.outputs.size(); ++k) (isExodus(k) ? exodus : others).push_back(k);
    if (exodus.empty() || others.empty() || tbb::this_task_arena::max_concurrency() < 2) {
        for (size_t k = 0; k < s.outputs.size(); ++k) {
            t0 = Clock::now();
            log.cpuMark = processCpuSeconds();
            log.progress("writing " + s.outputs[k], 0.75 + 0.2 * double(k) / double(s.outputs.size()));
            writeOne(k);
            log.phase("write " + s.outputs[k], t0);
        }
    } else {
        t0 = Clock::now();
        log.cpuMark = processCpuSeconds();
        log.progress("writing " + std::to_string(s.outputs.size()) + " outputs", 0.75);
        std::vector<std::exception_ptr> failed(s.outputs.size());
        std::atomic<bool> anyFailed{false};  // after a failure, start no further file
        auto writeAll = [&](const std::vector<size_t>& ks) {
            for (size_t k : ks) {
                if (anyFailed.load()) return;
                try {
                    writeOne(k);
                } catch (...) {
                    failed[k] = std::current_exception();
                    anyFailed.store(true);
                    return;
                }
            }
        };
        tbb::task_group hdf5;
        hdf5.run([&] { writeAll(exodus); });
        // Isolated, so that waiting inside these writers' parallel loops never runs the
        // Exodus task on this thread, nested and in their way.
        tbb::this_task_arena::isolate([&] { writeAll(others); });
        hdf5.wait();
        for (const auto& f : failed)  // the failure of the first output that failed
            if (f) std::rethrow_exception(f);
        log.phase("write " + std::to_string(s.outputs.size()) + " outputs", t0);  // the report lists them
    }
}

JobResult runJobHere(const JobSpec& s, const ProgressFn& progressIn, const std::function<void(const std::string&)>& warnIn,
                     Comm* comm) {
    const auto start = Clock::now();
    JobResult result;
    stage::JobLog log{result, progressIn, warnIn};
    RunSummary& sum = result.summary;
    auto progress = [&](const std::string& st, double f) { log.progress(st, f); };

    // --- the stages before the refinement (io/job_stages.h) -------------------------------
    stage::JobPlan plan;
    stage::JobInput in;
    // The input in shares, its base grid from every share's figures, and the criteria:
    // each stage run so that a failure on one rank stops every rank (io/job_together).
    stage::together(comm, [&] {
        plan = stage::checkJob(s);
        stage::injectFault(comm, "input");
        in = stage::readJobInput(s, plan, log, comm);
    });
    stage::vdbBaseGrid(s, plan, in, log, comm);
    if (!plan.explicitTargets) stage::criteriaStage(s, plan, in, log, comm);
    const GridSpec& grid = in.grid;
    const RefinementTargets& targets = in.targets;

    sum.grid = grid;
    if (s.slice) {
        const int a = s.slice->axis;
        const double lo = grid.origin[size_t(a)], hi = lo + double(grid.dims[size_t(a)]) * grid.cellSize;
        if (s.slice->value < lo || s.slice->value > hi)
            throw InputError("--slice: the plane " + std::string(1, "xyz"[a]) + "=" + fmt(s.slice->value) +
                             " does not cut the grid, which spans " + fmt(lo) + " to " + fmt(hi) + " along " +
                             std::string(1, "xyz"[a]));
    }

    // --- refinement ---------------------------------------------------------------------
    RefineOptions ro = s.refine;
    ro.progress = [&](const std::string& st, double f) { progress(st, 0.1 + 0.6 * f); };
    // The refined mesh and the passes' marks are kept past the FE model only for what
    // still reads them: a .vdb output (--validate runs before the FE model).
    bool wantsVdb = false;
    for (const std::string& o : s.outputs) wantsVdb = wantsVdb || extensionOf(o) == ".vdb";
    const bool keepsRefined = wantsVdb;
    if (wantsVdb) checkVdbOutput(grid, targets.levels());  // before the work, not after it
    RefineArtifacts artifacts;
    // Each rank refines its box; the joined files are then streamed from the ranks' pieces
    // and the report's figures come from reductions (a plain run has its whole mesh).
    Partition part = stage::rankBoxes(s, grid, targets, comm);
    bool ownFiles = false;  // .pvtu pieces or per-rank Exodus files: written by each rank
    for (const std::string& o : s.outputs)
        ownFiles = ownFiles || extensionOf(o) == ".pvtu" || (s.perRank && stage::isExodusPath(o));
    // A distributed run gathers no mesh: the report's figures come from the ranks' parts
    // by exact reductions.
    const bool whole = stage::writesFromWholeMesh(s, part.distributed());
    if (comm) comm->inLockstep = true;
    RankSummary me;
    me.lo = part.owned().lo;
    me.hi = part.owned().hi;
    me.inputBytes = in.heldBytes;
    if (comm) {
        me.sentInput = comm->bytesSent;
        me.receivedInput = comm->bytesReceived;
    }
    stage::injectFault(comm, "refine");
    RefineOutput out = refine(grid, targets, ro, wantsVdb ? &artifacts : nullptr, &part);
    me.hexes = int64_t(out.mesh.hexCount());
    me.nodes = int64_t(out.mesh.nodes.size());
    if (comm) {
        me.sentRefine = comm->bytesSent - me.sentInput;
        me.receivedRefine = comm->bytesReceived - me.receivedInput;
    }
    // --validate: every rank checks its part and the faces across its cut, and rank 0
    // gets the whole mesh's figures (dist/validate_parts.h).
    if (s.validate) {
        const auto t0 = Clock::now();
        log.cpuMark = processCpuSeconds();
        progress("validating", 0.71);
        ValidateOptions vo;
        vo.coverage = coverageFromSplitCells(out.mesh.unitShift, splitRecords(targets));
        vo.sj = &out.scaledJacobian;
        result.validation = dist::validateParts(part, out, vo);
        result.validated = true;
        log.phase("validation", t0);
    }
    // From the parts, a .vdb's quality grid comes from each rank's own cells (taken from
    // its piece as the rank's files are written).
    std::vector<std::pair<int64_t, float>> lowCells;
    // Each rank's own files, into their temporaries now; moved into place with rank 0's
    // files, or removed with them.
    CommitGroup pieceFiles;
    CommitGroup streamed;  // rank 0's joined files streamed from the pieces
    const std::optional<dist::FePiece> fe =
        stage::writeRankFiles(s, in, part, out, sum, pieceFiles, !whole, wantsVdb && !whole ? &lowCells : nullptr, log);
    if (!whole) {
        stage::summarizeParts(s, part, out, *fe, log);
        if (wantsVdb) {
            dist::joinArtifactsOnRoot(part, grid, targets, ro, artifacts);
            lowCells = dist::joinLowQualityCellsOnRoot(part, std::move(lowCells));
        }
        me.outputWindowBytes = stage::writeStreamedOutputs(s, in, part, *fe, stage::feWriteInfo(s, sum, grid),
                                                           stage::VdbSources{artifacts, lowCells}, streamed, log);
    }
    if (part.distributed()) {
        me.sentInput += in.fetchedSent;  // the level set read through the slabs is input
        me.receivedInput += in.fetchedReceived;
        me.sentOutput = comm->bytesSent - me.sentRefine - me.sentInput;
        me.receivedOutput = comm->bytesReceived - me.receivedRefine - me.receivedInput;
        me.peakBytes = stage::peakResidentBytes();
        sum.ranks = stage::gatherRankSummaries(*comm, me);
        std::vector<Phase> mine = sum.refine.phases;
        mine.insert(mine.end(), sum.extraPhases.begin(), sum.extraPhases.end());
        sum.rankPhases = stage::gatherRankPhases(*comm, mine);
    }
    if (comm) comm->inLockstep = false;
    const bool waitsForRoot = part.distributed() && ownFiles;
    if (part.rank != 0) {
        // The pieces go into place only if rank 0 wrote everything else.
        if (waitsForRoot && comm->broadcast({}, 0).size() == 1) pieceFiles.commitAll();
        return result;
    }
    try {
        if (whole) finishOnRoot(s, plan, in, part, out, artifacts, keepsRefined, pieceFiles, result, log, start);
        else {
            stage::writePvtuIndexes(s, int(part.boxes.size()), streamed);
            stage::commitWithReport(s, streamed, pieceFiles, result, start);
            log.progress("done", 1.0);
        }
    } catch (...) {
        if (waitsForRoot) comm->broadcast({}, 0);  // empty: failed
        throw;
    }
    if (waitsForRoot) comm->broadcast({char(1)}, 0);
    return result;
}

// Rank 0 (or the plain run) after the refinement: the FE model, the outputs, validation
// and the report, all committed together with this rank's pieces.
void finishOnRoot(const JobSpec& s, const stage::JobPlan& plan, const stage::JobInput& in, const Partition& part,
                  RefineOutput& out, RefineArtifacts& artifacts, bool keepsRefined, CommitGroup& pieceFiles,
                  JobResult& result, stage::JobLog& log, Clock::time_point start) {
    RunSummary& sum = result.summary;
    auto progress = [&](const std::string& st, double f) { log.progress(st, f); };
    auto warn = [&](const std::string& w) { log.warn(w); };
    auto phase = [&](const std::string& name, Clock::time_point t0) { log.phase(name, t0); };
    double& cpuMark = log.cpuMark;
    const GridSpec& grid = in.grid;
    const RefinementTargets& targets = in.targets;
    // Rank 0 holds the whole mesh here, and now the whole level set too if it reads it.
    const bool slices = stage::hasSlices(s);
    const openvdb::FloatGrid::Ptr levelSet = plan.needsLevelSet || slices ? stage::levelSetOver(in, nullptr) : nullptr;
    const double lsScale = in.lsScale;
    const bool needsLevelSet = plan.needsLevelSet;
    auto t0 = Clock::now();
    {
        RunSummary r = summarize(grid, out.mesh, out.report);
        sum.refine = r.refine;
        sum.hexes = r.hexes;
        sum.nodes = r.nodes;
        sum.hexesPerLevel = r.hexesPerLevel;
        sum.hexesPerOrigin = r.hexesPerOrigin;
    }

    // --- what to keep: blocks and sets ----------------------------------------------------
    t0 = Clock::now();
    cpuMark = processCpuSeconds();
    progress("blocks and sets", 0.72);
    std::vector<uint8_t> inside;
    if (needsLevelSet) {
        if (!levelSet) throw InternalError("inside test without a level set (refused before reading)");
        inside = insideAtCentroids(out.mesh, *levelSet, lsScale);
        phase("inside test", t0);
        t0 = Clock::now();
    }
    // Given up when nothing reads it later: the model then reuses its memory, and the
    // writes get what is left (on this VM a page never touched before costs ~2 ms/MB).
    FeModel model = keepsRefined ? buildFeModel(out.mesh, out.scaledJacobian, inside, s.keep, s.blocks)
                                 : buildFeModel(std::move(out.mesh), std::move(out.scaledJacobian), inside, s.keep, s.blocks);
    inside = std::vector<uint8_t>{};
    sum.keep = keepName(s.keep);
    sum.keptHexes = int64_t(model.mesh.hexCount());
    sum.keptNodes = int64_t(model.mesh.nodes.size());
    for (const auto& b : model.blocks) sum.blocks.push_back({b.name, int64_t(b.count)});
    for (const auto& ss : model.sideSets) sum.sideSets.push_back({ss.name, int64_t(ss.sides.size())});
    for (const auto& ns : model.nodeSets) sum.nodeSets.push_back({ns.name, int64_t(ns.nodes.size())});
    sum.quality = qualityStats(model.scaledJacobian);  // of what the user gets
    {
        const NonManifoldEdges nm = nonManifoldEdges(model);
        sum.nonManifoldEdges = int64_t(nm.count);
        if (nm.count)
            warn(stage::nonManifoldWarning(int64_t(nm.count), model.mesh.position(nm.where[0]),
                                           model.mesh.position(nm.where[1])));
    }
    phase("blocks and sets", t0);

    // --- outputs -------------------------------------------------------------------------
    const FeWriteInfo info = stage::feWriteInfo(s, sum, grid);
    const std::vector<SplitCell> records = splitRecords(targets);
    CommitGroup files;  // every output and the report appear together, or none does
    std::vector<std::string> temps;
    JobSpec joined = s;  // what rank 0 writes: all but the per-rank Exodus sets
    joined.outputs.clear();
    for (const std::string& o : s.outputs)
        if (!(s.perRank && stage::isExodusPath(o))) {
            joined.outputs.push_back(o);
            temps.push_back(files.add(o).tempPath());
        }
    writeOutputs(joined,
                 OutputSources{model, info, records, grid, targets, artifacts, out, levelSet.get(), lsScale,
                               int(part.boxes.size())},
                 temps, log);
    stage::commitWithReport(s, files, pieceFiles, result, start);
    progress("done", 1.0);
}

}  // namespace

}  // namespace hexrefine::io
