// fuzz_vtu: `hexrefine check` on any bytes: the .vtu reader and every validator, through
// the same function the command runs (io::checkMeshFile). Each input gets a verdict or
// an InputError; anything else escaping, a crash, a hang or a huge allocation is a finding.
#include <cstdint>
#include <sstream>
#include <string>

#include "core/errors.h"
#include "fuzz/fuzz_input.h"
#include "io/check_mesh.h"

// Only InputError is a refusal here: checkMeshFile reports unreadable files that way.
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static hexrefine::fuzz::ScratchFile scratch(".vtu");
    const std::string& path = scratch.write(data, size);
    std::ostringstream verdict;
    try {
        hexrefine::io::checkMeshFile(path, 0, verdict);
    } catch (const hexrefine::InputError&) {
        // a refusal with its message: expected for bad input
    }
    return 0;
}
