// warm_memory MB: touches MB of new memory (huge pages, one write per 4 kB page) and
// prints how fast. bench_mpi.sh runs it before a run with BENCH_WARM=1.
//
// Why: on a VM whose host takes back the pages the guest frees (free page reporting, as
// on this sandbox), the first touch of memory freed some seconds before costs the host's
// fault, here about 1.5 s per GB against 0.1 s once backed. A run's time then depends on
// how much new memory it touches and how long the machine sat idle before it, more than
// on its own work: a 2-rank run touches twice one rank's memory. Touching memory just
// before a run lets the run's pages come backed, as on a machine with its memory in use.
#include <sys/mman.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
    if (argc != 2 || std::atol(argv[1]) <= 0) {
        std::fprintf(stderr, "usage: warm_memory MB\n");
        return 2;
    }
    const size_t n = size_t(std::atol(argv[1])) << 20;
    const auto t0 = std::chrono::steady_clock::now();
    void* m = mmap(nullptr, n, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (m == MAP_FAILED) {
        std::perror("warm_memory: mmap");
        return 1;
    }
    madvise(m, n, MADV_HUGEPAGE);
    volatile char* p = static_cast<char*>(m);
    for (size_t i = 0; i < n; i += 4096) p[i] = 1;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("%zu MB touched in %.3f s (%.2f GB/s)\n", n >> 20, s, double(n) / 1e9 / s);
    munmap(m, n);
    return 0;
}
