// vdb_fuzz.h: the body of the .vdb fuzz targets (fuzz_vdb_level_set, fuzz_vdb_feature,
// fuzz_vdb_targets). The bytes become a .vdb file (one per process, reused), read by
// the reader the CLI uses and looked at as the pipeline looks next (the zero crossing,
// the active bounds). Refusals (InputError, IoError) are expected; anything else
// escaping, a crash, a hang, a leak or a huge allocation is a finding.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "core/errors.h"
#include "io/atomic_file.h"

namespace hexrefine::fuzz {

class ScratchVdb {
public:
    ScratchVdb() : path_("/dev/shm/hexrefine_fuzz_vdb_" + std::to_string(getpid()) + ".vdb") {}
    ~ScratchVdb() { std::remove(path_.c_str()); }
    const std::string& write(const uint8_t* data, size_t size) {
        FILE* f = std::fopen(path_.c_str(), "wb");
        if (!f || std::fwrite(data, 1, size, f) != size || std::fclose(f) != 0) std::abort();
        return path_;
    }

private:
    std::string path_;
};

template <typename Read>
int fuzzVdb(const uint8_t* data, size_t size, Read read) {
    static ScratchVdb file;
    const std::string& path = file.write(data, size);
    try {
        read(path);
    } catch (const io::IoError&) {
    } catch (const InputError&) {
    }
    return 0;
}

}  // namespace hexrefine::fuzz
