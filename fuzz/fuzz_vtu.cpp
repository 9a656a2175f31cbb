// fuzz_vtu: `hexrefine check` on any bytes: the .vtu reader and every validator, through
// the same function the command runs (io::checkMeshFile). Each input gets a verdict or
// an InputError; anything else escaping, a crash, a hang or a huge allocation is a finding.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <sstream>
#include <string>

#include "core/errors.h"
#include "io/check_mesh.h"

namespace {

// One file per process, reused, removed at exit.
struct Scratch {
    std::string path = "/dev/shm/fuzz_vtu_" + std::to_string(getpid()) + ".vtu";
    ~Scratch() { std::remove(path.c_str()); }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static Scratch scratch;
    FILE* f = std::fopen(scratch.path.c_str(), "wb");
    if (!f) return 0;
    std::fwrite(data, 1, size, f);
    std::fclose(f);
    std::ostringstream verdict;
    try {
        hexrefine::io::checkMeshFile(scratch.path, 0, verdict);
    } catch (const hexrefine::InputError&) {
        // a refusal with its message: expected for bad input
    }
    return 0;
}
