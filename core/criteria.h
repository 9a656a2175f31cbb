// criteria.h: which cells of each level must be split, from a volume.
//
// Criteria are evaluated at every level on that level's own cells, so refinement hugs
// the surface all the way down, as an octree mesher's does: a level-L cell is split
// when a sample inside it asks for a cell size below level L's.
//
// Surface samples are where the zero level set crosses the level set's voxel lattice
// (linear interpolation along each voxel edge with a sign change); a sample marks the
// cells within half a voxel of it. At each sample:
//  - surface:   every level down to --levels N;
//  - curvature: the cell size must not exceed R/K, R the smallest principal curvature
//               radius there (OpenVDB's curvature stencil on a copy smoothed by a
//               one-voxel Gaussian: the finest cell is two voxels, and a surface made of
//               facets should not have its creases taken for features),
//               K = --curvature-cells;
//  - thickness: the cell size must not exceed t/M, t the local thickness: the distance
//               from the sample along the inward normal to where the level set turns
//               positive again (the opposite surface), M = --thickness-cells. Unlike a
//               medial-axis measure it does not call the edges of a thick block thin.
// A feature grid (fog, density, mask) asks for level L wherever its value >= T_L, over
// each active voxel's box. All of it runs in parallel over leaf nodes.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include <openvdb/openvdb.h>

#include "core/mesh.h"
#include "core/targets.h"

namespace hexrefine {

struct CriteriaOptions {
    int levels = 2;              // the deepest level the level-set criteria ask for
    bool surface = true;
    bool curvature = false;
    bool thickness = false;
    double curvatureCells = 4.0;
    double thicknessCells = 3.0;
    const openvdb::FloatGrid* feature = nullptr;  // values compared with the thresholds
    std::vector<double> featureThresholds;        // T_1 <= T_2 <= ...: value >= T_L asks level L
    // Called once the level every sample and feature voxel asks for is known and before
    // any cell is marked (marking is what grows with the levels), with the estimated
    // number of cells each level L will split: the caller refuses (throws) a run that
    // cannot fit, before it has cost anything.
    std::function<void(const std::vector<double>& splitCellsPerLevel)> beforeMarking;

    // A rank's share of a distributed run (dist/volume_share.h): only the samples whose
    // voxel lies in `ownedVoxels` (level set index space) and the feature voxels in
    // `ownedFeatureVoxels` (the feature grid's) are taken, so that the shares of all
    // ranks take each exactly once; the grids must hold the stencils' ghost around them.
    // The counts and minima of the shares are combined through the two hooks (element-wise
    // sum and min over all ranks, the same on every rank) before they are used, and the
    // targets returned are this rank's part: the union over ranks is the whole run's.
    // Unset: the whole grids, nothing to combine.
    const openvdb::CoordBBox* ownedVoxels = nullptr;
    const openvdb::CoordBBox* ownedFeatureVoxels = nullptr;
    std::function<void(std::vector<int64_t>&)> sumOverRanks;
    std::function<void(std::vector<double>&)> minOverRanks;
};

struct CriteriaReport {
    int64_t surfaceSamples = 0;
    int64_t featureVoxels = 0;
    double minCurvatureRadius = 0;  // over samples (0: not evaluated)
    double minThickness = 0;
    std::vector<int64_t> samplesPerLevel;  // samples by the level they ask for
};

RefinementTargets evaluateCriteria(const GridSpec& grid, const openvdb::FloatGrid* levelSet,
                                   const CriteriaOptions& options, CriteriaReport* report = nullptr);

}  // namespace hexrefine
