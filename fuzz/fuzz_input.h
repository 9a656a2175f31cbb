// fuzz_input.h: what every file-reading fuzz target shares. The bytes become a file of
// the target's extension (one per process, reused) for the reader the CLI uses; its
// refusals (IoError, InputError) are expected, anything else escaping is a finding.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "core/errors.h"
#include "io/atomic_file.h"

namespace hexrefine::fuzz {

class ScratchFile {
public:
    explicit ScratchFile(const char* ext) : path_("/dev/shm/hexrefine_fuzz_" + std::to_string(getpid()) + ext) {}
    ~ScratchFile() { std::remove(path_.c_str()); }
    const std::string& write(const uint8_t* data, size_t size) {
        FILE* f = std::fopen(path_.c_str(), "wb");
        if (!f || std::fwrite(data, 1, size, f) != size || std::fclose(f) != 0) std::abort();
        return path_;
    }

private:
    std::string path_;
};

// read(path) on the bytes as a file of extension ext; refusals end the execution.
template <typename Read>
int fuzzFile(const uint8_t* data, size_t size, const char* ext, Read read) {
    static ScratchFile file(ext);
    const std::string& path = file.write(data, size);
    try {
        read(path);
    } catch (const io::IoError&) {
    } catch (const InputError&) {
    }
    return 0;
}

}  // namespace hexrefine::fuzz
