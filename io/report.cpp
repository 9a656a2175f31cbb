#include "io/report.h"

#include <nlohmann/json.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <array>
#include <cstdio>
#include <sstream>

namespace hexrefine::io {

namespace {

std::string thousands(int64_t v) {
    std::string s = std::to_string(v < 0 ? -v : v);
    for (int i = int(s.size()) - 3; i > 0; i -= 3) s.insert(size_t(i), ",");
    return (v < 0 ? "-" : "") + s;
}

std::string fixed(double v, int digits) {
    char b[64];
    std::snprintf(b, sizeof b, "%.*f", digits, v);
    return b;
}

}  // namespace

RunSummary summarize(const GridSpec& grid, const HexMesh& mesh, const RefineReport& report) {
    RunSummary s;
    s.grid = grid;
    s.refine = report;
    s.hexes = int64_t(mesh.hexCount());
    s.nodes = int64_t(mesh.nodes.size());
    struct Counts {
        std::array<int64_t, 256> level{};
        std::array<int64_t, kHexOriginCount> origin{};
    };
    const Counts c = tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, mesh.level.size(), 1 << 16), Counts{},
        [&](const auto& r, Counts acc) {
            for (size_t h = r.begin(); h != r.end(); ++h) {
                ++acc.level[mesh.level[h]];
                ++acc.origin[size_t(mesh.origin[h])];
            }
            return acc;
        },
        [](Counts a, const Counts& b) {
            for (size_t i = 0; i < a.level.size(); ++i) a.level[i] += b.level[i];
            for (size_t i = 0; i < a.origin.size(); ++i) a.origin[i] += b.origin[i];
            return a;
        });
    for (size_t L = 0; L < c.level.size(); ++L)
        if (c.level[L]) s.hexesPerLevel.resize(L + 1, 0);
    for (size_t L = 0; L < s.hexesPerLevel.size(); ++L) s.hexesPerLevel[L] = c.level[L];
    s.hexesPerOrigin = c.origin;
    return s;
}

std::string formatSummary(const RunSummary& s) {
    std::ostringstream o;
    o << "base grid      " << s.grid.dims[0] << " x " << s.grid.dims[1] << " x " << s.grid.dims[2] << " = "
      << thousands(s.grid.cellCount()) << " cells of size " << s.grid.cellSize << ", origin (" << s.grid.origin[0]
      << ", " << s.grid.origin[1] << ", " << s.grid.origin[2] << ")\n";
    for (const auto& [k, v] : s.notes) {
        std::string key = k;
        key.resize(std::max<size_t>(k.size() + 1, 15), ' ');
        o << key << v << "\n";
    }
    if (!s.targetSource.empty()) o << "targets        " << s.targetSource << "\n";
    for (size_t L = 1; L < s.targetCellsPerLevel.size(); ++L)
        if (s.targetCellsPerLevel[L])
            o << "               " << thousands(s.targetCellsPerLevel[L]) << " base cells at level " << L << "\n";
    o << "levels         level  split 1-to-8  final cells  marked nodes X/Y/Z       3-templates  hexes\n";
    for (size_t L = 0; L < s.refine.levels.size(); ++L) {
        const LevelStats& l = s.refine.levels[L];
        char b[256];
        std::snprintf(b, sizeof b, "               %5zu  %12s  %11s  %24s  %11s  %s\n", L, thousands(l.regionCells).c_str(),
                      thousands(l.finalCells).c_str(),
                      (thousands(l.markedNodes[0]) + "/" + thousands(l.markedNodes[1]) + "/" +
                       thousands(l.markedNodes[2]))
                          .c_str(),
                      thousands(l.threeTemplates).c_str(),
                      thousands(L < s.hexesPerLevel.size() ? s.hexesPerLevel[L] : 0).c_str());
        o << b;
    }
    o << "mesh           " << thousands(s.hexes) << " hexes, " << thousands(s.nodes) << " nodes";
    if (s.keptHexes >= 0)
        o << "; kept (" << s.keep << ") " << thousands(s.keptHexes) << " hexes, " << thousands(s.keptNodes) << " nodes";
    o << "\n";
    if (!s.blocks.empty()) {
        o << "blocks        ";
        for (const auto& [n, c] : s.blocks) o << " " << n << " " << thousands(c) << ";";
        o << "\n";
    }
    if (!s.sideSets.empty()) {
        o << "side sets     ";
        for (const auto& [n, c] : s.sideSets) o << " " << n << " " << thousands(c) << ";";
        o << "\n";
    }
    if (s.nonManifoldEdges >= 0)
        o << "boundary       " << thousands(s.nonManifoldEdges) << " non-manifold edges (kept hexes meeting along an edge only)\n";
    o << "templates     ";
    for (int k = 0; k < kHexOriginCount; ++k)
        if (s.hexesPerOrigin[size_t(k)])
            o << " " << hexOriginName(HexOrigin(k)) << " " << thousands(s.hexesPerOrigin[size_t(k)]) << ";";
    o << "\n";
    const QualityStats& q = s.quality;
    o << "scaled Jacobian min " << fixed(q.minSJ, 4) << ", mean " << fixed(q.meanSJ, 4) << ", below 0.2: "
      << thousands(q.below02) << ", below 0.4: " << thousands(q.below04) << "\n";
    int64_t most = 1;
    for (int64_t c : q.histogram) most = std::max(most, c);
    for (int b = 0; b < 10; ++b) {
        if (!q.histogram[size_t(b)]) continue;
        const int bar = int(40.0 * double(q.histogram[size_t(b)]) / double(most) + 0.5);
        o << "  " << fixed(b / 10.0, 1) << "-" << fixed((b + 1) / 10.0, 1) << "  " << std::string(size_t(std::max(bar, 1)), '#')
          << std::string(size_t(40 - std::max(bar, 1)), ' ') << "  " << thousands(q.histogram[size_t(b)]) << "\n";
    }
    o << "time           stage                        wall s    cpu s   cores\n";
    double total = 0;
    for (const auto* list : {&s.refine.phases, &s.extraPhases})
        for (const Phase& p : *list) {
            char b[160];
            std::snprintf(b, sizeof b, "               %-26s %8.3f %8.3f %7.2f\n", p.name.substr(0, 26).c_str(), p.seconds,
                          p.cpuSeconds, p.seconds > 0 ? p.cpuSeconds / p.seconds : 0.0);
            o << b;
            total += p.seconds;
        }
    o << "               total                      " << fixed(s.totalSeconds > 0 ? s.totalSeconds : total, 3) << "\n";
    if (!s.ranks.empty()) {
        o << "ranks          rank  owned base cells               hexes      peak MB  MB sent (refine, output)\n";
        for (size_t r = 0; r < s.ranks.size(); ++r) {
            const RankSummary& k = s.ranks[r];
            char b[200];
            std::snprintf(b, sizeof b, "               %4zu  [%lld,%lld)x[%lld,%lld)x[%lld,%lld)", r, (long long)k.lo[0],
                          (long long)k.hi[0], (long long)k.lo[1], (long long)k.hi[1], (long long)k.lo[2], (long long)k.hi[2]);
            std::string line = b;
            line.resize(std::max<size_t>(line.size(), 48), ' ');
            std::snprintf(b, sizeof b, " %12s %10.1f  %.3f, %.3f\n", thousands(k.hexes).c_str(), double(k.peakBytes) / 1e6,
                          double(k.sentRefine) / 1e6, double(k.sentOutput) / 1e6);
            o << line << b;
        }
    }
    for (const auto& out : s.outputs) o << "wrote          " << out << "\n";
    for (const auto& w : s.warnings) o << "warning        " << w << "\n";
    return o.str();
}

std::string toJson(const RunSummary& s, const ValidationReport* v) {
    // nlohmann's ordered_json escapes every string (control characters, quotes, invalid
    // UTF-8 replaced) and writes a non-finite number as null, so any path or message
    // gives valid JSON.
    using Json = nlohmann::ordered_json;
    Json j;
    j["grid"] = {{"dims", s.grid.dims}, {"cell_size", s.grid.cellSize}, {"origin", s.grid.origin}};
    j["targets"] = {{"source", s.targetSource}, {"base_cells_per_level", s.targetCellsPerLevel}};
    Json levels = Json::array();
    for (size_t L = 0; L < s.refine.levels.size(); ++L) {
        const LevelStats& l = s.refine.levels[L];
        levels.push_back({{"level", L},
                          {"split_cells", l.regionCells},
                          {"final_cells", l.finalCells},
                          {"marked_nodes", l.markedNodes},
                          {"three_templates", l.threeTemplates},
                          {"fixup_rounds", l.fixupRounds},
                          {"hexes", L < s.hexesPerLevel.size() ? s.hexesPerLevel[L] : 0}});
    }
    j["levels"] = levels;
    j["hexes"] = s.hexes;
    j["nodes"] = s.nodes;
    if (s.keptHexes >= 0) {
        j["keep"] = s.keep;
        j["kept_hexes"] = s.keptHexes;
        j["kept_nodes"] = s.keptNodes;
        j["non_manifold_edges"] = s.nonManifoldEdges;
    }
    auto namedCounts = [](const std::vector<std::pair<std::string, int64_t>>& v) {
        Json o = Json::object();
        for (const auto& [name, n] : v) o[name] = n;
        return o;
    };
    j["blocks"] = namedCounts(s.blocks);
    j["side_sets"] = namedCounts(s.sideSets);
    j["node_sets"] = namedCounts(s.nodeSets);
    Json notes = Json::object();
    for (const auto& [k, text] : s.notes) notes[k] = text;
    j["notes"] = notes;
    j["warnings"] = s.warnings;
    Json perTemplate = Json::object();
    for (int k = 0; k < kHexOriginCount; ++k) perTemplate[hexOriginName(HexOrigin(k))] = s.hexesPerOrigin[size_t(k)];
    j["hexes_per_template"] = perTemplate;
    const QualityStats& q = s.quality;
    j["scaled_jacobian"] = {{"min", q.minSJ},
                            {"mean", q.meanSJ},
                            {"max", q.maxSJ},
                            {"below_0.2", q.below02},
                            {"below_0.4", q.below04},
                            {"histogram", {{"bin_width", 0.1}, {"counts", q.histogram}}}};
    auto addPhases = [](Json& to, const std::vector<Phase>& phases) {
        for (const Phase& p : phases) to[p.name] = {{"wall", p.seconds}, {"cpu", p.cpuSeconds}};
    };
    Json seconds = Json::object();
    for (const auto* list : {&s.refine.phases, &s.extraPhases}) addPhases(seconds, *list);
    seconds["total"] = s.totalSeconds;
    j["seconds"] = seconds;
    if (!s.ranks.empty()) {
        Json ranks = Json::array();
        for (size_t k = 0; k < s.ranks.size(); ++k) {
            const RankSummary& r = s.ranks[k];
            Json own = Json::object();
            if (k < s.rankPhases.size()) addPhases(own, s.rankPhases[k]);
            ranks.push_back({{"box", {{"lo", r.lo}, {"hi", r.hi}}},
                             {"hexes", r.hexes},
                             {"nodes", r.nodes},
                             {"peak_bytes", r.peakBytes},
                             {"input_bytes", r.inputBytes},
                             {"output_window_bytes", r.outputWindowBytes},
                             {"bytes_sent", {{"input", r.sentInput}, {"refine", r.sentRefine}, {"output", r.sentOutput}}},
                             {"bytes_received",
                              {{"input", r.receivedInput}, {"refine", r.receivedRefine}, {"output", r.receivedOutput}}},
                             {"seconds", own}});
        }
        j["ranks"] = ranks;
    }
    j["outputs"] = s.outputs;
    if (v)
        j["validation"] = {{"ok", v->ok()},
                           {"conforming", v->conforming()},
                           {"inverted_hexes", v->invertedHexes},
                           {"coverage_violations", v->coverageViolations},
                           {"volume", v->volume},
                           {"domain_volume", v->domainVolume}};
    return j.dump(2, ' ', false, Json::error_handler_t::replace) + "\n";
}

}  // namespace hexrefine::io
