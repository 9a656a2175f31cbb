// fuzz_vdb_level_set: io::readLevelSet (the only level set of the file, or none) and the
// zero crossing the pipeline takes of it next.
#include "core/level_set.h"
#include "fuzz/vdb_fuzz.h"
#include "io/vdb_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    return hexrefine::fuzz::fuzzVdb(data, size, [](const std::string& path) {
        if (auto ls = hexrefine::io::readLevelSet(path, "", /*required=*/false))
            hexrefine::checkedZeroCrossing(*ls, "the level set");
    });
}
