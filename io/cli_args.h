// cli_args.h: the command line's words turned into a job, every value checked before
// any work (a bad one is a UsageError naming the option). The hexrefine tool is this plus
// runJob / checkMeshFile; the fuzzer drives the same parser.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "io/pipeline.h"

namespace hexrefine::io {

struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

extern const char* const kUsage;

struct RefineArgs {
    JobSpec job;
    bool quiet = false;
};
// The words after "refine".
RefineArgs parseRefineArgs(const std::vector<std::string>& args);

struct CheckArgs {
    std::string path;
    double minSJ = 0;
};
// The words after "check".
CheckArgs parseCheckArgs(const std::vector<std::string>& args);

}  // namespace hexrefine::io
