#include "io/cli_args.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "io/paths.h"

namespace hexrefine::io {

const char* const kUsage =
    "usage:\n"
    "  hexrefine refine INPUT [options] -o OUT [-o OUT2 ...]\n"
    "  hexrefine refine --dims NX,NY,NZ (--target-levels FILE.vdb[:GRID] | --refine-box I0,J0,K0:I1,J1,K1=L ...)\n"
    "                   [--cell-size H] [--origin X,Y,Z] -o OUT ...\n"
    "  hexrefine check MESH.vtu [--min-sj X]\n"
    "  hexrefine --help | --version\n"
    "\n"
    "INPUT     a .vdb level set (--grid NAME; default: its only level set) and/or feature grid,\n"
    "          or a surface mesh (.stl ascii/binary, .obj, .off, .ply) made into a level set\n"
    "base grid --cell-size H | --cells N (along the longest axis, default 32), --bbox-expand E\n"
    "          (cells of margin, default 2), --origin X,Y,Z and --dims NX,NY,NZ override\n"
    "criteria  --criterion surface,curvature,thickness (combinable; default surface)\n"
    "          --levels N (default 2), --curvature-cells K (default 4: cells per curvature radius),\n"
    "          --thickness-cells M (default 3: cells across thin parts),\n"
    "          --feature-grid NAME|FILE.vdb:NAME --feature-levels T1,T2,... (value >= T_L asks level L)\n"
    "          --voxels-per-cell V (mesh input: level-set voxels per finest cell, default 2)\n"
    "          --allow-open (accept an open surface mesh)\n"
    "keep      --keep all|inside|outside (by the level set's sign at hex centroids), --blocks level|region\n"
    "outputs   by extension, several -o allowed: .exo/.e (Exodus II), .vtu (VTK), .msh (Gmsh 4.1),\n"
    "          .inp (Abaqus), .vdb (levels, regions, marks, quality), .exr/.png (slice image,\n"
    "          --slice x|y|z=VALUE, default the middle z plane)\n"
    "run       --threads N (per rank), --report FILE.json, --validate, --max-memory BYTES, --quiet\n"
    "mpirun    mpirun -np P hexrefine refine ...: the same mesh and files for any P;\n"
    "          --decomp PX,PY,PZ (rank boxes; default: balanced by estimated hexes)\n"
    "          --per-rank: each .exo/.e output becomes one file per rank, FILE.P.r, with the\n"
    "          global id maps and communication maps parallel solvers read (Nemesis I);\n"
    "          -o FILE.pvtu writes a .vtu piece per rank\n"
    "\n"
    "check     validates a .vtu mesh: conformity, Jacobians, scaled Jacobian, coverage of the\n"
    "          recorded targets, volume\n";

namespace {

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


}  // namespace

RefineArgs parseRefineArgs(const std::vector<std::string>& args) {
    RefineArgs out;
    JobSpec& job = out.job;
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
            job.dims = d;
        } else if (a == "--cell-size") {
            const double h = parseNumber(value(), "--cell-size");
            if (!(h > 0)) throw UsageError("--cell-size must be positive");
            job.cellSize = h;
        } else if (a == "--cells") {
            const int64_t n = parseWhole(value(), "--cells");
            if (n < 1) throw UsageError("--cells must be at least 1");
            job.cells = n;
        } else if (a == "--bbox-expand") {
            job.bboxExpand = parseWhole(value(), "--bbox-expand");
            if (job.bboxExpand < 0) throw UsageError("--bbox-expand must be >= 0");
        } else if (a == "--origin") {
            job.origin = parseTripleReal(value(), "--origin");
        } else if (a == "--target-levels") {
            if (!job.targetLevels.empty()) throw UsageError("--target-levels given twice");
            job.targetLevels = value();
        } else if (a == "--refine-box") {
            const std::string v = value();
            const auto eq = v.find('=');
            const auto colon = v.find(':');
            if (eq == std::string::npos || colon == std::string::npos || colon > eq)
                throw UsageError("--refine-box: expected I0,J0,K0:I1,J1,K1=L, got '" + v + "'");
            RefineBox b;
            b.lo = parseTriple(v.substr(0, colon), "--refine-box");
            b.hi = parseTriple(v.substr(colon + 1, eq - colon - 1), "--refine-box");
            const int64_t L = parseWhole(v.substr(eq + 1), "--refine-box level");
            if (L < 0) throw UsageError("--refine-box: level must be >= 0, got " + std::to_string(L));
            if (L > 16) throw UsageError("--refine-box: level " + std::to_string(L) + " is beyond any machine");
            b.level = int(L);
            for (int k = 0; k < 3; ++k)
                if (b.lo[size_t(k)] >= b.hi[size_t(k)])
                    throw UsageError("--refine-box " + v + ": the box is empty (need I0<I1, J0<J1, K0<K1)");
            job.boxes.push_back(b);
        } else if (a == "--grid") {
            job.gridName = value();
        } else if (a == "--feature-grid") {
            job.featureGrid = value();
        } else if (a == "--feature-levels") {
            for (const std::string& t : split(value(), ',')) job.featureLevels.push_back(parseNumber(t, "--feature-levels"));
        } else if (a == "--criterion") {
            for (const std::string& c : split(value(), ',')) {
                if (c == "surface") job.surface = true;
                else if (c == "curvature") job.curvature = true;
                else if (c == "thickness") job.thickness = true;
                else if (c == "feature") {
                    if (job.featureGrid.empty() && std::find(args.begin(), args.end(), "--feature-grid") == args.end())
                        throw UsageError("--criterion feature needs --feature-grid NAME and --feature-levels");
                } else
                    throw UsageError("--criterion: unknown criterion '" + c + "' (surface, curvature, thickness, feature)");
            }
        } else if (a == "--levels") {
            const int64_t n = parseWhole(value(), "--levels");
            if (n < 0 || n > 12) throw UsageError("--levels must be between 0 and 12");
            job.levels = int(n);
        } else if (a == "--curvature-cells") {
            job.curvatureCells = parseNumber(value(), "--curvature-cells");
            if (!(job.curvatureCells > 0)) throw UsageError("--curvature-cells must be positive");
        } else if (a == "--thickness-cells") {
            job.thicknessCells = parseNumber(value(), "--thickness-cells");
            if (!(job.thicknessCells > 0)) throw UsageError("--thickness-cells must be positive");
        } else if (a == "--voxels-per-cell") {
            job.voxelsPerCell = parseNumber(value(), "--voxels-per-cell");
            if (!(job.voxelsPerCell >= 0.5 && job.voxelsPerCell <= 16))
                throw UsageError("--voxels-per-cell must be between 0.5 and 16");
        } else if (a == "--allow-open") {
            job.allowOpen = true;
        } else if (a == "--keep") {
            const std::string k = value();
            if (k == "all") job.keep = Keep::All;
            else if (k == "inside") job.keep = Keep::Inside;
            else if (k == "outside") job.keep = Keep::Outside;
            else throw UsageError("--keep: expected all, inside or outside, got '" + k + "'");
        } else if (a == "--blocks") {
            const std::string k = value();
            if (k == "level") job.blocks = BlockMode::Level;
            else if (k == "region") job.blocks = BlockMode::Region;
            else throw UsageError("--blocks: expected level or region, got '" + k + "'");
        } else if (a == "--slice") {
            const std::string v = value();
            if (v.size() < 3 || v[1] != '=' || (v[0] != 'x' && v[0] != 'y' && v[0] != 'z'))
                throw UsageError("--slice: expected x=VALUE, y=VALUE or z=VALUE, got '" + v + "'");
            SliceSpec sl;
            sl.axis = v[0] - 'x';
            sl.value = parseNumber(v.substr(2), "--slice");
            job.slice = sl;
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
            job.refine.threads = int(n);
        } else if (a == "--decomp") {
            const std::string v = value();
            const auto d = parseTriple(v, "--decomp");
            for (int k = 0; k < 3; ++k)
                if (d[size_t(k)] < 1 || d[size_t(k)] > 65536)
                    throw UsageError("--decomp: '" + v + "' needs three part counts from 1 to 65536, e.g. 2,1,1");
            job.decomp = std::array<int, 3>{int(d[0]), int(d[1]), int(d[2])};
        } else if (a == "-o" || a == "--output") {
            job.outputs.push_back(value());
        } else if (a == "--per-rank") {
            job.perRank = true;
        } else if (a == "--validate") {
            job.validate = true;
        } else if (a == "--report") {
            job.report = value();
        } else if (a == "--max-memory") {
            job.maxMemory = parseNumber(value(), "--max-memory");
            if (!(job.maxMemory > 0)) throw UsageError("--max-memory must be a positive number of bytes, e.g. 8e9");
        } else if (a == "--quiet" || a == "-q") {
            out.quiet = true;
        } else if (!a.empty() && a[0] == '-') {
            throw UsageError("unknown option '" + a + "'");
        } else if (job.input.empty()) {
            job.input = a;
        } else {
            throw UsageError("more than one INPUT: '" + job.input + "' and '" + a + "'");
        }
    }
    if (!job.targetLevels.empty() && !job.boxes.empty())
        throw UsageError("give either --target-levels or --refine-box, not both");
    if (job.input.empty() && job.targetLevels.empty() && job.boxes.empty())
        throw UsageError(job.dims ? "refine needs either --target-levels FILE.vdb[:GRID] or --refine-box ..."
                                  : "refine needs an INPUT (.vdb, .stl, .obj, .off, .ply), or --dims with "
                                    "--target-levels or --refine-box");
    if (job.outputs.empty()) throw UsageError("refine needs at least one output: -o OUT.exo (or .vtu, .msh, .inp, .vdb, .exr)");

    return out;
}

CheckArgs parseCheckArgs(const std::vector<std::string>& args) {
    CheckArgs out;
    for (size_t i = 0; i < args.size(); ++i) {
        if (args[i] == "--min-sj") {
            if (i + 1 >= args.size()) throw UsageError("--min-sj needs a value");
            out.minSJ = parseNumber(args[++i], "--min-sj");
        } else if (!args[i].empty() && args[i][0] == '-') {
            throw UsageError("unknown option '" + args[i] + "'");
        } else if (out.path.empty()) {
            out.path = args[i];
        } else {
            throw UsageError("check takes one mesh file");
        }
    }
    if (out.path.empty()) throw UsageError("check needs a mesh file: hexrefine check MESH.vtu");
    if (extensionOf(out.path) != ".vtu") throw UsageError("check reads .vtu meshes; got " + out.path);
    return out;
}

}  // namespace hexrefine::io
