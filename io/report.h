// report.h: the summary of a run, as text for people and JSON for scripts.
//
// What a meshing engineer looks at first: the base grid, cells per level, hexes and
// nodes, the scaled Jacobian (min, mean, histogram, counts below 0.2 and 0.4), and
// where the time went.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "core/mesh.h"
#include "core/refine_options.h"
#include "core/validate.h"

namespace hexrefine::io {

// One rank of a distributed run: what it owned and what it cost. Measurements of the run
// (like the timings), not of the mesh: the report's "ranks" section.
struct RankSummary {
    std::array<int64_t, 3> lo{}, hi{};  // owned base cells [lo, hi)
    int64_t hexes = 0, nodes = 0;       // of the refined mesh, owned by the rank
    int64_t peakBytes = 0;              // peak resident memory of the process
    int64_t inputBytes = 0;             // of the input volumes it held once read (its shares)
    // Bytes exchanged before the refinement (the input's figures and the targets), in it,
    // and after it: the join to rank 0, or without one the per-rank FE pieces and the
    // summary's reductions.
    int64_t sentInput = 0, receivedInput = 0;
    int64_t sentRefine = 0, receivedRefine = 0, sentOutput = 0, receivedOutput = 0;
    // Rank 0 of a run whose joined files are streamed: the most bytes of them it held at
    // once (one window; io/fe_writers.h). 0 elsewhere.
    int64_t outputWindowBytes = 0;
};

struct RunSummary {
    GridSpec grid;
    std::string targetSource;
    std::vector<int64_t> targetCellsPerLevel;  // base cells with target exactly L
    RefineReport refine;
    int64_t hexes = 0, nodes = 0;
    std::vector<int64_t> hexesPerLevel;
    std::array<int64_t, kHexOriginCount> hexesPerOrigin{};
    QualityStats quality;
    std::vector<Phase> extraPhases;  // input, criteria, writing, validation
    std::vector<std::string> outputs;
    double totalSeconds = 0;
    // The FE model, when one was built (counts of the kept mesh).
    std::string keep;
    int64_t keptHexes = -1, keptNodes = -1;
    int64_t nonManifoldEdges = -1;  // of the kept region's boundary
    std::vector<std::pair<std::string, int64_t>> blocks, sideSets, nodeSets;
    std::vector<std::pair<std::string, std::string>> notes;  // "level set", "criteria", ...
    std::vector<std::string> warnings;
    std::vector<RankSummary> ranks;  // distributed runs only, by rank
    // Each rank's own timed stages (the same names as the time table's, which are rank
    // 0's): a stage that waits in a collective for a slower rank shows it here.
    std::vector<std::vector<Phase>> rankPhases;
};

// Counts of the refined mesh (hexes per level and per template). The quality figures
// are the caller's: of the kept mesh the user gets.
RunSummary summarize(const GridSpec& grid, const HexMesh& mesh, const RefineReport& report);

std::string formatSummary(const RunSummary& s);
std::string toJson(const RunSummary& s, const ValidationReport* validation = nullptr);

}  // namespace hexrefine::io
