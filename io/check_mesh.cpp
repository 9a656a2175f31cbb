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
    // Every cell field hexrefine defines is compared with what the mesh gives: levels and
    // templates on its own lattice, scaled Jacobians always (exactly the float hexrefine
    // writes; another tool's to within what its rounded coordinates change).
    vo.checkLevels = c.hexrefineGrid && c.hasLevels;
    if (!c.scaledJacobian.empty()) vo.storedSJ = &c.scaledJacobian;
    vo.sjTolerance = c.hexrefineGrid ? 0 : 1e-5;
    vo.tolerance = c.tolerance;
    ValidationReport v = validate(c.mesh, vo);
    out << path << ": "
        << (c.hexrefineGrid ? (c.wholeDomain ? "hexrefine mesh" : "hexrefine mesh, a part of its grid (kept inside or outside)")
                            : "hex mesh without hexrefine grid data")
        << "\n"
        << formatValidation(v);
    bool ok = v.ok();
    if (c.offLattice > 0) {
        out << "nodes off the recorded lattice: " << c.offLattice << " points are not exactly where their lattice "
            << "keys put them (off by up to " << c.maxSnapError << " cells)\n";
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
