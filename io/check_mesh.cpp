#include "io/check_mesh.h"

#include "core/errors.h"
#include "core/validate.h"
#include "io/atomic_file.h"
#include "io/vtu.h"

namespace hexrefine::io {

int checkMeshFile(const std::string& path, double minSJ, std::ostream& out) {
    VtuContents c;
    try {
        c = readVtu(path);
    } catch (const IoError& e) {
        throw InputError(e.what());
    }
    ValidateOptions vo;
    if (c.hasTargets) vo.coverage = coverageFromSplitCells(c.mesh.unitShift, c.targets);
    vo.boxDomain = c.hexrefineGrid && c.wholeDomain;
    ValidationReport v = validate(c.mesh, vo);
    out << path << ": "
        << (c.hexrefineGrid ? (c.wholeDomain ? "hexrefine mesh" : "hexrefine mesh, a part of its grid (kept inside or outside)")
                            : "hex mesh without hexrefine grid data")
        << "\n"
        << formatValidation(v);
    bool ok = v.ok();
    if (c.hexrefineGrid && c.maxSnapError > 1e-6) {
        out << "nodes off the recorded lattice by up to " << c.maxSnapError << " cells\n";
        ok = false;
    }
    if (minSJ > 0 && v.quality.minSJ < minSJ) {
        out << "minimum scaled Jacobian " << v.quality.minSJ << " is below the required " << minSJ << "\n";
        ok = false;
    }
    out << (ok ? "check passed\n" : "check FAILED\n");
    return ok ? 0 : 1;
}

}  // namespace hexrefine::io
