// job_together.cpp: stages every rank runs alike (stage::together), and the test-only
// fault injection (stage::injectFault).
//
// Before the lockstep refinement every rank checks the options and reads the input on
// its own. If one of them fails (a file only it cannot read, memory), the others must
// not go on into the refinement and wait there forever: after the stage every rank says
// whether it failed (one reduction), and if any did, every rank stops with the first
// failing rank's message, printed once by rank 0.
#include <unistd.h>

#include <csignal>
#include <cstdlib>
#include <new>
#include <string>

#include "core/errors.h"
#include "io/atomic_file.h"
#include "io/job_stages.h"

namespace hexrefine::io::stage {

namespace {

enum Kind : int64_t { kNone = 0, kInput = 1, kIo = 2, kMemory = 3, kInternal = 4 };

[[noreturn]] void throwAs(int64_t kind, const std::string& message) {
    switch (kind) {
        case kInput: throw InputError(message);
        case kIo: throw IoError(message);
        case kMemory: throw std::bad_alloc();
        default: throw InternalError(message);
    }
}

}  // namespace

void together(Comm* comm, const std::function<void()>& stageFn) {
    if (!comm || comm->size() == 1) return stageFn();
    int64_t kind = kNone;
    std::string message;
    std::exception_ptr mine;
    try {
        stageFn();
    } catch (const InputError& e) {
        kind = kInput, message = e.what(), mine = std::current_exception();
    } catch (const IoError& e) {
        kind = kIo, message = e.what(), mine = std::current_exception();
    } catch (const std::bad_alloc&) {
        kind = kMemory, message = "out of memory", mine = std::current_exception();
    } catch (const std::exception& e) {
        kind = kInternal, message = e.what(), mine = std::current_exception();
    }
    // In lockstep the others may wait in an exchange, not here: only ending every rank
    // stops them (tools/hexrefine.cpp aborts).
    if (kind != kNone && comm->inLockstep) std::rethrow_exception(mine);
    if (comm->max(kind != kNone) == 0) return;
    // Which rank failed first, and how: on every rank, so that all stop alike.
    Bytes b;
    put(b, kind);
    b.insert(b.end(), message.begin(), message.end());
    const std::vector<Bytes> all = comm->gather(std::move(b), 0);
    Bytes first;
    if (comm->rank() == 0)
        for (size_t r = 0; r < all.size(); ++r)
            if (Reader(all[r]).get<int64_t>() != kNone) {
                put(first, int64_t(r));
                first.insert(first.end(), all[r].begin(), all[r].end());
                break;
            }
    first = comm->broadcast(std::move(first), 0);
    Reader rd(first);
    const int64_t rank = rd.get<int64_t>(), k = rd.get<int64_t>();
    const std::string text(first.begin() + 2 * sizeof(int64_t), first.end());
    if (rank == comm->rank()) std::rethrow_exception(mine);  // the message a plain run gives
    throwAs(k, "rank " + std::to_string(rank) + " of " + std::to_string(comm->size()) + ": " + text);
}

// HEXREFINE_FAULT=RANK:STAGE:KIND, for the fault tests only: at STAGE (input, refine, output)
// rank RANK fails with KIND: io (a file it cannot read), oom (no memory) or kill (dies).
void injectFault(Comm* comm, const std::string& stageName) {
    const char* spec = std::getenv("HEXREFINE_FAULT");
    if (!spec || !comm) return;
    const std::string s = spec;
    const size_t a = s.find(':'), b = s.find(':', a + 1);
    if (a == std::string::npos || b == std::string::npos) return;
    if (std::atoi(s.substr(0, a).c_str()) != comm->rank() || s.substr(a + 1, b - a - 1) != stageName) return;
    const std::string kind = s.substr(b + 1);
    if (kind == "io") throw IoError("cannot read the input on this rank (HEXREFINE_FAULT)");
    if (kind == "oom") throw std::bad_alloc();
    if (kind == "kill") std::raise(SIGKILL);
}

}  // namespace hexrefine::io::stage
