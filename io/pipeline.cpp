#include "io/paths.h"
#include "io/pipeline.h"

#include <openvdb/io/File.h>
#include <sys/stat.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>

#include "core/errors.h"
#include "core/level_set.h"
#include "core/limits.h"
#include "core/refiner.h"
#include "core/surface_check.h"
#include "core/targets.h"
#include "io/atomic_file.h"
#include "io/fe_writers.h"
#include "io/slice_image.h"
#include "io/surface_mesh.h"
#include "io/vtu.h"

namespace hexrefine::io {

namespace {

using Clock = std::chrono::steady_clock;

double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::string fmt(double v) {
    std::ostringstream o;
    o.precision(6);
    o << v;
    return o.str();
}

// The base grid's extent in world space.
WorldBox gridBox(const GridSpec& g) {
    WorldBox b;
    b.addPoint(g.origin);
    b.addPoint({g.origin[0] + double(g.dims[0]) * g.cellSize, g.origin[1] + double(g.dims[1]) * g.cellSize,
                g.origin[2] + double(g.dims[2]) * g.cellSize});
    return b;
}

std::string fmt3(const std::array<double, 3>& v) { return "(" + fmt(v[0]) + ", " + fmt(v[1]) + ", " + fmt(v[2]) + ")"; }

// Base grid around a world box: --cell-size or --cells along the longest axis, a margin
// of --bbox-expand cells, centred, unless --origin / --dims say otherwise.
GridSpec baseGridFor(const WorldBox& box, const JobSpec& s) {
    GridSpec g;
    std::array<double, 3> ext;
    double longest = 0;
    for (int a = 0; a < 3; ++a) {
        ext[size_t(a)] = box.hi[size_t(a)] - box.lo[size_t(a)];
        longest = std::max(longest, ext[size_t(a)]);
    }
    if (s.cellSize) g.cellSize = *s.cellSize;
    else {
        const int64_t n = s.cells.value_or(32);
        g.cellSize = longest > 0 ? longest / double(n) : 1.0;
    }
    for (int a = 0; a < 3; ++a) {
        const double cells = std::ceil(ext[size_t(a)] / g.cellSize - 1e-9);
        if (cells > 1e12)
            throw InputError("--cell-size " + fmt(g.cellSize) + " makes about " + fmt(cells) + " cells along " +
                             std::string(1, "xyz"[a]) + "; use a larger cell size");
        g.dims[size_t(a)] = s.dims ? (*s.dims)[size_t(a)] : std::max<int64_t>(1, int64_t(cells) + 2 * s.bboxExpand);
        const double centre = 0.5 * (box.lo[size_t(a)] + box.hi[size_t(a)]);
        g.origin[size_t(a)] = s.origin ? (*s.origin)[size_t(a)] : centre - 0.5 * double(g.dims[size_t(a)]) * g.cellSize;
    }
    return g;
}

// Rough size of a run from the targets: every split adds 7 hexes; transitions about
// as many again.
SizeEstimate estimateFromTargets(const GridSpec& g, const RefinementTargets& t) {
    SizeEstimate e;
    e.hexes = g.cellCountDouble();
    for (const auto& s : t.split) e.hexes += 14.0 * double(s->activeVoxelCount());
    e.bytes = e.hexes * kPeakBytesPerHex;
    return e;
}

}  // namespace

void checkOutputPath(const std::string& path) {
    const std::string e = extensionOf(path);
    static const char* known[] = {".vtu", ".vdb", ".exo", ".e", ".msh", ".inp", ".exr", ".png"};
    for (const char* k : known)
        if (e == k) return;
    throw InputError("unknown output extension '" + (e.empty() ? path : e) + "' for " + path +
                     "; hexrefine writes .exo/.e (Exodus II), .vtu (VTK), .msh (Gmsh 4.1), .inp (Abaqus), "
                     ".vdb (refinement grids), .exr/.png (slice images)");
}

namespace {
JobResult runJobHere(const JobSpec& s, const ProgressFn& progressIn, const std::function<void(const std::string&)>& warnIn);
}

JobResult runJob(const JobSpec& s, const ProgressFn& progress, const std::function<void(const std::string&)>& warn) {
    // --threads bounds every stage, not only the refinement.
    if (s.refine.threads <= 0) return runJobHere(s, progress, warn);
    tbb::task_arena arena(s.refine.threads);
    JobResult r;
    arena.execute([&] { r = runJobHere(s, progress, warn); });
    return r;
}

namespace {

JobResult runJobHere(const JobSpec& s, const ProgressFn& progressIn, const std::function<void(const std::string&)>& warnIn) {
    const auto start = Clock::now();
    JobResult result;
    RunSummary& sum = result.summary;
    auto progress = [&](const std::string& st, double f) {
        if (progressIn) progressIn(st, f);
    };
    auto warn = [&](const std::string& w) {
        result.warnings.push_back(w);
        if (warnIn) warnIn(w);
    };
    double cpuMark = processCpuSeconds();
    auto phase = [&](const std::string& name, Clock::time_point t0) {
        const double cpu = processCpuSeconds();
        sum.extraPhases.push_back({name, since(t0), cpu - cpuMark});
        cpuMark = cpu;
    };

    // --- refuse early -------------------------------------------------------------------
    if (s.outputs.empty()) throw InputError("no output given: add -o OUT.exo (or .vtu, .msh, .inp, .vdb, .exr)");
    std::vector<std::string> destinations;  // outputs and report, as the files they name
    for (size_t i = 0; i < s.outputs.size(); ++i) {
        checkOutputPath(s.outputs[i]);
        checkWritable(s.outputs[i]);
        destinations.push_back(canonicalDestination(s.outputs[i]));
        for (size_t j = 0; j < i; ++j)
            if (destinations[j] == destinations[i])
                throw InputError("output " + s.outputs[i] + " given twice" +
                                 (s.outputs[j] == s.outputs[i] ? std::string() : " (also as " + s.outputs[j] + ")"));
    }
    if (!s.report.empty()) {
        if (extensionOf(s.report) != ".json") throw InputError("--report writes JSON: give a .json path");
        checkWritable(s.report);
        const std::string r = canonicalDestination(s.report);
        for (size_t j = 0; j < destinations.size(); ++j)
            if (destinations[j] == r) throw InputError("--report " + s.report + " is also output " + s.outputs[j]);
    }
    {
        // No output may replace a file this run reads (the rename would, at the end).
        std::vector<std::string> reads;
        if (!s.input.empty()) reads.push_back(s.input);
        std::string file = s.targetLevels, grid;  // FILE.vdb[:GRID]
        splitGridSpec(s.targetLevels, file, grid);
        if (!file.empty()) reads.push_back(file);
        file.clear();  // a feature grid named alone is in the input
        splitGridSpec(s.featureGrid, file, grid);
        if (!file.empty()) reads.push_back(file);
        auto sameFile = [](const std::string& a, const std::string& b) {
            struct stat x, y;
            return stat(a.c_str(), &x) == 0 && stat(b.c_str(), &y) == 0 && x.st_dev == y.st_dev && x.st_ino == y.st_ino;
        };
        std::vector<std::string> writes = s.outputs;
        if (!s.report.empty()) writes.push_back(s.report);
        for (const std::string& w : writes)
            for (const std::string& r : reads)
                if (sameFile(w, r))
                    throw InputError("output " + w + " is the input " + r +
                                     ": it would be replaced by what is made from it; write to another file");
    }
    if (s.levels < 0 || s.levels > 12) throw InputError("--levels must be between 0 and 12");
    const bool explicitTargets = !s.targetLevels.empty() || !s.boxes.empty();
    if (explicitTargets && !s.input.empty())
        throw InputError("give either an INPUT volume or mesh, or --target-levels/--refine-box with --dims, not both");
    if (!explicitTargets && s.input.empty())
        throw InputError("nothing to refine: give an INPUT (.vdb, .stl, .obj, .off, .ply) or --dims with "
                         "--target-levels or --refine-box");
    if (!s.featureGrid.empty() && s.featureLevels.empty())
        throw InputError("--feature-grid needs --feature-levels T1,T2,... (value >= T_L asks for level L)");
    if (s.featureLevels.size() > 12) throw InputError("--feature-levels gives more than 12 thresholds: at most 12 levels");
    for (size_t i = 1; i < s.featureLevels.size(); ++i)
        if (s.featureLevels[i] < s.featureLevels[i - 1])
            throw InputError("--feature-levels must not decrease (T1 <= T2 <= ...)");
    if (!s.featureLevels.empty() && s.featureGrid.empty())
        throw InputError("--feature-levels needs --feature-grid NAME (or FILE.vdb:NAME) to compare against");
    const bool needsLevelSet = s.keep != Keep::All || s.blocks == BlockMode::Region;
    const std::string levelSetOption =
        s.keep != Keep::All ? std::string("--keep ") + keepName(s.keep) : std::string("--blocks region");
    if (needsLevelSet && explicitTargets)
        throw InputError(levelSetOption + " needs a level set to tell inside from outside, and --target-levels/"
                                          "--refine-box give none: drop it, or refine from a level set or surface mesh");
    // Levels the run can reach: fixes the finest cell and the index space before anything is read.
    const int maxLevels = std::max(s.levels, int(s.featureLevels.size()));
    const bool surfaceCriterion = s.surface || (!s.curvature && !s.thickness);  // the default

    // --- input and base grid ------------------------------------------------------------
    GridSpec grid;
    RefinementTargets targets;
    openvdb::FloatGrid::Ptr levelSet, feature;
    std::string levelSetSource;
    double lsScale = 1.0;  // the level set's working units per user unit (core/level_set.h)
    CriteriaReport crep;
    auto t0 = Clock::now();
    cpuMark = processCpuSeconds();
    progress("reading input", 0.0);
    if (explicitTargets) {
        if (!s.dims) throw InputError("--target-levels and --refine-box need --dims NX,NY,NZ");
        grid.dims = *s.dims;
        if (s.cellSize) grid.cellSize = *s.cellSize;
        if (s.origin) grid.origin = *s.origin;
        checkFeasible(grid, 0, estimateSize(grid, {}), s.maxMemory);  // bounds the products below
        for (const RefineBox& b : s.boxes)
            for (int k = 0; k < 3; ++k)
                if (b.lo[size_t(k)] < 0 || b.hi[size_t(k)] > grid.dims[size_t(k)])
                    throw InputError("--refine-box reaches outside --dims: cells must lie in 0.." +
                                     std::to_string(grid.dims[size_t(k)]) + " along " + "xyz"[k]);
        std::vector<int64_t> perLevel(1, 0);
        for (const RefineBox& b : s.boxes) {
            if (int(perLevel.size()) <= b.level) perLevel.resize(size_t(b.level) + 1, 0);
            perLevel[size_t(b.level)] += (b.hi[0] - b.lo[0]) * (b.hi[1] - b.lo[1]) * (b.hi[2] - b.lo[2]);
        }
        checkFeasible(grid, int(perLevel.size()) - 1, estimateSize(grid, perLevel), s.maxMemory);
        TargetLevels tl = s.targetLevels.empty() ? targetLevelsFromBoxes(s.boxes, grid) : readTargetLevels(s.targetLevels, grid);
        checkFeasible(grid, tl.maxLevel, estimateSize(grid, tl.cellsPerLevel), s.maxMemory);
        targets = targetsFromBaseLevels(*tl.tree);
        sum.targetSource = s.targetLevels.empty() ? std::to_string(s.boxes.size()) + " refine box(es)"
                                                  : s.targetLevels + " (grid '" + tl.gridName + "')";
        sum.targetCellsPerLevel = tl.cellsPerLevel;
        phase("read input", t0);
    } else {
        const std::string ext = extensionOf(s.input);
        WorldBox box;
        TriangleMesh surface;
        const bool fromMesh = isSurfaceMeshPath(s.input);
        if (fromMesh) {
            try {
                surface = readSurfaceMesh(s.input);
            } catch (const IoError& e) {
                throw InputError(e.what());
            }
            const SurfaceReport sr = checkSurface(surface.points, surface.triangles);
            box.addPoint(sr.lo);
            box.addPoint(sr.hi);
            sum.notes.push_back({"surface", s.input + ": " + std::to_string(surface.points.size()) + " vertices, " +
                                                std::to_string(sr.triangles) + " triangles"});
            if (sr.degenerate) warn(std::to_string(sr.degenerate) + " degenerate triangles in " + s.input + " (ignored)");
            if (sr.nonManifoldEdges)
                warn(s.input + " has " + std::to_string(sr.nonManifoldEdges) +
                     " non-manifold edges (three or more triangles on one edge)");
            if (sr.duplicates)
                warn(s.input + " repeats " + std::to_string(sr.duplicates) + " triangles (the corners of another, e.g. near " +
                     fmt3(sr.duplicate) + "); each is used once");
            if (sr.selfIntersections)
                warn(s.input + " intersects itself (" + (sr.uncheckedPairs ? "at least " : "") +
                     std::to_string(sr.selfIntersections) + " crossing triangle pairs, e.g. near " + fmt3(sr.intersection) +
                     "); the level set follows the union of the enclosed volumes");
            if (sr.uncheckedPairs)
                warn("the self-intersection check left " + std::to_string(sr.uncheckedPairs) + " triangle pairs of " +
                     s.input + " untested: too many triangles crowd one place (e.g. near " + fmt3(sr.unchecked) + ")");
            grid = baseGridFor(box, s);
            checkFeasible(grid, maxLevels, estimateSize(grid, {}), s.maxMemory);
            const int N = maxLevels;
            const double voxel = grid.cellSize / double(int64_t(1) << N) / s.voxelsPerCell;
            if (sr.openEdges) {
                std::ostringstream o;
                o << s.input << " is open: " << sr.openEdges << " edges border one triangle only, the largest hole spans "
                  << fmt(sr.largestHole) << " (" << fmt(sr.largestHole / voxel) << " voxels) near " << fmt3(sr.hole);
                if (!s.allowOpen && sr.largestHole > 2 * voxel)
                    throw InputError(o.str() + "; the inside of an open surface is undefined: close the holes, "
                                               "or pass --allow-open to let the level set decide");
                warn(o.str() + (sr.largestHole <= 2 * voxel ? "; holes this small close in the level set" : ""));
            }
            // Voxels and memory of the level set, before making it (the surface's own
            // bounds clip nothing: its whole area).
            const double area = surfaceAreaWithin(surface.points, surface.triangles, sr.lo, sr.hi);
            const double interior = 3.0;  // the interior's sign is flood-filled: rays need no wider band
            const double lsVoxels = area / (voxel * voxel) * (3.0 + interior);
            // Making it peaks at about 37 B per band voxel (measured on the bunny: OpenVDB's
            // mesh-to-volume keeps index and distance grids side by side); it then holds
            // about 12 B per voxel while the mesh is made beside it.
            SizeEstimate lsSize;
            lsSize.hexes = grid.cellCountDouble() + lsVoxels / 4;
            lsSize.bytes = lsVoxels * 40.0 + grid.cellCountDouble() * kPeakBytesPerHex;
            lsSize.lowerBound = false;
            lsSize.what = "the level set of " + s.input + " (about " + humanCount(lsVoxels) + " voxels of " + fmt(voxel) + ")";
            checkFeasible(grid, N, lsSize, s.maxMemory);
            if (surfaceCriterion) {
                // Only the part of the surface inside the base grid is refined (--origin and
                // --dims may crop it).
                const WorldBox g = gridBox(grid);
                const double inGrid = s.origin || s.dims ? surfaceAreaWithin(surface.points, surface.triangles, g.lo, g.hi)
                                                         : area;
                SizeEstimate e = estimateSurfaceRefinement(grid, s.levels, inGrid);
                e.bytes += lsVoxels * 12.0;
                checkFeasible(grid, s.levels, e, s.maxMemory);
            }
            phase("read input", t0);
            t0 = Clock::now();
            cpuMark = processCpuSeconds();
            progress("level set from the surface", 0.02);
            lsScale = levelSetWorkingScale(voxel);
            if (lsScale != 1.0)
                for (auto& q : surface.points)
                    for (double& c : q) c *= lsScale;
            levelSet = levelSetFromTriangles(surface.points, surface.triangles, voxel * lsScale, 3.0, interior);
            levelSetSource = "from " + s.input + ", voxel " + fmt(voxel);
            if (levelSet->activeVoxelCount() == 0 || zeroCrossing(*levelSet).bounds.empty()) {  // made here: no NaN to fear
                double across = 0;
                for (int a = 0; a < 3; ++a) across = std::max(across, sr.hi[size_t(a)] - sr.lo[size_t(a)]);
                if (across < 4 * voxel)
                    throw InputError("the level set of " + s.input + " is empty: the surface is " + fmt(across) +
                                     " across, under 4 voxels of " + fmt(voxel) + " (half the finest cell); use a smaller "
                                     "--cell-size or more --cells");
                throw InputError("the level set of " + s.input + " is empty: the surface encloses no volume at voxel size " +
                                 fmt(voxel) + " (is it flat or open?)");
            }
            phase("level set", t0);
        } else if (ext == ".vdb") {
            // With a feature grid the level set is optional: used if the file has one.
            levelSet = readLevelSet(s.input, s.gridName, !s.gridName.empty() || s.featureGrid.empty());
            double area = 0;
            if (levelSet) {
                const ZeroCrossing z = checkedZeroCrossing(*levelSet, "grid '" + levelSet->getName() + "' of " + s.input);
                box.add(z.bounds);
                area = z.area;
                levelSetSource = s.input + " (grid '" + levelSet->getName() + "', voxel " + fmt(levelSet->voxelSize()[0]) + ")";
            }
            if (!s.featureGrid.empty()) {
                feature = readFeatureGrid(s.featureGrid, s.input);
                if (!levelSet) box.add(activeBounds(*feature));
                sum.notes.push_back({"feature grid", feature->getName() + ", " + std::to_string(feature->activeVoxelCount()) +
                                                         " active voxels"});
            }
            grid = baseGridFor(box, s);
            checkFeasible(grid, maxLevels, estimateSize(grid, {}), s.maxMemory);
            if (levelSet && surfaceCriterion) {  // before the criteria, which would make most of it
                if (s.origin || s.dims) area = zeroCrossingWithin(*levelSet, gridBox(grid)).area;  // cropped
                SizeEstimate e = estimateSurfaceRefinement(grid, s.levels, area);
                e.bytes += double(levelSet->memUsage());
                checkFeasible(grid, s.levels, e, s.maxMemory);
            }
            phase("read input", t0);
        } else {
            throw InputError("unknown input type '" + s.input + "': give a .vdb level set or feature grid, or a surface "
                             "mesh (.stl, .obj, .off, .ply)");
        }
        if (!s.featureGrid.empty() && !feature) {
            feature = readFeatureGrid(s.featureGrid, "");
        }
        if (levelSet) sum.notes.push_back({"level set", levelSetSource});
        if (needsLevelSet && !levelSet)
            throw InputError(levelSetOption + " needs a level set to tell inside from outside, and " + s.input +
                             " gives only the feature grid: drop it, or add a level set grid (--grid NAME)");
        if (!levelSet && (s.surface || s.curvature || s.thickness))  // asked for, not the default
            throw InputError(std::string("--criterion ") + (s.surface ? "surface" : s.curvature ? "curvature" : "thickness") +
                             " needs a level set, and " + s.input + " gives only the feature grid: drop it, or add a "
                             "level set grid (--grid NAME)");

        // --- criteria -------------------------------------------------------------------
        t0 = Clock::now();
        cpuMark = processCpuSeconds();
        progress("criteria", 0.05);
        CriteriaOptions co;
        co.levels = s.levels;
        co.surface = surfaceCriterion;
        co.curvature = s.curvature;
        co.thickness = s.thickness;
        co.curvatureCells = s.curvatureCells;
        co.thicknessCells = s.thicknessCells;
        co.feature = feature.get();
        co.featureThresholds = s.featureLevels;
        co.beforeMarking = [&](const std::vector<double>& split) {
            checkFeasible(grid, int(split.size()), estimateFromSplitCells(grid, split), s.maxMemory);
        };
        // Targets are base-cell indices: the same in any units. Lengths come back in the level set's.
        if (feature && lsScale != 1.0) feature->transform().postScale(lsScale);
        targets = evaluateCriteria(scaledGrid(grid, lsScale), levelSet.get(), co, &crep);
        crep.minCurvatureRadius /= lsScale;
        crep.minThickness /= lsScale;
        if (levelSet && targets.levels() > 0) {
            const double finest = grid.cellSize / double(int64_t(1) << targets.levels());
            const double lsVoxel = levelSet->voxelSize()[0] / lsScale;
            if (lsVoxel > finest * 1.01)
                warn("the level set's voxel size " + fmt(lsVoxel) + " is coarser than the finest cell " +
                     fmt(finest) + ": the surface is sampled more coarsely than it is refined; use fewer levels or a finer "
                     "level set");
        }
        std::string crit;
        if (levelSet) {
            if (co.surface) crit += "surface to level " + std::to_string(co.levels) + "; ";
            if (co.curvature) crit += "curvature (" + fmt(co.curvatureCells) + " cells per radius, smallest radius " +
                                      fmt(crep.minCurvatureRadius) + "); ";
            if (co.thickness) crit += "thickness (" + fmt(co.thicknessCells) + " cells across, thinnest " +
                                      fmt(crep.minThickness) + "); ";
            crit += std::to_string(crep.surfaceSamples) + " surface samples";
        }
        if (feature) crit += std::string(crit.empty() ? "" : "; ") + "feature grid (" + std::to_string(crep.featureVoxels) +
                             " voxels at or above the thresholds)";
        sum.notes.push_back({"criteria", crit});
        feature.reset();  // read by the criteria only: its memory goes to the refinement
        sum.targetCellsPerLevel = baseCellsPerLevel(targets);
        phase("criteria", t0);
        checkFeasible(grid, targets.levels(), estimateFromTargets(grid, targets), s.maxMemory);
        if (targets.levels() == 0) warn("no criterion marked any cell: the mesh is the base grid");
    }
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
    // still reads them: a .vdb output and --validate.
    bool wantsVdb = false;
    for (const std::string& o : s.outputs) wantsVdb = wantsVdb || extensionOf(o) == ".vdb";
    const bool keepsRefined = wantsVdb || s.validate;
    if (wantsVdb) checkVdbOutput(grid, targets.levels());  // before the work, not after it
    RefineArtifacts artifacts;
    RefineOutput out = refine(grid, targets, ro, wantsVdb ? &artifacts : nullptr);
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
            warn("the kept region has " + std::to_string(nm.count) + " non-manifold edges, where kept hexes meet along an "
                 "edge only (e.g. " + fmt3(model.mesh.position(nm.where[0])) + " to " +
                 fmt3(model.mesh.position(nm.where[1])) + "); solvers accept them, contact searches and remeshers may not");
    }
    phase("blocks and sets", t0);

    // --- outputs -------------------------------------------------------------------------
    FeWriteInfo info;
    info.title = "hexrefine mesh of " + (s.input.empty() ? sum.targetSource : s.input);
    for (const auto& [k, v] : sum.notes) info.info.push_back(k + ": " + v);
    info.info.push_back("base grid " + std::to_string(grid.dims[0]) + "x" + std::to_string(grid.dims[1]) + "x" +
                        std::to_string(grid.dims[2]) + ", cell " + fmt(grid.cellSize) + ", origin " + fmt3(grid.origin) +
                        ", keep " + keepName(s.keep));
    const std::vector<SplitCell> records = splitRecords(targets);
    CommitGroup files;  // every output and the report appear together, or none does
    std::vector<std::string> temps;
    for (const std::string& o : s.outputs) temps.push_back(files.add(o).tempPath());
    auto isExodus = [&](size_t k) {
        const std::string e = extensionOf(s.outputs[k]);
        return e == ".exo" || e == ".e";
    };
    std::optional<SliceImage> slice;  // made once for .png and .exr alike (never on the Exodus task)
    auto writeOutput = [&](size_t k) {
        const std::string e = extensionOf(s.outputs[k]);
        const std::string& tmp = temps[k];
        if (e == ".vtu") writeVtu(tmp, model.mesh, model.scaledJacobian, records, {}, s.keep == Keep::All);
        else if (isExodus(k)) writeExodus(tmp, model, info);
        else if (e == ".msh") writeGmsh(tmp, model, info);
        else if (e == ".inp") writeAbaqus(tmp, model, info);
        else if (e == ".vdb") writeRefinementVdb(tmp, grid, targets, artifacts, out.mesh, out.scaledJacobian);
        else {
            if (!slice) {
                SliceSpec sl;
                if (s.slice) sl = *s.slice;
                else sl.value = grid.origin[2] + 0.5 * double(grid.dims[2]) * grid.cellSize;
                slice = sliceMesh(model.mesh, sl);
                if (levelSet) overlaySurface(*slice, *levelSet, lsScale);
            }
            if (e == ".exr") writeSliceExr(tmp, *slice, model.mesh, model.scaledJacobian);
            else writeSlicePng(tmp, *slice, model.mesh, model.scaledJacobian);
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
            cpuMark = processCpuSeconds();
            progress("writing " + s.outputs[k], 0.75 + 0.2 * double(k) / double(s.outputs.size()));
            writeOne(k);
            phase("write " + s.outputs[k], t0);
        }
    } else {
        t0 = Clock::now();
        cpuMark = processCpuSeconds();
        progress("writing " + std::to_string(s.outputs.size()) + " outputs", 0.75);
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
        phase("write " + std::to_string(s.outputs.size()) + " outputs", t0);  // the report lists them
    }
    if (s.validate) {
        t0 = Clock::now();
        cpuMark = processCpuSeconds();
        progress("validating", 0.97);
        ValidateOptions vo;
        vo.coverage = coverageFromSplitCells(out.mesh.unitShift, records);
        vo.sj = &out.scaledJacobian;
        result.validation = validate(out.mesh, vo);
        result.validated = true;
        phase("validation", t0);
    }
    sum.outputs = s.outputs;
    sum.warnings = result.warnings;
    sum.totalSeconds = since(start);
    if (!s.report.empty()) {
        std::ofstream r(files.add(s.report).tempPath());
        r << toJson(sum, result.validated ? &result.validation : nullptr);
        r.close();
        if (!r) throw IoError("cannot write " + s.report);
    }
    files.commitAll();
    progress("done", 1.0);
    return result;
}

}  // namespace

}  // namespace hexrefine::io
