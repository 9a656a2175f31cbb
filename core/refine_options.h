// refine_options.h: the knobs of two-refinement, and what a run reports.
//
// The defaults are the algorithm as hexrefine defines it (the paper plus the three
// rules of the design notes). The switches exist so tests can show what each rule is
// for: turning one off must make a validator fail somewhere.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace hexrefine {

struct RefineOptions {
    int threads = 0;                 // 0: all cores
    int paddingFineLayers = 3;       // layers of level L+1 cells kept uniform around R_{L+1}
    bool propagation = true;         // paper 3.6
    bool inheritTags = true;         // notes, rule 2
    bool oneSidedBoundaryPlane = true;  // notes, rule 3 (last odd plane on the boundary)
    bool boundaryThreeTemplateRule = true;  // notes, rule 3 (mark U at the boundary)
    // Called from the calling thread between stages: (stage, fraction of the run done).
    std::function<void(const std::string&, double)> progress;
};

struct LevelStats {
    int64_t regionCells = 0;       // cells of this level split 1-to-8 (R_L)
    int64_t finalCells = 0;        // cells of this level that end here
    std::array<int64_t, 3> markedNodes{0, 0, 0};  // lattice node marks per pass
    std::array<int64_t, 3> templatedCells{0, 0, 0};
    int64_t threeTemplates = 0;
    int64_t fixupMarks = 0;
    int64_t fixupRounds = 0;       // Jacobi rounds of fix-ups, over the three passes (each one
                                   // exchange of new marks in a distributed run)
    int64_t propagatedMarks = 0;  // reference refiner: marks added by propagation
    int64_t gatheredMarks = 0;    // production refiner: propagation marks from a neighbour cell
    int64_t retemplateViolations = 0;  // marks that would touch the previous level's hexes
};

// Wall-clock and CPU time of a stage: cpu / wall ~ how many cores it kept busy.
struct Phase {
    std::string name;
    double seconds = 0, cpuSeconds = 0;
};

// CPU time of the whole process so far (all threads).
double processCpuSeconds();

struct RefineReport {
    std::vector<LevelStats> levels;
    std::vector<Phase> phases;
    int64_t markBytes = 0;  // memory of the sparse mark trees
    int64_t retemplateViolations() const {
        int64_t n = 0;
        for (const auto& l : levels) n += l.retemplateViolations;
        return n;
    }
};

}  // namespace hexrefine
