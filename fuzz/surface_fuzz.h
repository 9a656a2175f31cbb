// surface_fuzz.h: the body of the surface-mesh fuzz targets (fuzz_stl, fuzz_obj,
// fuzz_off, fuzz_ply). The bytes become a file of the target's extension (one per
// process, reused), which is read and checked as the pipeline checks what it read:
// the surface report and the surface's area. Not the level set: OpenVDB's
// mesh-to-volume allocates its trees' top nodes (megabytes) even for one triangle,
// 50 ms an execution under the sanitizers; tests/test_surface.cpp covers its guards.
// Refusals (IoError, InputError) are expected; anything else escaping, a crash, a
// hang or a huge allocation is a finding. One TBB thread: a finding must replay the
// same way, and idle workers would spin on cores others share.
#pragma once

#include <tbb/global_control.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include "core/errors.h"
#include "core/surface_check.h"
#include "io/atomic_file.h"
#include "io/surface_mesh.h"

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

inline int fuzzSurface(const uint8_t* data, size_t size, const char* ext) {
    static tbb::global_control oneThread(tbb::global_control::max_allowed_parallelism, 1);
    static ScratchFile file(ext);
    const std::string& path = file.write(data, size);
    try {
        const io::TriangleMesh m = io::readSurfaceMesh(path);
        const SurfaceReport r = checkSurface(m.points, m.triangles);
        surfaceAreaWithin(m.points, m.triangles, r.lo, r.hi);
    } catch (const io::IoError&) {
    } catch (const InputError&) {
    }
    return 0;
}

}  // namespace hexrefine::fuzz
