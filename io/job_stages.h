// job_stages.h: the stages of one run, which io/pipeline.cpp calls in order. Each is a
// function of the JobSpec and of what the stages before it made:
//   checkJob       refuse what can be refused before anything is read (io/job_checks)
//   readJobInput   the input (explicit targets, a .vdb, a surface mesh made a level set)
//                  and the base grid around it (io/job_input)
//   criteriaStage  the refinement targets from the level set and feature grid
//                  (io/job_criteria)
//   rankBoxes      the box each rank refines (io/job_partition)
//   writeRankFiles after the refinement, each rank's own files from its part alone
//                  (io/job_pieces)
// then, in io/pipeline.cpp, the refinement, the FE model, the outputs and validation.
#pragma once

#include <chrono>
#include <functional>
#include <optional>
#include <string>

#include "core/level_set.h"
#include "core/limits.h"
#include "core/mesh.h"
#include "core/partition.h"
#include "core/refiner.h"
#include "core/targets.h"
#include "dist/fe_piece.h"
#include "dist/volume_share.h"
#include "io/atomic_file.h"
#include "io/fe_writers.h"
#include "io/pipeline.h"
#include "io/report.h"

namespace hexrefine::io::stage {

using Clock = std::chrono::steady_clock;

// What checkJob decided from the options alone.
struct JobPlan {
    bool explicitTargets = false;   // --target-levels / --refine-box on --dims
    bool needsLevelSet = false;     // --keep inside/outside or --blocks region
    std::string levelSetOption;     // which of them, for messages
    int maxLevels = 0;              // levels the run can reach: fixes the finest cell
    bool surfaceCriterion = false;  // given, or the default
};

// Progress, warnings and timed phases of one run (the summary's time table).
struct JobLog {
    JobResult& result;
    ProgressFn progressFn;
    std::function<void(const std::string&)> warnFn;
    double cpuMark = processCpuSeconds();

    RunSummary& sum() { return result.summary; }
    void progress(const std::string& stage, double fraction) const {
        if (progressFn) progressFn(stage, fraction);
    }
    void warn(const std::string& w) {
        result.warnings.push_back(w);
        if (warnFn) warnFn(w);
    }
    // Records a phase that began at t0 (and at the last cpuMark).
    void phase(const std::string& name, Clock::time_point t0) {
        const double cpu = processCpuSeconds();
        result.summary.extraPhases.push_back({name, seconds(t0), cpu - cpuMark});
        cpuMark = cpu;
    }
    static double seconds(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
};

// What the input stage made: the base grid and either the targets (explicit) or the
// volumes the criteria read.
struct JobInput {
    GridSpec grid;
    RefinementTargets targets;
    openvdb::FloatGrid::Ptr levelSet, feature;
    std::string levelSetSource;
    double lsScale = 1.0;  // the level set's working units per user unit (core/level_set.h)
    // What of the level set and feature grid this rank's criteria take (whole in a
    // one-rank run; dist/volume_share.h). A .vdb is read as its shares only; a level set
    // made from a surface is whole on every rank, split for the criteria alone.
    dist::VolumeShare levelSetShare, featureShare;
    bool vdb = false;             // from a .vdb: the base grid comes from the shares (vdbBaseGrid)
    bool levelSetClipped = false;  // levelSet holds only its share: later stages read their part
    std::optional<SurfaceSlabs> levelSetSlabs;  // a surface's, made in slabs: read through them
    // What reading it through the slabs later sent and received: the report counts it
    // with the input's bytes.
    mutable int64_t fetchedSent = 0, fetchedReceived = 0;
    std::string levelSetPath, levelSetGrid;
    int64_t heldBytes = 0;  // of the level set and feature grid once read, for the report
};

JobPlan checkJob(const JobSpec& s);
// This rank's share of the input (comm null: a plain run); no collective.
JobInput readJobInput(const JobSpec& s, const JobPlan& plan, JobLog& log, Comm* comm);
// A .vdb input's checks and base grid, from the figures of every rank's share
// (collective: the figures are reduced, then every rank checks them alike and throws
// alike). Nothing for other inputs.
void vdbBaseGrid(const JobSpec& s, const JobPlan& plan, JobInput& in, JobLog& log, Comm* comm);
// Collective in a distributed run (the criteria's counts and targets are combined, in
// lockstep): every rank ends with the whole run's targets.
void criteriaStage(const JobSpec& s, const JobPlan& plan, JobInput& in, JobLog& log, Comm* comm);
// Whether an output is a slice image (.exr, .png), which reads the level set over its plane.
bool hasSlices(const JobSpec& s);
// The level set over a world box (in the user's units; null: all of it), read again when
// this rank holds only its share; otherwise the one in `in`.
openvdb::FloatGrid::Ptr levelSetOver(const JobInput& in, const WorldBox* box);
// The same where every rank calls it: collective when a surface's level set is held in
// slabs (dist/slab_fetch.h), which then grows the rank's slab over the box and returns
// it; a rank that wants none passes `wanted` false and gets null.
openvdb::FloatGrid::Ptr levelSetOverAll(const JobInput& in, const WorldBox* box, bool wanted);
Partition rankBoxes(const JobSpec& s, const GridSpec& grid, const RefinementTargets& targets, Comm* comm);
// Each rank's piece of every .pvtu output, and with --per-rank its file of every Exodus
// output (dist/fe_piece.h), into temporaries of `files`. Collective when there is an
// Exodus set.
// With `wantFe` (no join follows), the rank's FE piece is returned even when no file
// needs it, and the part's nodes, hexes and scaled Jacobians are freed once copied.
// With `lowCells`, the part's low-quality base cells (core/cell_quality.h) for a .vdb.
std::optional<dist::FePiece> writeRankFiles(const JobSpec& s, const JobInput& in, const Partition& part,
                                            RefineOutput& out, const RunSummary& sum, CommitGroup& files,
                                            bool wantFe, std::vector<std::pair<int64_t, float>>* lowCells, JobLog& log);
// Whether the run writes its joined outputs from its whole mesh: a plain run with one
// does. A distributed run never gathers the mesh (writeStreamedOutputs: the FE files
// streamed, the .vdb from the refinement grids, the slices merged), nor does a plain
// run whose outputs are all per-rank files (it takes the same path as P ranks).
bool writesFromWholeMesh(const JobSpec& s, bool distributed);
bool isStreamed(const JobSpec& s, const std::string& output);  // not a rank's own file
// Without a join: every joined FE output, streamed from the ranks' FE pieces into rank
// 0's temporaries in `files` (io/fe_writers.h: write*Joined, io/vtu.h: writeVtuJoined),
// and the .vdb. Collective. Returns, on rank 0, the most bytes one window
// took.
// A .vdb output needs no mesh: rank 0 writes it from `vdb`, the refinement grids
// (dist/join: joinArtifactsOnRoot) and the low-quality cells (joinLowQualityCellsOnRoot).
// Slice images: every rank draws its FE piece, rank 0 merges (joinSliceOnRoot) and
// overlays the level set read over the plane only.
struct VdbSources {
    const RefineArtifacts& artifacts;
    const std::vector<std::pair<int64_t, float>>& lowCells;
};
int64_t writeStreamedOutputs(const JobSpec& s, const JobInput& in, const Partition& part, const dist::FePiece& fe,
                             const FeWriteInfo& info, const VdbSources& vdb, CommitGroup& files, JobLog& log);
// The plane of the run's slice images: --slice, or by default z through the grid's middle.
SliceSpec sliceSpecOf(const JobSpec& s, const GridSpec& grid);
// Without a join: the summary's mesh, FE model and quality figures from every rank's part
// and FE piece, by reductions that give the serial figures exactly. Collective; complete
// on rank 0, which alone warns.
void summarizeParts(const JobSpec& s, const Partition& part, const RefineOutput& out, const dist::FePiece& fe,
                    JobLog& log);
std::string nonManifoldWarning(int64_t count, const std::array<double, 3>& a, const std::array<double, 3>& b);
// A .pvtu's index of its P pieces (rank 0).
void writePvtuIndex(const std::string& tmp, const std::string& output, int ranks);
void writePvtuIndexes(const JobSpec& s, int ranks, CommitGroup& files);
// The report, then the ranks' own files, then every other output: all or none.
void commitWithReport(const JobSpec& s, CommitGroup& files, CommitGroup& pieceFiles, JobResult& result,
                      Clock::time_point start);
FeWriteInfo feWriteInfo(const JobSpec& s, const RunSummary& sum, const GridSpec& grid);  // title and info records
bool isExodusPath(const std::string& path);  // .exo or .e

// Runs a stage every rank runs alike; if any rank fails, every rank throws the first
// failing rank's error (io/job_together). Plain runs: just runs it.
void together(Comm* comm, const std::function<void()>& stageFn);
// The fault tests' hook (HEXREFINE_FAULT=RANK:STAGE:io|oom|kill); nothing when unset.
void injectFault(Comm* comm, const std::string& stageName);
// Every rank's summary on rank 0 (by rank; the others get an empty list). Collective.
std::vector<RankSummary> gatherRankSummaries(Comm& comm, const RankSummary& mine);
// Every rank's timed stages on rank 0 (collective; empty elsewhere).
std::vector<std::vector<Phase>> gatherRankPhases(Comm& comm, const std::vector<Phase>& mine);
int64_t peakResidentBytes();  // of this process so far

// Shared by the stages' messages and estimates.
std::string fmt(double v);                          // 6 significant digits
std::string fmt3(const std::array<double, 3>& v);   // (x, y, z)
WorldBox gridBox(const GridSpec& g);                // the base grid's extent in world space
SizeEstimate estimateFromTargets(const GridSpec& g, const RefinementTargets& t);

}  // namespace hexrefine::io::stage
