// bench_refine: throughput and memory of refinement, printed as a table.
//
// The benchmark: a 96^3 base grid, a ball at level 1 and a spherical shell at
// level 2, with 1 and 2 threads. Each configuration runs in its own child process so
// its peak RSS is its own; times are the median of the repetitions.
//
//   bench_refine [--reps N] [--dims N] [--out DIR]
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/child.h"
#include "core/refiner.h"
#include "io/vtu.h"

using namespace hexrefine;

namespace {

Int32Tree::Ptr ballAndShell(int n) {
    auto t = std::make_shared<Int32Tree>(0);
    openvdb::tree::ValueAccessor<Int32Tree> acc(*t);
    const double c = n / 2.0, ball = 0.4 * n, shell = 0.25 * n;
    for (int k = 0; k < n; ++k)
        for (int j = 0; j < n; ++j)
            for (int i = 0; i < n; ++i) {
                const double r = std::sqrt((i + .5 - c) * (i + .5 - c) + (j + .5 - c) * (j + .5 - c) + (k + .5 - c) * (k + .5 - c));
                if (std::abs(r - shell) < 1.0) acc.setValue(Coord(i, j, k), 2);
                else if (r < ball) acc.setValue(Coord(i, j, k), 1);
            }
    return t;
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
}

struct Row {
    double refineSec, totalSec, hexes, peakBytes;
    double phase[16];  // median seconds of the refiner's phases, in its order
    char names[16][24];
    int phases;
};

Row measure(int n, int threads, int reps, const std::string& out) {
    GridSpec grid;
    grid.dims = {n, n, n};
    auto targets = ballAndShell(n);
    RefineOptions opt;
    opt.threads = threads;
    std::vector<double> refineT, totalT;
    std::vector<std::vector<double>> phaseT;
    std::vector<std::string> names;
    double hexes = 0;
    for (int r = 0; r < reps; ++r) {
        const auto t0 = std::chrono::steady_clock::now();
        RefineOutput o = refine(grid, *targets, opt);
        const auto t1 = std::chrono::steady_clock::now();
        io::writeVtu(out, o.mesh, o.scaledJacobian, {});
        const auto t2 = std::chrono::steady_clock::now();
        refineT.push_back(std::chrono::duration<double>(t1 - t0).count());
        totalT.push_back(std::chrono::duration<double>(t2 - t0).count());
        hexes = double(o.mesh.hexCount());
        for (size_t p = 0; p < o.report.phases.size() && p < 16; ++p) {
            if (phaseT.size() <= p) phaseT.emplace_back(), names.push_back(o.report.phases[p].name);
            phaseT[p].push_back(o.report.phases[p].seconds);
        }
    }
    std::remove(out.c_str());
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    Row row{median(refineT), median(totalT), hexes, double(ru.ru_maxrss) * 1024.0, {}, {}, int(phaseT.size())};
    for (size_t p = 0; p < phaseT.size(); ++p) {
        row.phase[p] = median(phaseT[p]);
        std::snprintf(row.names[p], sizeof row.names[p], "%s", names[p].c_str());
    }
    return row;
}

}  // namespace

int main(int argc, char** argv) {
    int reps = 5, n = 96;
    std::string dir = "/tmp";
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string a = argv[i];
        if (a == "--reps") reps = std::max(1, std::atoi(argv[i + 1]));
        else if (a == "--dims") n = std::max(4, std::atoi(argv[i + 1]));
        else if (a == "--out") dir = argv[i + 1];
    }
    std::printf("%d^3 base grid, ball at level 1, shell at level 2; median of %d runs\n\n", n, reps);
    std::printf("| threads | hexes | refine + assembly | hexes/s | with .vtu write | hexes/s | peak bytes/hex |\n");
    std::printf("|---:|---:|---:|---:|---:|---:|---:|\n");
    std::vector<Row> rows;
    for (int threads : {1, 2}) {
        const Row r = inChild<Row>(
            [&] { return measure(n, threads, reps, dir + "/bench_refine_" + std::to_string(getpid()) + ".vtu"); });
        std::printf("| %d | %.0f | %.3f s | %.2f M | %.3f s | %.2f M | %.0f |\n", threads, r.hexes, r.refineSec,
                    r.hexes / r.refineSec / 1e6, r.totalSec, r.hexes / r.totalSec / 1e6, r.peakBytes / r.hexes);
        rows.push_back(r);
    }
    std::printf("\n| phase (median s) | 1 thread | 2 threads |\n|---|---:|---:|\n");
    for (int p = 0; p < rows[0].phases; ++p)
        std::printf("| %s | %.3f | %.3f |\n", rows[0].names[p], rows[0].phase[p], p < rows[1].phases ? rows[1].phase[p] : 0.0);
    return 0;
}
