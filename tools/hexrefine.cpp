// hexrefine: the command line over the library.
//
//   hexrefine refine --dims NX,NY,NZ [--cell-size H] [--origin X,Y,Z]
//                    (--target-levels FILE.vdb[:GRID] | --refine-box I0,J0,K0:I1,J1,K1=L ...)
//                    [--threads N] -o OUT.vtu [-o OUT.vdb] [--validate] [--report R.json]
//   hexrefine check MESH.vtu [--min-sj X]
//
// Exit status: 0 success, 1 a check failed, 2 bad input or usage, 3 internal error.
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/limits.h"
#include "core/refiner.h"
#include "core/validate.h"
#include "io/atomic_file.h"
#include "io/report.h"
#include "io/vdb_io.h"
#include "io/vtu.h"

using namespace hexrefine;

namespace {

const char* kUsage =
    "usage:\n"
    "  hexrefine refine --dims NX,NY,NZ [--cell-size H] [--origin X,Y,Z]\n"
    "                   (--target-levels FILE.vdb[:GRID] | --refine-box I0,J0,K0:I1,J1,K1=L ...)\n"
    "                   [--threads N] -o OUT.vtu [-o OUT.vdb] [--validate] [--report FILE.json]\n"
    "                   [--max-memory BYTES] [--quiet]\n"
    "  hexrefine check MESH.vtu [--min-sj X]\n"
    "  hexrefine --help | --version\n"
    "\n"
    "refine   two-refinement of a Cartesian grid: every base cell with target level L ends\n"
    "         as cubes of size H/2^L or finer, with transitions of scaled Jacobian >= 0.408.\n"
    "         --refine-box marks cells I0<=i<I1, J0<=j<J1, K0<=k<K1 (repeatable; deeper wins).\n"
    "         Outputs by extension: .vtu (mesh), .vdb (levels, regions, marks, quality).\n"
    "check    validates a .vtu mesh: conformity, Jacobians, scaled Jacobian, coverage of the\n"
    "         recorded target levels, volume.\n";

struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

double parseNumber(const std::string& s, const std::string& what) {
    if (s.empty()) throw UsageError(what + ": empty value");
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(s.c_str(), &end);
    if (end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(v))
        throw UsageError(what + ": '" + s + "' is not a number");
    return v;
}

int64_t parseWhole(const std::string& s, const std::string& what) {
    const double v = parseNumber(s, what);
    if (v != std::floor(v) || std::abs(v) > 9e15) throw UsageError(what + ": '" + s + "' is not a whole number");
    return int64_t(v);
}

std::vector<std::string> split(const std::string& s, char sep) {
    std::vector<std::string> out;
    std::string cur;
    for (char c : s) {
        if (c == sep) {
            out.push_back(cur);
            cur.clear();
        } else {
            cur += c;
        }
    }
    out.push_back(cur);
    return out;
}

std::array<int64_t, 3> parseTriple(const std::string& s, const std::string& what) {
    const auto parts = split(s, ',');
    if (parts.size() != 3) throw UsageError(what + ": expected three comma-separated values, got '" + s + "'");
    return {parseWhole(parts[0], what), parseWhole(parts[1], what), parseWhole(parts[2], what)};
}

std::array<double, 3> parseTripleReal(const std::string& s, const std::string& what) {
    const auto parts = split(s, ',');
    if (parts.size() != 3) throw UsageError(what + ": expected three comma-separated values, got '" + s + "'");
    return {parseNumber(parts[0], what), parseNumber(parts[1], what), parseNumber(parts[2], what)};
}

std::string extensionOf(const std::string& p) {
    const auto slash = p.find_last_of('/');
    const auto dot = p.find_last_of('.');
    if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
    std::string e = p.substr(dot);
    for (char& c : e) c = char(std::tolower(c));
    return e;
}

// A progress bar on stderr, only when it is a terminal.
class ProgressBar {
public:
    explicit ProgressBar(bool enabled) : on_(enabled && isatty(STDERR_FILENO)) {}
    void operator()(const std::string& stage, double f) {
        if (!on_) return;
        const int w = 30, n = int(std::clamp(f, 0.0, 1.0) * w + 0.5);
        std::fprintf(stderr, "\r[%s%s] %3d%% %-40s", std::string(size_t(n), '#').c_str(),
                     std::string(size_t(w - n), ' ').c_str(), int(f * 100 + 0.5), stage.c_str());
        std::fflush(stderr);
        dirty_ = true;
    }
    void clear() {
        if (on_ && dirty_) std::fprintf(stderr, "\r%80s\r", "");
        dirty_ = false;
    }
    ~ProgressBar() { clear(); }

private:
    bool on_, dirty_ = false;
};

double seconds(std::chrono::steady_clock::time_point a) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count();
}

int cmdRefine(const std::vector<std::string>& args) {
    const auto start = std::chrono::steady_clock::now();
    GridSpec grid;
    bool haveDims = false, wantValidation = false, quiet = false;
    std::string targetFile, reportPath;
    std::vector<io::RefineBox> boxes;
    std::vector<std::string> outputs;
    RefineOptions opt;
    double maxMemory = 0;
    for (size_t i = 0; i < args.size(); ++i) {
        const std::string& a = args[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= args.size()) throw UsageError(a + " needs a value");
            return args[++i];
        };
        if (a == "--dims") {
            const auto d = parseTriple(value(), "--dims");
            for (int k = 0; k < 3; ++k)
                if (d[size_t(k)] <= 0)
                    throw UsageError("--dims: every axis needs at least one cell, got " + std::to_string(d[size_t(k)]));
            grid.dims = d;
            haveDims = true;
        } else if (a == "--cell-size") {
            grid.cellSize = parseNumber(value(), "--cell-size");
            if (!(grid.cellSize > 0)) throw UsageError("--cell-size must be positive");
        } else if (a == "--origin") {
            grid.origin = parseTripleReal(value(), "--origin");
        } else if (a == "--target-levels") {
            if (!targetFile.empty()) throw UsageError("--target-levels given twice");
            targetFile = value();
        } else if (a == "--refine-box") {
            const std::string v = value();
            const auto eq = v.find('=');
            const auto colon = v.find(':');
            if (eq == std::string::npos || colon == std::string::npos || colon > eq)
                throw UsageError("--refine-box: expected I0,J0,K0:I1,J1,K1=L, got '" + v + "'");
            io::RefineBox b;
            b.lo = parseTriple(v.substr(0, colon), "--refine-box");
            b.hi = parseTriple(v.substr(colon + 1, eq - colon - 1), "--refine-box");
            const int64_t L = parseWhole(v.substr(eq + 1), "--refine-box level");
            if (L < 0) throw UsageError("--refine-box: level must be >= 0, got " + std::to_string(L));
            if (L > 16) throw UsageError("--refine-box: level " + std::to_string(L) + " is beyond any machine");
            b.level = int(L);
            for (int k = 0; k < 3; ++k)
                if (b.lo[size_t(k)] >= b.hi[size_t(k)])
                    throw UsageError("--refine-box " + v + ": the box is empty (need I0<I1, J0<J1, K0<K1)");
            boxes.push_back(b);
        } else if (a == "--threads") {
            const std::string v = value();
            int64_t n;
            try {
                n = parseWhole(v, "--threads");
            } catch (const UsageError&) {
                throw UsageError("--threads: '" + v + "' is not a thread count (a whole number from 1 to 1024)");
            }
            if (n < 1 || n > 1024)
                throw UsageError("--threads: " + v + " is not a thread count (a whole number from 1 to 1024)");
            opt.threads = int(n);
        } else if (a == "-o" || a == "--output") {
            outputs.push_back(value());
        } else if (a == "--validate") {
            wantValidation = true;
        } else if (a == "--report") {
            reportPath = value();
        } else if (a == "--max-memory") {
            maxMemory = parseNumber(value(), "--max-memory");
        } else if (a == "--quiet" || a == "-q") {
            quiet = true;
        } else {
            throw UsageError("unknown option '" + a + "'");
        }
    }
    if (!haveDims) throw UsageError("refine needs --dims NX,NY,NZ");
    if (targetFile.empty() == boxes.empty())
        throw UsageError("refine needs either --target-levels FILE.vdb[:GRID] or --refine-box ... (not both)");
    if (outputs.empty()) throw UsageError("refine needs at least one output: -o OUT.vtu");
    std::set<std::string> seen;
    for (const std::string& o : outputs) {
        const std::string e = extensionOf(o);
        if (e != ".vtu" && e != ".vdb")
            throw UsageError("unknown output extension '" + (e.empty() ? o : e) + "' for " + o +
                             "; hexrefine writes .vtu (mesh) and .vdb (refinement grids)");
        if (!seen.insert(o).second) throw UsageError("output " + o + " given twice");
    }
    if (!reportPath.empty() && extensionOf(reportPath) != ".json")
        throw UsageError("--report writes JSON: give a .json path, got " + reportPath);

    // Refuse what cannot fit before building anything.
    for (const io::RefineBox& b : boxes)
        for (int k = 0; k < 3; ++k)
            if (b.lo[size_t(k)] < 0 || b.hi[size_t(k)] > grid.dims[size_t(k)])
                throw InputError("--refine-box reaches outside --dims: cells must lie in 0.." +
                                 std::to_string(grid.dims[size_t(k)]) + " along " + "xyz"[k]);
    std::vector<int64_t> perLevel(1, 0);
    for (const io::RefineBox& b : boxes) {
        if (int(perLevel.size()) <= b.level) perLevel.resize(size_t(b.level) + 1, 0);
        perLevel[size_t(b.level)] += (b.hi[0] - b.lo[0]) * (b.hi[1] - b.lo[1]) * (b.hi[2] - b.lo[2]);
    }
    checkFeasible(grid, int(perLevel.size()) - 1, estimateSize(grid, perLevel), maxMemory);
    for (const std::string& o : outputs) io::checkWritable(o);
    if (!reportPath.empty()) io::checkWritable(reportPath);

    io::TargetLevels targets = targetFile.empty() ? io::targetLevelsFromBoxes(boxes, grid)
                                                  : io::readTargetLevels(targetFile, grid);
    checkFeasible(grid, targets.maxLevel, estimateSize(grid, targets.cellsPerLevel), maxMemory);

    ProgressBar bar(!quiet);
    opt.progress = [&](const std::string& s, double f) { bar(s, f * 0.8); };
    RefineArtifacts artifacts;
    const RefinementTargets request = targetsFromBaseLevels(*targets.tree);
    const std::vector<io::SplitCell> records = splitRecords(request);
    RefineOutput out = refine(grid, request, opt, &artifacts);

    io::RunSummary summary = io::summarize(grid, out.mesh, out.scaledJacobian, out.report);
    summary.targetSource = targetFile.empty() ? std::to_string(boxes.size()) + " refine box(es)"
                                              : targetFile + " (grid '" + targets.gridName + "')";
    summary.targetCellsPerLevel = targets.cellsPerLevel;

    // All outputs are written to temporary files and moved into place together.
    std::vector<std::unique_ptr<io::AtomicFile>> files;
    for (size_t k = 0; k < outputs.size(); ++k) {
        const std::string& o = outputs[k];
        const auto t0 = std::chrono::steady_clock::now();
        files.push_back(std::make_unique<io::AtomicFile>(o));
        const std::string& tmp = files.back()->tempPath();
        auto sub = [&](double f) { bar("writing " + o, 0.8 + 0.2 * (double(k) + f) / double(outputs.size())); };
        if (extensionOf(o) == ".vtu") io::writeVtu(tmp, out.mesh, out.scaledJacobian, records, sub);
        else io::writeRefinementVdb(tmp, grid, request, artifacts, out.mesh, out.scaledJacobian);
        summary.extraPhases.push_back({"write " + o, seconds(t0)});
    }
    ValidationReport v;
    if (wantValidation) {
        const auto t0 = std::chrono::steady_clock::now();
        bar("validating", 0.99);
        ValidateOptions vo;
        vo.coverage = coverageFromSplitCells(out.mesh.unitShift, records);
        vo.sj = &out.scaledJacobian;
        v = validate(out.mesh, vo);
        summary.extraPhases.push_back({"validation", seconds(t0)});
    }
    for (auto& f : files) {
        f->commit();
        summary.outputs.push_back(f->destination());
    }
    summary.totalSeconds = seconds(start);
    bar.clear();
    if (!reportPath.empty()) {
        io::AtomicFile rf(reportPath);
        {
            std::ofstream r(rf.tempPath());
            r << io::toJson(summary, wantValidation ? &v : nullptr);
            if (!r) throw io::IoError("cannot write " + reportPath);
        }
        rf.commit();
    }
    if (!quiet) std::cout << io::formatSummary(summary);
    if (wantValidation) {
        std::cout << formatValidation(v);
        if (!v.ok()) return 1;
    }
    return 0;
}

int cmdCheck(const std::vector<std::string>& args) {
    std::string path;
    double minSJ = 0;
    for (size_t i = 0; i < args.size(); ++i) {
        if (args[i] == "--min-sj") {
            if (i + 1 >= args.size()) throw UsageError("--min-sj needs a value");
            minSJ = parseNumber(args[++i], "--min-sj");
        } else if (!args[i].empty() && args[i][0] == '-') {
            throw UsageError("unknown option '" + args[i] + "'");
        } else if (path.empty()) {
            path = args[i];
        } else {
            throw UsageError("check takes one mesh file");
        }
    }
    if (path.empty()) throw UsageError("check needs a mesh file: hexrefine check MESH.vtu");
    if (extensionOf(path) != ".vtu") throw UsageError("check reads .vtu meshes; got " + path);
    io::VtuContents c;
    try {
        c = io::readVtu(path);
    } catch (const io::IoError& e) {
        throw InputError(e.what());
    }
    ValidateOptions vo;
    if (c.hasTargets) vo.coverage = coverageFromSplitCells(c.mesh.unitShift, c.targets);
    vo.boxDomain = c.hexrefineGrid;
    ValidationReport v = validate(c.mesh, vo);
    std::cout << path << ": " << (c.hexrefineGrid ? "hexrefine mesh" : "hex mesh without hexrefine grid data") << "\n"
              << formatValidation(v);
    bool ok = v.ok();
    if (c.hexrefineGrid && c.maxSnapError > 1e-6) {
        std::cout << "nodes off the recorded lattice by up to " << c.maxSnapError << " cells\n";
        ok = false;
    }
    if (minSJ > 0 && v.quality.minSJ < minSJ) {
        std::cout << "minimum scaled Jacobian " << v.quality.minSJ << " is below the required " << minSJ << "\n";
        ok = false;
    }
    std::cout << (ok ? "check passed\n" : "check FAILED\n");
    return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<std::string> args(argv + 1, argv + argc);
    if (args.empty()) {
        std::cerr << kUsage;
        return 2;
    }
    const std::string cmd = args[0];
    args.erase(args.begin());
    try {
        if (cmd == "--help" || cmd == "-h" || cmd == "help") {
            std::cout << kUsage;
            return 0;
        }
        if (cmd == "--version") {
            std::cout << "hexrefine 0.1.0\n";
            return 0;
        }
        if (cmd == "refine") return cmdRefine(args);
        if (cmd == "check") return cmdCheck(args);
        throw UsageError("unknown command '" + cmd + "'");
    } catch (const UsageError& e) {
        std::cerr << "hexrefine: " << e.what() << "\n(run 'hexrefine --help' for usage)\n";
        return 2;
    } catch (const InputError& e) {
        std::cerr << "hexrefine: " << e.what() << "\n";
        return 2;
    } catch (const io::IoError& e) {
        std::cerr << "hexrefine: " << e.what() << "\n";
        return 2;
    } catch (const InternalError& e) {
        std::cerr << "hexrefine: internal error: " << e.what() << "\n(please report this with the command line)\n";
        return 3;
    } catch (const std::bad_alloc&) {
        std::cerr << "hexrefine: out of memory; use a coarser grid, fewer levels or a smaller refined region\n";
        return 2;
    } catch (const std::exception& e) {
        std::cerr << "hexrefine: error: " << e.what() << "\n";
        return 3;
    }
}
