// job_input.cpp: the input stage. Explicit targets on --dims; or a .vdb level set and/or
// feature grid; or a surface mesh, checked and made a level set (in working units when
// its voxel is too small for OpenVDB). The base grid is chosen around the volume, and
// every size is checked against the machine before the work that needs it.
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/errors.h"
#include "core/surface_check.h"
#include "io/atomic_file.h"
#include "io/job_stages.h"
#include "io/paths.h"
#include "io/surface_mesh.h"
#include "io/vdb_io.h"
#include "dist/slab_fetch.h"

namespace hexrefine::io::stage {

namespace {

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

void readExplicitTargets(const JobSpec& s, JobInput& in, JobLog& log) {
    GridSpec& grid = in.grid;
    RunSummary& sum = log.sum();
    const auto t0 = Clock::now();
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
    in.targets = targetsFromBaseLevels(*tl.tree);
    sum.targetSource = s.targetLevels.empty() ? std::to_string(s.boxes.size()) + " refine box(es)"
                                              : s.targetLevels + " (grid '" + tl.gridName + "')";
    sum.targetCellsPerLevel = tl.cellsPerLevel;
    log.phase("read input", t0);
}

// A share of a grid held whole (a plain run, a level set made from a surface, or a .vdb
// whose file records no active box): split by its own active box, nothing clipped.
dist::VolumeShare shareOf(const openvdb::FloatGrid& g, Comm* comm) {
    const dist::LeafOrigins leaves = comm && comm->size() > 1 ? dist::leafOriginsOf(g) : dist::LeafOrigins{};
    return dist::volumeShare(g.evalActiveVoxelBoundingBox(), comm ? comm->rank() : 0, comm ? comm->size() : 1, 0,
                             &leaves);
}

// What part of a .vdb grid this rank reads (io/vdb_io.h's ReadBoxFn): its share of the
// active box the file records, grown by the ghost its criteria read
// (dist/volume_share.h), or all of it in a plain run or when the file records no box.
ReadBoxFn shareReader(const JobSpec& s, Comm* comm, bool levelSet, dist::VolumeShare& share, bool& clipped) {
    const int P = comm ? comm->size() : 1, rank = comm ? comm->rank() : 0;
    return [&s, P, rank, levelSet, &share, &clipped](
               const openvdb::math::Transform& xf, const openvdb::CoordBBox& active,
               const std::vector<std::array<int32_t, 3>>& leaves) -> std::optional<openvdb::CoordBBox> {
        const double v = xf.voxelSize()[0];
        if (P == 1 || active.empty() || !(v > 0) || !std::isfinite(v)) return std::nullopt;  // refused later, if bad
        int ghost = 0;
        if (levelSet) {
            // The base cell is at most the active box's longest side over --cells (the
            // surface lies inside the active box).
            const openvdb::Coord d = active.dim();
            const double longest = double(std::max({d.x(), d.y(), d.z()})) * v;
            const double cell = s.cellSize ? *s.cellSize : longest / double(s.cells.value_or(32));
            ghost = dist::levelSetGhostVoxels(s.curvature, s.thickness, s.thicknessCells, cell * 1.01 + v, v);
        }
        share = dist::volumeShare(active, rank, P, ghost, &leaves);
        clipped = true;
        return share.read;
    };
}

void readVolume(const JobSpec& s, const JobPlan& plan, JobInput& in, JobLog& log, Comm* comm) {
    GridSpec& grid = in.grid;
    openvdb::FloatGrid::Ptr& levelSet = in.levelSet;
    openvdb::FloatGrid::Ptr& feature = in.feature;
    std::string& levelSetSource = in.levelSetSource;
    double& lsScale = in.lsScale;
    RunSummary& sum = log.sum();
    auto t0 = Clock::now();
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
        if (sr.degenerate) log.warn(std::to_string(sr.degenerate) + " degenerate triangles in " + s.input + " (ignored)");
        if (sr.nonManifoldEdges)
            log.warn(s.input + " has " + std::to_string(sr.nonManifoldEdges) +
                 " non-manifold edges (three or more triangles on one edge)");
        if (sr.duplicates)
            log.warn(s.input + " repeats " + std::to_string(sr.duplicates) + " triangles (the corners of another, e.g. near " +
                 fmt3(sr.duplicate) + "); each is used once");
        if (sr.selfIntersections)
            log.warn(s.input + " intersects itself (" + (sr.uncheckedPairs ? "at least " : "") +
                 std::to_string(sr.selfIntersections) + " crossing triangle pairs, e.g. near " + fmt3(sr.intersection) +
                 "); the level set follows the union of the enclosed volumes");
        if (sr.uncheckedPairs)
            log.warn("the self-intersection check left " + std::to_string(sr.uncheckedPairs) + " triangle pairs of " +
                 s.input + " untested: too many triangles crowd one place (e.g. near " + fmt3(sr.unchecked) + ")");
        grid = baseGridFor(box, s);
        checkFeasible(grid, plan.maxLevels, estimateSize(grid, {}), s.maxMemory);
        const int N = plan.maxLevels;
        const double voxel = grid.cellSize / double(int64_t(1) << N) / s.voxelsPerCell;
        if (sr.openEdges) {
            std::ostringstream o;
            o << s.input << " is open: " << sr.openEdges << " edges border one triangle only, the largest hole spans "
              << fmt(sr.largestHole) << " (" << fmt(sr.largestHole / voxel) << " voxels) near " << fmt3(sr.hole);
            if (!s.allowOpen && sr.largestHole > 2 * voxel)
                throw InputError(o.str() + "; the inside of an open surface is undefined: close the holes, "
                                           "or pass --allow-open to let the level set decide");
            log.warn(o.str() + (sr.largestHole <= 2 * voxel ? "; holes this small close in the level set" : ""));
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
        if (plan.surfaceCriterion) {
            // Only the part of the surface inside the base grid is refined (--origin and
            // --dims may crop it).
            const WorldBox g = gridBox(grid);
            const double inGrid = s.origin || s.dims ? surfaceAreaWithin(surface.points, surface.triangles, g.lo, g.hi)
                                                     : area;
            SizeEstimate e = estimateSurfaceRefinement(grid, s.levels, inGrid);
            e.bytes += lsVoxels * 12.0;
            checkFeasible(grid, s.levels, e, s.maxMemory);
        }
        log.phase("read input", t0);
        t0 = Clock::now();
        log.cpuMark = processCpuSeconds();
        log.progress("level set from the surface", 0.02);
        lsScale = levelSetWorkingScale(voxel);
        if (lsScale != 1.0)
            for (auto& q : surface.points)
                for (double& c : q) c *= lsScale;
        // In slabs (core/surface_level_set.h); later readers ask the slabs for their part
        // (dist/slab_fetch.h), as a .vdb's share reads its file again.
        const int P = comm ? comm->size() : 1;
        const bool slabs = P > 1;
        std::optional<SurfaceSlabs> chosen;
        SlabPlan slabPlan = [&](const openvdb::CoordBBox& active, const std::vector<std::array<int32_t, 3>>& leaves) {
            const int ghost = dist::levelSetGhostVoxels(s.curvature, s.thickness, s.thicknessCells,
                                                        grid.cellSize * 1.01 + voxel, voxel);
            chosen = dist::surfaceSlabs(*comm, active, ghost, leaves);
            // From here the build is collective: a rank failing alone must end them all
            // (the input's own checks came before, alike on every rank).
            comm->inLockstep = true;
            return chosen;
        };
        levelSet = levelSetFromTriangles(surface.points, surface.triangles, voxel * lsScale, 3.0, interior,
                                         slabs ? &slabPlan : nullptr);
        levelSetSource = "from " + s.input + ", voxel " + fmt(voxel);
        bool empty = false;
        if (chosen) {
            const size_t me = size_t(comm->rank());
            in.levelSetShare.owned = chosen->owned[me];
            in.levelSetShare.read = chosen->read[me];
            in.levelSetClipped = true;
            in.levelSetSlabs = chosen;
            // A crossing needs an active voxel, so the crossings over the ranks tell both
            // (a scan of every voxel for the active count took each rank 0.02 s).
            empty = dist::zeroCrossingOverRanks(comm, zeroCrossingOwned(*levelSet, in.levelSetShare.owned),
                                                levelSet->voxelSize()[0])
                        .bounds.empty();
            comm->inLockstep = false;
        } else {
            empty = levelSet->activeVoxelCount() == 0 || zeroCrossing(*levelSet).bounds.empty();
        }
        if (empty) {  // made here: no NaN to fear
            double across = 0;
            for (int a = 0; a < 3; ++a) across = std::max(across, sr.hi[size_t(a)] - sr.lo[size_t(a)]);
            if (across < 4 * voxel)
                throw InputError("the level set of " + s.input + " is empty: the surface is " + fmt(across) +
                                 " across, under 4 voxels of " + fmt(voxel) + " (half the finest cell); use a smaller "
                                 "--cell-size or more --cells");
            throw InputError("the level set of " + s.input + " is empty: the surface encloses no volume at voxel size " +
                             fmt(voxel) + " (is it flat or open?)");
        }
        log.phase("level set", t0);
    } else if (ext == ".vdb") {
        // Each rank reads its share; the checks of the values and the base grid follow in
        // vdbBaseGrid, from every share's figures. With a feature grid the level set is
        // optional: used if the file has one.
        bool clipped = false;
        levelSet = readLevelSet(s.input, s.gridName, !s.gridName.empty() || s.featureGrid.empty(),
                                shareReader(s, comm, true, in.levelSetShare, clipped), &in.levelSetGrid);
        if (levelSet) {
            if (!clipped) in.levelSetShare = shareOf(*levelSet, comm);
            in.levelSetClipped = clipped;
            in.levelSetPath = s.input;
            levelSetSource = s.input + " (grid '" + levelSet->getName() + "', voxel " + fmt(levelSet->voxelSize()[0]) + ")";
        }
        if (!s.featureGrid.empty()) {
            bool featureClipped = false;
            feature = readFeatureGrid(s.featureGrid, s.input, shareReader(s, comm, false, in.featureShare, featureClipped));
            if (!featureClipped) in.featureShare = shareOf(*feature, comm);
        }
        in.vdb = true;
        log.phase("read input", t0);
    } else {
        throw InputError("unknown input type '" + s.input + "': give a .vdb level set or feature grid, or a surface "
                         "mesh (.stl, .obj, .off, .ply)");
    }
    if (!s.featureGrid.empty() && !feature) {
        feature = readFeatureGrid(s.featureGrid, "");
        in.featureShare = shareOf(*feature, comm);
    }
    if (fromMesh && !in.levelSetClipped) in.levelSetShare = shareOf(*levelSet, comm);  // whole: shared by the criteria
    if (levelSet && !in.vdb) sum.notes.push_back({"level set", levelSetSource});
    if (plan.needsLevelSet && !levelSet)
        throw InputError(plan.levelSetOption + " needs a level set to tell inside from outside, and " + s.input +
                         " gives only the feature grid: drop it, or add a level set grid (--grid NAME)");
    if (!levelSet && (s.surface || s.curvature || s.thickness))  // asked for, not the default
        throw InputError(std::string("--criterion ") + (s.surface ? "surface" : s.curvature ? "curvature" : "thickness") +
                         " needs a level set, and " + s.input + " gives only the feature grid: drop it, or add a "
                         "level set grid (--grid NAME)");
}

}  // namespace

JobInput readJobInput(const JobSpec& s, const JobPlan& plan, JobLog& log, Comm* comm) {
    JobInput in;
    log.cpuMark = processCpuSeconds();
    log.progress("reading input", 0.0);
    if (plan.explicitTargets) readExplicitTargets(s, in, log);
    else readVolume(s, plan, in, log, comm);
    for (const auto* g : {in.levelSet.get(), in.feature.get()})
        if (g) in.heldBytes += int64_t(g->memUsage());
    return in;
}

void vdbBaseGrid(const JobSpec& s, const JobPlan& plan, JobInput& in, JobLog& log, Comm* comm) {
    if (!in.vdb) return;
    const auto t0 = Clock::now();
    const openvdb::FloatGrid::Ptr& levelSet = in.levelSet;
    const openvdb::FloatGrid::Ptr& feature = in.feature;
    RunSummary& sum = log.sum();
    // The shares' figures first, on every rank (nothing here refuses the input; a rank
    // that fails alone, out of memory, must end them all: lockstep)...
    const bool split = comm && comm->size() > 1;
    if (split) comm->inLockstep = true;
    LevelSetDefects defects, featureCount;
    ZeroCrossing z;
    openvdb::CoordBBox featureBox;
    std::vector<int64_t> bytes{levelSet ? int64_t(levelSet->memUsage()) : 0};
    if (levelSet) {
        defects = dist::defectsOverRanks(comm, levelSetDefects(*levelSet, &in.levelSetShare.owned));
        z = dist::zeroCrossingOverRanks(comm, zeroCrossingOwned(*levelSet, in.levelSetShare.owned),
                                        levelSet->voxelSize()[0]);
    }
    if (feature) {
        featureCount = dist::defectsOverRanks(comm, levelSetDefects(*feature, &in.featureShare.owned));
        featureBox = dist::boundsOverRanks(comm, activeBoxWithin(*feature, in.featureShare.owned));
    }
    dist::sumOverRanks(comm, bytes);
    if (split) comm->inLockstep = false;
    // ... then the checks, alike on every rank.
    WorldBox box;
    double area = 0;
    if (levelSet) {
        const std::string what = "grid '" + levelSet->getName() + "' of " + s.input;
        refuseDefects(defects, what);
        if (z.bounds.empty()) throw InputError(what + " has no zero crossing: there is no surface inside its narrow band");
        box.add(z.bounds);
        area = z.area;
    }
    if (feature) {
        std::string path = s.input, name = s.featureGrid;
        splitGridSpec(s.featureGrid, path, name);
        if (featureCount.activeVoxels == 0)
            throw InputError("feature grid '" + feature->getName() + "' of " + path + " is empty (no active voxels)");
        if (!levelSet) box.add(worldBoundsOf(featureBox, feature->transform()));
        sum.notes.push_back({"feature grid", feature->getName() + ", " + std::to_string(featureCount.activeVoxels) +
                                                 " active voxels"});
    }
    GridSpec& grid = in.grid;
    grid = baseGridFor(box, s);
    checkFeasible(grid, plan.maxLevels, estimateSize(grid, {}), s.maxMemory);
    if (levelSet && plan.surfaceCriterion) {  // before the criteria, which would make most of it
        if (s.origin || s.dims) {  // cropped
            const WorldBox g = gridBox(grid);
            if (split) comm->inLockstep = true;
            area = dist::zeroCrossingOverRanks(comm, zeroCrossingOwned(*levelSet, in.levelSetShare.owned, &g),
                                               levelSet->voxelSize()[0]).area;
            if (split) comm->inLockstep = false;
        }
        SizeEstimate e = estimateSurfaceRefinement(grid, s.levels, area);
        e.bytes += double(bytes[0]);
        checkFeasible(grid, s.levels, e, s.maxMemory);
    }
    if (levelSet) sum.notes.push_back({"level set", in.levelSetSource});
    log.phase("base grid", t0);
}

bool hasSlices(const JobSpec& s) {
    return std::any_of(s.outputs.begin(), s.outputs.end(),
                       [](const std::string& o) { return extensionOf(o) == ".exr" || extensionOf(o) == ".png"; });
}

namespace {
// The index box a world box's samples read: the trilinear sampler's neighbours and a
// voxel for rounding, in whole leaves.
openvdb::CoordBBox samplesBox(const openvdb::math::Transform& xf, const WorldBox& box) {
    const openvdb::Vec3d lo = xf.worldToIndex(openvdb::Vec3d(box.lo[0], box.lo[1], box.lo[2]));
    const openvdb::Vec3d hi = xf.worldToIndex(openvdb::Vec3d(box.hi[0], box.hi[1], box.hi[2]));
    return dist::leafAligned(
        openvdb::CoordBBox(openvdb::Coord::floor(lo) - openvdb::Coord(2), openvdb::Coord::ceil(hi) + openvdb::Coord(2)));
}
}  // namespace

openvdb::FloatGrid::Ptr levelSetOver(const JobInput& in, const WorldBox* box) {
    if (!in.levelSetClipped) return in.levelSet;
    if (in.levelSetSlabs) throw InternalError("a surface's level set in slabs is read by every rank together");
    ReadBoxFn part = [box](const openvdb::math::Transform& xf, const openvdb::CoordBBox&,
                           const std::vector<std::array<int32_t, 3>>&) -> std::optional<openvdb::CoordBBox> {
        if (!box) return std::nullopt;
        return samplesBox(xf, *box);
    };
    return readLevelSet(in.levelSetPath, in.levelSetGrid, true, part);
}

openvdb::FloatGrid::Ptr levelSetOverAll(const JobInput& in, const WorldBox* box, bool wanted) {
    if (!in.levelSetSlabs) return wanted ? levelSetOver(in, box) : nullptr;
    const SurfaceSlabs& sl = *in.levelSetSlabs;
    openvdb::CoordBBox want;
    if (wanted && box) want = samplesBox(in.levelSet->transform(), *box);
    else if (wanted) want = readBoxesOfParts(sl);
    const int64_t sent = sl.comm->bytesSent, received = sl.comm->bytesReceived;
    dist::growSlabOver(*sl.comm, *in.levelSet, sl, want);  // the slab grows: its read box stays exact
    in.fetchedSent += sl.comm->bytesSent - sent;
    in.fetchedReceived += sl.comm->bytesReceived - received;
    return wanted ? in.levelSet : nullptr;
}

}  // namespace hexrefine::io::stage
