// vdb_fuzz.h: the body of the .vdb fuzz targets (fuzz_vdb_level_set, fuzz_vdb_feature,
// fuzz_vdb_targets). The bytes become a .vdb file (one per process, reused), read by
// the reader the CLI uses and looked at as the pipeline looks next (the zero crossing,
// the active bounds). Refusals (InputError, IoError) are expected; anything else
// escaping, a crash, a hang, a leak or a huge allocation is a finding.
#pragma once

#include "fuzz/fuzz_input.h"

namespace hexrefine::fuzz {

template <typename Read>
int fuzzVdb(const uint8_t* data, size_t size, Read read) {
    return fuzzFile(data, size, ".vdb", read);
}

}  // namespace hexrefine::fuzz
