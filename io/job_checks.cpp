// job_checks.cpp: everything refused from the options alone, before any file is read.
#include <sys/stat.h>

#include <algorithm>

#include "core/errors.h"
#include "io/atomic_file.h"
#include "io/job_stages.h"
#include "io/paths.h"

namespace hexrefine::io::stage {

JobPlan checkJob(const JobSpec& s) {
    if (s.outputs.empty()) throw InputError("no output given: add -o OUT.exo (or .vtu, .msh, .inp, .vdb, .exr)");
    if (s.perRank && std::none_of(s.outputs.begin(), s.outputs.end(), isExodusPath))
        throw InputError("--per-rank writes each .exo/.e output as one file per rank, and no -o is one: add "
                         "-o FILE.exo (for VTK pieces, -o FILE.pvtu needs no --per-rank)");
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
    return JobPlan{explicitTargets, needsLevelSet, levelSetOption, maxLevels, surfaceCriterion};
}

}  // namespace hexrefine::io::stage
