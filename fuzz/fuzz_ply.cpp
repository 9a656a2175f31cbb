// fuzz_ply: the .ply reader (ascii and binary) and the surface checks (fuzz/surface_fuzz.h).
#include "fuzz/surface_fuzz.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    return hexrefine::fuzz::fuzzSurface(data, size, ".ply");
}
