// quality.h: element quality of one hexahedron, as Verdict defines it.
//
// Scaled Jacobian (Verdict v_hex_scaled_jacobian): the minimum, over the 8 corners and
// the centre, of det[a,b,c]/(|a||b||c|), with a,b,c the three edges leaving a corner in
// right-handed order, or at the centre the three principal axes. 1 for a cube,
// <= 0 for an inverted element. Volume is the exact volume of the trilinear hex.
#pragma once

#include <array>

namespace hexrefine {

using Point3 = std::array<double, 3>;
using HexPoints = std::array<Point3, 8>;

double scaledJacobian(const HexPoints& p);

// Smallest unnormalised corner Jacobian determinant (positive for a valid hex).
double minCornerJacobian(const HexPoints& p);

// Exact volume of the trilinear hex (2x2x2 Gauss integration of det J is exact).
double hexVolume(const HexPoints& p);

}  // namespace hexrefine
