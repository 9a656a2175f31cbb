// fuzz_vdb_feature: io::readFeatureGrid (the grid named "density" of the file) and its
// active bounds, which the pipeline takes next.
#include "core/level_set.h"
#include "fuzz/vdb_fuzz.h"
#include "io/vdb_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    return hexrefine::fuzz::fuzzVdb(data, size, [](const std::string& path) {
        hexrefine::activeBounds(*hexrefine::io::readFeatureGrid("density", path));
    });
}
