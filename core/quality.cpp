#include "core/quality.h"

#include <algorithm>
#include <cfloat>
#include <cmath>

#include "core/hex_topology.h"

namespace hexrefine {

namespace {

inline Point3 sub(const Point3& a, const Point3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline Point3 add(const Point3& a, const Point3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline double dot(const Point3& a, const Point3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline double det3(const Point3& a, const Point3& b, const Point3& c) {
    return a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
           a[2] * (b[0] * c[1] - b[1] * c[0]);
}

// The three edges leaving each corner, right-handed (Verdict's order).
constexpr int kCornerEdges[8][3] = {{1, 3, 4}, {2, 0, 5}, {3, 1, 6}, {0, 2, 7},
                                    {7, 5, 0}, {4, 6, 1}, {5, 7, 2}, {6, 4, 3}};

double normalised(const Point3& a, const Point3& b, const Point3& c) {
    const double l = std::sqrt(dot(a, a) * dot(b, b) * dot(c, c));
    if (l <= DBL_MIN) return 0.0;  // a degenerate edge: as bad as flat
    return det3(a, b, c) / l;
}

// Triple products of exact integer vectors (components below 2^40: no overflow).
using I128 = __int128;
inline I128 idet3(const Key& a, const Key& b, const Key& c) {
    const I128 x = I128(b.y) * c.z - I128(b.z) * c.y;
    const I128 y = I128(b.z) * c.x - I128(b.x) * c.z;
    const I128 z = I128(b.x) * c.y - I128(b.y) * c.x;
    return x * a.x + y * a.y + z * a.z;
}

}  // namespace

double scaledJacobian(const HexPoints& p) {
    // Principal axes at the centre.
    Point3 xi = add(add(sub(p[1], p[0]), sub(p[2], p[3])), add(sub(p[5], p[4]), sub(p[6], p[7])));
    Point3 et = add(add(sub(p[3], p[0]), sub(p[2], p[1])), add(sub(p[7], p[4]), sub(p[6], p[5])));
    Point3 ze = add(add(sub(p[4], p[0]), sub(p[5], p[1])), add(sub(p[6], p[2]), sub(p[7], p[3])));
    double m = normalised(xi, et, ze);
    for (int n = 0; n < 8; ++n) {
        const int* e = kCornerEdges[n];
        m = std::min(m, normalised(sub(p[e[0]], p[n]), sub(p[e[1]], p[n]), sub(p[e[2]], p[n])));
    }
    return m;
}

double minCornerJacobian(const HexPoints& p) {
    double m = DBL_MAX;
    for (int n = 0; n < 8; ++n) {
        const int* e = kCornerEdges[n];
        m = std::min(m, det3(sub(p[e[0]], p[n]), sub(p[e[1]], p[n]), sub(p[e[2]], p[n])));
    }
    return m;
}

double hexVolume(const HexPoints& p) {
    const double g = 0.5 / std::sqrt(3.0);
    const double t[2] = {0.5 - g, 0.5 + g};
    double v = 0.0;
    for (double w : t)
        for (double s : t)
            for (double r : t) {
                // Derivatives of the trilinear map x(r,s,w).
                Point3 dr{0, 0, 0}, ds{0, 0, 0}, dw{0, 0, 0};
                const double R[2] = {1 - r, r}, S[2] = {1 - s, s}, W[2] = {1 - w, w};
                const int cx[8] = {0, 1, 1, 0, 0, 1, 1, 0}, cy[8] = {0, 0, 1, 1, 0, 0, 1, 1},
                          cz[8] = {0, 0, 0, 0, 1, 1, 1, 1};
                for (int n = 0; n < 8; ++n) {
                    const double sr = cx[n] ? 1 : -1, ss = cy[n] ? 1 : -1, sw = cz[n] ? 1 : -1;
                    const double fr = sr * S[cy[n]] * W[cz[n]];
                    const double fs = R[cx[n]] * ss * W[cz[n]];
                    const double fw = R[cx[n]] * S[cy[n]] * sw;
                    for (int a = 0; a < 3; ++a) {
                        dr[a] += fr * p[n][a];
                        ds[a] += fs * p[n][a];
                        dw[a] += fw * p[n][a];
                    }
                }
                v += det3(dr, ds, dw) / 8.0;
            }
    return v;
}

__int128 hexVolume12(const HexKeys& q) {
    // A bilinear face a,b,c,d (outward loop) with e1 = b-a, e2 = d-a, w = a-b+c-d has
    // flux integral of x: [a,e1,e2] + [a,e1,w]/2 + [a,w,e2]/2 - [e1,e2,w]/4. Faces through
    // corner 0 (the origin here) keep only the last term.
    I128 v = 0;
    for (int f = 0; f < 6; ++f) {
        const Key& a = q[kFace[f][0]];
        const Key& b = q[kFace[f][1]];
        const Key& c = q[kFace[f][2]];
        const Key& d = q[kFace[f][3]];
        const Key e1 = b - a, e2 = d - a, w = a - b + c - d;
        v -= idet3(e1, e2, w);
        if (a.x == 0 && a.y == 0 && a.z == 0) continue;
        v += 4 * idet3(a, e1, e2) + 2 * idet3(a, e1, w) + 2 * idet3(a, w, e2);
    }
    return v;
}

bool cornerJacobiansPositive(const HexKeys& q) {
    for (int n = 0; n < 8; ++n) {
        const int* e = kCornerEdges[n];
        if (idet3(q[e[0]] - q[n], q[e[1]] - q[n], q[e[2]] - q[n]) <= 0) return false;
    }
    return true;
}

}  // namespace hexrefine
