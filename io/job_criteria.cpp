// job_criteria.cpp: the criteria stage. The level set's and feature grid's criteria
// give each base cell its level (core/criteria), checked against the machine between
// sampling and marking; the run summary gets what they found.
#include "core/criteria.h"
#include "core/errors.h"
#include "io/job_stages.h"

namespace hexrefine::io::stage {

void criteriaStage(const JobSpec& s, const JobPlan& plan, JobInput& in, JobLog& log, Comm* comm) {
    const GridSpec& grid = in.grid;
    RefinementTargets& targets = in.targets;
    const openvdb::FloatGrid::Ptr& levelSet = in.levelSet;
    openvdb::FloatGrid::Ptr& feature = in.feature;
    const double lsScale = in.lsScale;
    RunSummary& sum = log.sum();
    CriteriaReport crep;
    const auto t0 = Clock::now();
    log.cpuMark = processCpuSeconds();
    log.progress("criteria", 0.05);
    CriteriaOptions co;
    co.levels = s.levels;
    co.surface = plan.surfaceCriterion;
    co.curvature = s.curvature;
    co.thickness = s.thickness;
    co.curvatureCells = s.curvatureCells;
    co.thicknessCells = s.thicknessCells;
    co.feature = feature.get();
    co.featureThresholds = s.featureLevels;
    // Each rank takes its shares' samples and voxels; the counts and minima are combined
    // as they are needed, in lockstep (a rank that failed alone would leave the others
    // waiting), and the targets afterwards (dist/volume_share.h).
    const bool split = comm && comm->size() > 1;
    if (split) {
        co.ownedVoxels = &in.levelSetShare.owned;
        co.ownedFeatureVoxels = &in.featureShare.owned;
        co.sumOverRanks = [comm](std::vector<int64_t>& v) { dist::sumOverRanks(comm, v); };
        co.minOverRanks = [comm](std::vector<double>& v) { dist::minOverRanks(comm, v); };
    }
    co.beforeMarking = [&](const std::vector<double>& cells) {
        if (split) comm->inLockstep = false;  // the same figures on every rank: a refusal is alike
        checkFeasible(grid, int(cells.size()), estimateFromSplitCells(grid, cells), s.maxMemory);
        if (split) comm->inLockstep = true;
    };
    // Targets are base-cell indices: the same in any units. Lengths come back in the level set's.
    if (feature && lsScale != 1.0) feature->transform().postScale(lsScale);
    if (split) comm->inLockstep = true;
    targets = evaluateCriteria(scaledGrid(grid, lsScale), levelSet.get(), co, &crep);
    if (split) {
        targets = dist::targetsOverRanks(comm, targets);
        comm->inLockstep = false;
    }
    crep.minCurvatureRadius /= lsScale;
    crep.minThickness /= lsScale;
    if (levelSet && targets.levels() > 0) {
        const double finest = grid.cellSize / double(int64_t(1) << targets.levels());
        const double lsVoxel = levelSet->voxelSize()[0] / lsScale;
        if (lsVoxel > finest * 1.01)
            log.warn("the level set's voxel size " + fmt(lsVoxel) + " is coarser than the finest cell " +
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
    // A share: later stages read the part they need, from the file or (a surface's) from
    // every rank's slab, which is kept for them.
    if (in.levelSetClipped && !(in.levelSetSlabs && (plan.needsLevelSet || hasSlices(s)))) in.levelSet.reset();
    sum.targetCellsPerLevel = baseCellsPerLevel(targets);
    log.phase("criteria", t0);
    checkFeasible(grid, targets.levels(), estimateFromTargets(grid, targets), s.maxMemory);
    if (targets.levels() == 0) log.warn("no criterion marked any cell: the mesh is the base grid");
}

}  // namespace hexrefine::io::stage
