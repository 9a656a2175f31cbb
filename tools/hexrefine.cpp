// hexrefine: the command line over the library (io/pipeline.h does the work).
//
//   hexrefine refine INPUT [options] -o OUT [-o OUT2 ...]
//   hexrefine refine --dims NX,NY,NZ (--target-levels F.vdb[:GRID] | --refine-box ...) -o OUT
//   hexrefine check MESH.vtu [--min-sj X]
//
// Exit status: 0 success, 1 a check failed, 2 bad input or usage, 3 internal error.
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/validate.h"
#include "io/atomic_file.h"
#include "io/check_mesh.h"
#include "io/huge_page_malloc.h"
#include "io/cli_args.h"
#include "io/pipeline.h"
#include "io/report.h"
#include "dist/mpi_comm.h"

using namespace hexrefine;
using io::UsageError;
using io::kUsage;

namespace {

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

int cmdRefine(const std::vector<std::string>& args, Comm* comm) {
    const io::RefineArgs a = io::parseRefineArgs(args);
    const io::JobSpec& job = a.job;
    const bool quiet = a.quiet || (comm && comm->rank() != 0);  // rank 0 speaks for the run
    ProgressBar bar(!quiet);
    std::vector<std::string> warnings;
    io::JobResult r = io::runJob(job, [&](const std::string& st, double f) { bar(st, f); },
                                 [&](const std::string& w) {
                                     if (comm && comm->rank() != 0) return;
                                     bar.clear();
                                     std::cerr << "hexrefine: warning: " << w << "\n";
                                 },
                                 comm);
    bar.clear();
    if (!quiet) std::cout << io::formatSummary(r.summary);
    if (comm && comm->rank() != 0) return 0;
    if (r.validated) {
        std::cout << formatValidation(r.validation);
        if (!r.validation.ok()) return 1;
    }
    return 0;
}

struct RankFailed {
    int status;
};

int cmdCheck(const std::vector<std::string>& args) {
    const io::CheckArgs a = io::parseCheckArgs(args);
    return io::checkMeshFile(a.path, a.minSJ, std::cout);
}

// The command's exit status; messages go to stderr from rank 0 only (every rank fails
// alike outside the lockstep stages), or from the failing rank inside them.
int run(std::vector<std::string> args, Comm* comm) {
    const int rank = comm ? comm->rank() : 0;
    std::ostringstream err;
    int status = 0;
    if (args.empty()) {
        if (rank == 0) std::cerr << kUsage;
        return 2;
    }
    const std::string cmd = args[0];
    args.erase(args.begin());
    try {
        if (cmd == "--help" || cmd == "-h" || cmd == "help") {
            if (rank == 0) std::cout << kUsage;
            return 0;
        }
        if (cmd == "--version") {
            if (rank == 0) std::cout << "hexrefine 0.1.0\n" << io::hugePageMallocState() << "\n";
            return 0;
        }
        if (cmd == "refine") return cmdRefine(args, comm);
        if (cmd == "check") return rank == 0 ? cmdCheck(args) : 0;
        throw UsageError("unknown command '" + cmd + "'");
    } catch (const UsageError& e) {
        err << e.what() << "\n(run 'hexrefine --help' for usage)\n";
        status = 2;
    } catch (const InputError& e) {
        err << e.what() << "\n";
        status = 2;
    } catch (const io::IoError& e) {
        err << e.what() << "\n";
        status = 2;
    } catch (const InternalError& e) {
        err << "internal error: " << e.what() << "\n(please report this with the command line)\n";
        status = 3;
    } catch (const std::bad_alloc&) {
        err << "out of memory; use a coarser grid, fewer levels or a smaller refined region"
            << (comm && comm->size() > 1 ? ", or more ranks" : "") << "\n";
        status = 2;
    } catch (const std::exception& e) {
        err << "error: " << e.what() << "\n";
        status = 3;
    }
    if (comm && comm->inLockstep) {
        // The other ranks wait on this one: say which failed and why, and end them all.
        // One write: mpirun forwards what it has when the abort tears the job down, and a
        // line written in pieces was seen cut after its first piece.
        const std::string line = "hexrefine: rank " + std::to_string(rank) + " of " + std::to_string(comm->size()) +
                                 " failed, stopping every rank: " + err.str();
        (void)!::write(2, line.data(), line.size());
        throw RankFailed{status};
    }
    if (rank == 0) std::cerr << "hexrefine: " << err.str();
    return status;
}

}  // namespace

int main(int argc, char** argv) {
    // Before anything starts: the same process again with malloc in huge pages (a mesh's
    // first touch of its memory is a fault per 4 KiB otherwise; io/huge_page_malloc.h).
    io::restartWithHugePageMalloc(argv);
    // Past a file-size limit (ulimit -f) a write should fail with EFBIG, reported like a
    // full disk, with the temporaries removed, instead of the signal killing the run.
    std::signal(SIGXFSZ, SIG_IGN);
    // Interrupted (Ctrl-C, kill, a batch system's time limit): no temporaries left behind.
    io::removeTemporariesOnStopSignals();
    // Under mpirun, one rank of a distributed run; otherwise a plain run that never
    // touches MPI (the one-rank case of the same code).
    std::unique_ptr<dist::MpiSession> mpi;
    if (dist::MpiSession::launched()) {
        io::keepFreedMemory();  // a rank's scratch arrays reuse freed memory (io/huge_page_malloc.h)
        mpi = std::make_unique<dist::MpiSession>(&argc, &argv);
    }
    std::vector<std::string> args(argv + 1, argv + argc);
    try {
        return run(args, mpi ? &mpi->world() : nullptr);
    } catch (const RankFailed& f) {
        mpi->abort(f.status);
    }
}
