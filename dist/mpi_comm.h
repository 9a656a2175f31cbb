// mpi_comm.h: the engine's Comm (core/comm.h) over MPI, and the MPI session of a run.
//
// The only MPI user in hexrefine (the header keeps <mpi.h> out of everything else).
// A run started by mpirun initialises MPI with MPI_THREAD_SERIALIZED: TBB threads do the
// work inside a rank, one thread at a time talks to the other ranks. A plain run does
// not touch MPI at all: it is the one-rank case of the same code.
// Messages of any size: each is sent as its length, then chunks of at most 1 GiB (MPI
// counts are int).
#pragma once

#include <memory>

#include "core/comm.h"

namespace hexrefine::dist {

class MpiSession {
public:
    // True when an MPI launcher (Open MPI's mpirun, or PMI) started this process.
    static bool launched();
    MpiSession(int* argc, char*** argv);
    ~MpiSession();
    MpiSession(const MpiSession&) = delete;
    MpiSession& operator=(const MpiSession&) = delete;
    Comm& world();
    // Ends every rank at once with this exit status (after a failure on one rank).
    [[noreturn]] void abort(int status);

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace hexrefine::dist
