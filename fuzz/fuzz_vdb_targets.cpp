// fuzz_vdb_targets: io::readTargetLevels (the file's only grid) over a 64^3 base grid.
#include "fuzz/vdb_fuzz.h"
#include "io/vdb_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    return hexrefine::fuzz::fuzzVdb(data, size, [](const std::string& path) {
        hexrefine::GridSpec grid;
        grid.dims = {64, 64, 64};
        hexrefine::io::readTargetLevels(path, grid);
    });
}
