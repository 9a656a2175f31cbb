// quality.h: element quality of one hexahedron, as Verdict defines it.
//
// Scaled Jacobian (Verdict v_hex_scaled_jacobian): the minimum, over the 8 corners and
// the centre, of det[a,b,c]/(|a||b||c|), with a,b,c the three edges leaving a corner in
// right-handed order, or at the centre the three principal axes. 1 for a cube,
// <= 0 for an inverted element. Volume is the exact volume of the trilinear hex.
#pragma once

#include <array>
#include <cstdint>

#include "core/key.h"

namespace hexrefine {

using Point3 = std::array<double, 3>;
using HexPoints = std::array<Point3, 8>;

double scaledJacobian(const HexPoints& p);

// Smallest unnormalised corner Jacobian determinant (positive for a valid hex).
double minCornerJacobian(const HexPoints& p);

// Exact volume of the trilinear hex (2x2x2 Gauss integration of det J is exact).
double hexVolume(const HexPoints& p);

// The same on exact integer corners, in integer arithmetic: corners given relative to
// corner 0, every component below kExactLimit in magnitude (hexrefine's hexes are at
// most 1.25 base cells of 2^(levels+20) units).
inline constexpr int64_t kExactLimit = int64_t(1) << 37;
using HexKeys = std::array<Key, 8>;
// 12 times the volume (the divergence theorem over the six bilinear faces, whose flux
// integrals have denominators 4; times 3 for the divergence of x).
__int128 hexVolume12(const HexKeys& rel);
// Whether every corner Jacobian determinant is positive, exactly.
bool cornerJacobiansPositive(const HexKeys& rel);

}  // namespace hexrefine
