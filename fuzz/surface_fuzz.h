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

#include "core/surface_check.h"
#include "fuzz/fuzz_input.h"
#include "io/surface_mesh.h"

namespace hexrefine::fuzz {

inline int fuzzSurface(const uint8_t* data, size_t size, const char* ext) {
    static tbb::global_control oneThread(tbb::global_control::max_allowed_parallelism, 1);
    return fuzzFile(data, size, ext, [](const std::string& path) {
        const io::TriangleMesh m = io::readSurfaceMesh(path);
        const SurfaceReport r = checkSurface(m.points, m.triangles);
        surfaceAreaWithin(m.points, m.triangles, r.lo, r.hi);
    });
}

}  // namespace hexrefine::fuzz
