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
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/validate.h"
#include "io/atomic_file.h"
#include "io/check_mesh.h"
#include "io/cli_args.h"
#include "io/pipeline.h"
#include "io/report.h"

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

int cmdRefine(const std::vector<std::string>& args) {
    const io::RefineArgs a = io::parseRefineArgs(args);
    const io::JobSpec& job = a.job;
    const bool quiet = a.quiet;
    ProgressBar bar(!quiet);
    std::vector<std::string> warnings;
    io::JobResult r = io::runJob(job, [&](const std::string& st, double f) { bar(st, f); },
                                 [&](const std::string& w) {
                                     bar.clear();
                                     std::cerr << "hexrefine: warning: " << w << "\n";
                                 });
    bar.clear();
    if (!quiet) std::cout << io::formatSummary(r.summary);
    if (r.validated) {
        std::cout << formatValidation(r.validation);
        if (!r.validation.ok()) return 1;
    }
    return 0;
}

int cmdCheck(const std::vector<std::string>& args) {
    const io::CheckArgs a = io::parseCheckArgs(args);
    return io::checkMeshFile(a.path, a.minSJ, std::cout);
}

}  // namespace

int main(int argc, char** argv) {
    // Past a file-size limit (ulimit -f) a write should fail with EFBIG, reported like a
    // full disk, with the temporaries removed, instead of the signal killing the run.
    std::signal(SIGXFSZ, SIG_IGN);
    // Interrupted (Ctrl-C, kill, a batch system's time limit): no temporaries left behind.
    io::removeTemporariesOnStopSignals();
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
