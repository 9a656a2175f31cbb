// bench_bunny: from a level set to a written Exodus file, for the Stanford bunny at
// three resolutions, with 1 and 2 threads.
//
// The bunny's level set (voxel = half the finest cell) is made once per resolution and
// written to a .vdb, untimed; each run then reads it, evaluates the surface criterion to
// level 3, refines, keeps the inside and writes Exodus, in its own child process so its
// peak memory is its own. Prints time per stage (wall and CPU: cores in use) and bytes
// per kept hex.
//
// The write's floor: after each run the child writes the .exo's byte count again, raw,
// to a new file in the same directory, with 1 and with 2 threads (pwrite of 8 MiB pieces
// from an already touched buffer; the best of three). That is what the kernel needs to
// take the bytes into the page cache whatever the libraries above it do: the Exodus
// write's time above it is conversion, HDF5 and netCDF.
//
//   bench_bunny [--cells N1,N2,N3] [--data DIR] [--out DIR]
#include <fcntl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <openvdb/io/File.h>

#include "bench/child.h"
#include "core/level_set.h"
#include "io/pipeline.h"
#include "io/surface_mesh.h"

using namespace hexrefine;

namespace {

constexpr int kLevels = 3;

struct Result {
    int64_t hexes = 0, refined = 0;
    double peakBytes = 0, total = 0;
    double exoBytes = 0, writeSeconds = 0, floorSeconds[2] = {0, 0};  // floor with 1 and 2 threads
    char phases[2048] = {0};  // "name=wall/cpu;..."
};

std::string makeLevelSet(const std::string& obj, const std::string& out, int cells) {
    const io::TriangleMesh m = io::readSurfaceMesh(obj);
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (const auto& p : m.points)
        for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], double(p[size_t(a)])), hi[a] = std::max(hi[a], double(p[size_t(a)]));
    double longest = 0;
    for (int a = 0; a < 3; ++a) longest = std::max(longest, hi[a] - lo[a]);
    const double voxel = longest / cells / double(1 << kLevels) / 2.0;
    auto ls = levelSetFromTriangles(m.points, m.triangles, voxel, 3.0, 3.0);
    ls->setName("bunny");
    const std::string path = out + "/bunny_" + std::to_string(cells) + ".vdb";
    openvdb::io::File(path).write({ls});
    return path;
}

// Seconds to write `bytes` into a new file at `path` with `threads` threads (open to close).
double rawWrite(const std::string& path, size_t bytes, int threads) {
    constexpr size_t kPiece = size_t(8) << 20;
    const std::vector<char> piece(kPiece, 1);  // touched before the clock: the floor is the kernel's
    const auto t0 = std::chrono::steady_clock::now();
    const int fd = open(path.c_str(), O_CREAT | O_TRUNC | O_WRONLY, 0644);
    if (fd < 0) return 0;
    bool ok = true;
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t)
        pool.emplace_back([&, t] {
            for (size_t o = size_t(t) * kPiece; o < bytes; o += size_t(threads) * kPiece) {
                const size_t n = std::min(kPiece, bytes - o);
                if (pwrite(fd, piece.data(), n, off_t(o)) != ssize_t(n)) ok = false;
            }
        });
    for (auto& th : pool) th.join();
    ok = close(fd) == 0 && ok;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::remove(path.c_str());
    return ok ? s : 0;
}

Result run(const std::string& vdb, int cells, int threads, const std::string& exo) {
    io::JobSpec job;
    job.input = vdb;
    job.levels = kLevels;
    job.cells = cells;
    job.keep = Keep::Inside;
    job.outputs = {exo};
    job.refine.threads = threads;
    const io::JobResult r = io::runJob(job);
    Result out;
    out.hexes = r.summary.keptHexes;
    out.refined = r.summary.hexes;
    out.total = r.summary.totalSeconds;
    std::ostringstream o;
    auto add = [&](const std::string& name, double w, double c) { o << name << "=" << w << "/" << c << ";"; };
    double refineWall = 0, refineCpu = 0;
    for (const Phase& p : r.summary.refine.phases) refineWall += p.seconds, refineCpu += p.cpuSeconds;
    for (const Phase& p : r.summary.extraPhases) {
        if (p.name == "read input" || p.name == "criteria") add(p.name, p.seconds, p.cpuSeconds);
    }
    add("refinement", refineWall, refineCpu);
    for (const Phase& p : r.summary.extraPhases)
        if (p.name == "inside test" || p.name == "blocks and sets") add(p.name, p.seconds, p.cpuSeconds);
        else if (p.name.rfind("write ", 0) == 0) {
            add("write .exo", p.seconds, p.cpuSeconds);
            out.writeSeconds = p.seconds;
        }
    std::snprintf(out.phases, sizeof out.phases, "%s", o.str().c_str());
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    out.peakBytes = double(ru.ru_maxrss) * 1024.0;
    struct stat st {};
    if (stat(exo.c_str(), &st) == 0) out.exoBytes = double(st.st_size);
    std::remove(exo.c_str());
    for (int rep = 0; rep < 3; ++rep)  // the best of three: the floor, not this VM's noise
        for (int t : {1, 2}) {
            const double sec = rawWrite(exo + ".raw", size_t(out.exoBytes), t);
            double& best = out.floorSeconds[t - 1];
            if (rep == 0 || sec < best) best = sec;
        }
    return out;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<int> cells = {11, 30, 65};
    std::string data = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data", out = "/tmp";
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string a = argv[i];
        if (a == "--cells") {
            cells.clear();
            std::stringstream s(argv[i + 1]);
            std::string t;
            while (std::getline(s, t, ',')) cells.push_back(std::atoi(t.c_str()));
        } else if (a == "--data") data = argv[i + 1];
        else if (a == "--out") out = argv[i + 1];
    }
    openvdb::initialize();
    std::printf("bunny, surface criterion to level %d, --keep inside, Exodus output\n\n", kLevels);
    std::printf("| cells | threads | hexes refined / kept | read | criteria | refinement | inside test | blocks+sets | write .exo | total | "
                "peak bytes per refined / kept hex |\n");
    std::printf("|---:|---:|---:|---|---|---|---|---|---|---:|---:|\n");
    std::vector<std::pair<int, Result>> floors;  // (cells, the 2-thread run)
    for (int c : cells) {
        // Everything that uses threads runs in a child: a forked child of a process whose
        // TBB pool already runs would get one thread only.
        const std::string vdb = out + "/bunny_" + std::to_string(c) + ".vdb";
        inChild<int>([&] {
            makeLevelSet(data + "/bunny.obj", out, c);
            return 0;
        });
        for (int threads : {1, 2}) {
            const Result r = inChild<Result>(
                [&] { return run(vdb, c, threads, out + "/bench_bunny_" + std::to_string(getpid()) + ".exo"); });
            // phases: name=wall/cpu; -> "wall s (cores)"
            std::string cellsOut;
            std::stringstream s(r.phases);
            std::string item;
            while (std::getline(s, item, ';')) {
                const auto eq = item.find('='), sl = item.find('/');
                const double w = std::atof(item.substr(eq + 1, sl - eq - 1).c_str()), cpu = std::atof(item.substr(sl + 1).c_str());
                char b[64];
                std::snprintf(b, sizeof b, " %.3f s (%.1f) |", w, w > 0 ? cpu / w : 0.0);
                cellsOut += b;
            }
            std::printf("| %d | %d | %lld / %lld |%s %.3f s | %.0f / %.0f |\n", c, threads, (long long)r.refined,
                        (long long)r.hexes, cellsOut.c_str(), r.total, r.peakBytes / double(r.refined),
                        r.peakBytes / double(r.hexes));
            std::fflush(stdout);
            if (threads == 2) floors.push_back({c, r});
        }
        std::remove(vdb.c_str());
    }
    std::printf("\n(wall seconds, in brackets CPU seconds / wall seconds = cores kept busy)\n");
    std::printf("\nThe write's floor: the .exo's bytes written raw to a new file in the same directory\n\n");
    std::printf("| cells | .exo MB | write .exo (2 threads) | raw, 1 thread | raw, 2 threads |\n|---:|---:|---:|---:|---:|\n");
    for (const auto& [c, r] : floors)
        std::printf("| %d | %.0f | %.3f s | %.3f s | %.3f s |\n", c, r.exoBytes / 1e6, r.writeSeconds, r.floorSeconds[0],
                    r.floorSeconds[1]);
    return 0;
}
