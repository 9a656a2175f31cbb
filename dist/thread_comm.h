// thread_comm.h: the engine's Comm (core/comm.h) between threads of one process.
//
// For tests only: runs P "ranks" as threads so that the distributed refinement can be
// checked against the serial one on many seeds in one process, cheaply. Production runs
// and the MPI tests use dist/mpi_comm.h. If one rank throws, every rank waiting on it
// throws too (no hang), and runRanks rethrows the first failure.
#pragma once

#include <functional>

#include "core/comm.h"

namespace hexrefine::dist {

void runRanks(int P, const std::function<void(Comm&)>& rankMain);

}  // namespace hexrefine::dist
