// surface_fuzz.h: the body of the surface-mesh fuzz targets (fuzz_stl, fuzz_obj,
// fuzz_off, fuzz_ply). The bytes become a file of the target's extension (one per
// process, reused), which is read and checked as the pipeline checks what it read:
// the surface report and the surface's area; for tiny meshes also the level set, at a
// coarse voxel so that an execution stays fast. Refusals (IoError, InputError) are
// expected; anything else escaping, a crash, a hang or a huge allocation is a finding.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <string>

#include "core/errors.h"
#include "core/level_set.h"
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
    static ScratchFile file(ext);
    const std::string& path = file.write(data, size);
    try {
        const io::TriangleMesh m = io::readSurfaceMesh(path);
        const SurfaceReport r = checkSurface(m.points, m.triangles);
        surfaceAreaWithin(m.points, m.triangles, r.lo, r.hi);
        double extent = 0;
        for (int a = 0; a < 3; ++a) extent = std::max(extent, r.hi[size_t(a)] - r.lo[size_t(a)]);
        if (m.triangles.size() <= 8 && extent > 0) levelSetFromTriangles(m.points, m.triangles, extent / 4, 3.0, 3.0);
    } catch (const io::IoError&) {
    } catch (const InputError&) {
    }
    return 0;
}

}  // namespace hexrefine::fuzz
