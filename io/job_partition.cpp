// job_partition.cpp: the rank boxes of a run (stage::rankBoxes), from --decomp or balanced
// by the targets' estimated hexes; every rank computes the same boxes from the same
// targets, so nothing is sent.
#include <sys/resource.h>

#include <string>
#include <type_traits>

#include "core/errors.h"
#include "dist/decomposition.h"
#include "io/job_stages.h"

namespace hexrefine::io::stage {

Partition rankBoxes(const JobSpec& s, const GridSpec& grid, const RefinementTargets& targets, Comm* comm) {
    const int P = comm ? comm->size() : 1;
    if (s.decomp) {
        const auto& d = *s.decomp;
        const int64_t boxes = int64_t(d[0]) * d[1] * d[2];
        if (boxes != P)
            throw InputError("--decomp " + std::to_string(d[0]) + "," + std::to_string(d[1]) + "," +
                             std::to_string(d[2]) + " makes " + std::to_string(boxes) + " boxes, but the run has " +
                             std::to_string(P) + (P == 1 ? " rank" : " ranks") + "; start it with mpirun -np " +
                             std::to_string(boxes) + " or give a decomposition of " + std::to_string(P));
    }
    Partition part = Partition::whole(grid.dims);
    if (P == 1) return part;
    part.boxes = s.decomp ? dist::regularDecomposition(grid.dims, *s.decomp)
                          : dist::balancedDecomposition(grid.dims, dist::blockWeights(targets), P);
    part.rank = comm->rank();
    part.comm = comm;
    return part;
}

std::vector<RankSummary> gatherRankSummaries(Comm& comm, const RankSummary& mine) {
    static_assert(std::is_trivially_copyable_v<RankSummary>);
    Bytes b;
    put(b, mine);
    const std::vector<Bytes> all = comm.gather(std::move(b), 0);
    std::vector<RankSummary> out;
    for (const Bytes& x : all) out.push_back(Reader(x).get<RankSummary>());
    return out;
}

std::vector<std::vector<Phase>> gatherRankPhases(Comm& comm, const std::vector<Phase>& mine) {
    Bytes b;
    for (const Phase& p : mine) {
        put(b, uint32_t(p.name.size()));
        b.insert(b.end(), p.name.begin(), p.name.end());
        put(b, p.seconds);
        put(b, p.cpuSeconds);
    }
    std::vector<std::vector<Phase>> out;
    for (const Bytes& x : comm.gather(std::move(b), 0)) {  // rank 0 only
        Reader rd(x);
        std::vector<Phase>& list = out.emplace_back();
        while (!rd.done()) {
            Phase p;
            const Bytes name = rd.bytes(rd.get<uint32_t>());
            p.name.assign(name.begin(), name.end());
            p.seconds = rd.get<double>();
            p.cpuSeconds = rd.get<double>();
            list.push_back(std::move(p));
        }
    }
    return out;
}

int64_t peakResidentBytes() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return int64_t(u.ru_maxrss) * 1024;  // Linux reports KiB
}

}  // namespace hexrefine::io::stage
