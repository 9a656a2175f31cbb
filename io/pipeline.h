// pipeline.h: one hexrefine run, from input files to written outputs.
//
// Stages (each timed): read the input (a .vdb level set and/or feature grid, a surface
// mesh turned into a level set, or explicit target levels); choose the base grid from
// the volume; evaluate the criteria level by level; refine; keep the hexes asked for and
// build blocks and sets; write every output to a temporary file; validate if asked; move
// all outputs into place together. Everything that can be refused early (unknown output
// types, unwritable paths, grids too big for the machine) is refused before any work.
#pragma once

#include <array>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/comm.h"
#include "core/criteria.h"
#include "core/fe_model.h"
#include "core/refine_options.h"
#include "core/slice.h"
#include "core/validate.h"
#include "io/report.h"
#include "io/vdb_io.h"

namespace hexrefine::io {

struct JobSpec {
    // Input: a volume or mesh file, or explicit targets on --dims.
    std::string input;
    std::string gridName;                 // --grid: the level set in a .vdb input
    std::string featureGrid;              // --feature-grid NAME or FILE.vdb:NAME
    std::vector<double> featureLevels;    // --feature-levels T1,T2,...
    std::string targetLevels;             // --target-levels FILE.vdb[:GRID]
    std::vector<RefineBox> boxes;         // --refine-box

    // Base grid.
    std::optional<double> cellSize;       // --cell-size
    std::optional<int64_t> cells;         // --cells along the longest axis (default 32)
    int64_t bboxExpand = 2;               // --bbox-expand cells of margin
    std::optional<std::array<double, 3>> origin;
    std::optional<std::array<int64_t, 3>> dims;

    // Criteria.
    int levels = 2;
    bool surface = false, curvature = false, thickness = false;  // none given: surface
    double curvatureCells = 4.0, thicknessCells = 3.0;
    double voxelsPerCell = 2.0;  // mesh input: level-set voxels per finest cell
    bool allowOpen = false;      // accept an open surface mesh

    // Output.
    Keep keep = Keep::All;
    BlockMode blocks = BlockMode::Level;
    std::vector<std::string> outputs;
    std::string report;  // JSON
    std::optional<SliceSpec> slice;
    bool validate = false;
    double maxMemory = 0;
    RefineOptions refine;

    // Distributed runs (mpirun): rank boxes PX x PY x PZ, whose product must be the rank
    // count; none: boxes balanced by estimated output hexes (dist/decomposition.h).
    std::optional<std::array<int, 3>> decomp;
    // Each Exodus output as one file per rank, FILE.P.r (io/paths.h: rankFileName), in
    // place of the joined file.
    bool perRank = false;
};

// In a distributed run, the summary and the validation are complete on rank 0 only (the
// other ranks hold their own part's figures).
struct JobResult {
    RunSummary summary;
    bool validated = false;
    ValidationReport validation;
    std::vector<std::string> warnings;
};

using ProgressFn = std::function<void(const std::string&, double)>;

// Output types hexrefine writes, by extension; throws InputError otherwise.
void checkOutputPath(const std::string& path);

// comm: the ranks of an MPI run (every rank calls runJob; rank 0 writes the files and
// gets the result; the others get an empty result). Null or one rank: a plain run.
JobResult runJob(const JobSpec& spec, const ProgressFn& progress = {},
                 const std::function<void(const std::string&)>& warn = {}, Comm* comm = nullptr);

}  // namespace hexrefine::io
