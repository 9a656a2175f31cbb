#include "core/templates.h"

#include <algorithm>

#include "core/errors.h"
#include "core/hex_topology.h"

namespace hexrefine {

const char* hexOriginName(HexOrigin o) {
    switch (o) {
        case HexOrigin::Base: return "base";
        case HexOrigin::Uniform: return "uniform";
        case HexOrigin::One: return "1-template";
        case HexOrigin::Two: return "2-template";
        case HexOrigin::ThreeKite: return "3-template kite";
        case HexOrigin::ThreeTop: return "3-template top";
        case HexOrigin::Four: return "4-template";
        case HexOrigin::Merged: return "3-template merge";
    }
    return "?";
}

namespace {

// A point of the canonical cube in half units: coordinates in {0,1,2}.
struct Half {
    int x, y, z;
};

Recipe recipeOf(Half p) {
    Recipe r{};
    const int t[3] = {p.x, p.y, p.z};
    for (int i = 0; i < 8; ++i) {
        int w = 16;
        for (int a = 0; a < 3; ++a) {
            // factor t/2 for a corner at 1, (2-t)/2 for a corner at 0
            const int f = kCorner[i][a] ? t[a] : 2 - t[a];
            w = w * f / 2;
        }
        r[i] = uint8_t(w);
    }
    return r;
}

Recipe recipeOfCorners(std::initializer_list<std::pair<int, int>> cw) {
    Recipe r{};
    for (auto [c, w] : cw) r[c] = uint8_t(w);
    return r;
}

// Position of a recipe on the unit cube scaled by 16 (exact integers).
std::array<int, 3> unitPos(const Recipe& r) {
    std::array<int, 3> p{0, 0, 0};
    for (int i = 0; i < 8; ++i)
        for (int a = 0; a < 3; ++a) p[a] += r[i] * kCorner[i][a];
    return p;
}

// Sign of the Jacobian at the parametric centre of a hex given by recipes.
long centreJacobian(const std::array<Recipe, 8>& v) {
    std::array<std::array<int, 3>, 8> p;
    for (int i = 0; i < 8; ++i) p[i] = unitPos(v[i]);
    long a[3], b[3], c[3];
    for (int k = 0; k < 3; ++k) {
        a[k] = (p[1][k] - p[0][k]) + (p[2][k] - p[3][k]) + (p[5][k] - p[4][k]) + (p[6][k] - p[7][k]);
        b[k] = (p[3][k] - p[0][k]) + (p[2][k] - p[1][k]) + (p[7][k] - p[4][k]) + (p[6][k] - p[5][k]);
        c[k] = (p[4][k] - p[0][k]) + (p[5][k] - p[1][k]) + (p[6][k] - p[2][k]) + (p[7][k] - p[3][k]);
    }
    return a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
           a[2] * (b[0] * c[1] - b[1] * c[0]);
}

// Child faces as vertex sets, so provenance survives vertex reordering.
uint8_t faceCornerSet(int f, const int* order) {
    uint8_t m = 0;
    for (int k = 0; k < 4; ++k) m |= uint8_t(1u << order[kFace[f][k]]);
    return m;
}

// Make a child positively oriented (reversing both loops if needed), carrying its
// per-face provenance along with the vertices.
ChildSpec orient(ChildSpec c) {
    if (centreJacobian(c.v) >= 0) return c;
    ChildSpec o = c;
    for (int i = 0; i < 8; ++i) o.v[i] = c.v[kFlipOrder[i]];
    // New face g has old vertices kFlipOrder[...]; find the old face with that set.
    const int identity[8] = {0, 1, 2, 3, 4, 5, 6, 7};
    for (int g = 0; g < 6; ++g) {
        const uint8_t set = faceCornerSet(g, kFlipOrder);
        for (int f = 0; f < 6; ++f)
            if (faceCornerSet(f, identity) == set) o.parentFace[g] = c.parentFace[f];
    }
    return o;
}

ChildSpec makeChild(std::array<Recipe, 8> v, HexOrigin origin) {
    {
        ChildSpec probe;
        probe.v = v;
        if (centreJacobian(v) < 0) {
            for (int i = 0; i < 8; ++i) probe.v[i] = v[kFlipOrder[i]];
            v = probe.v;
        }
    }
    ChildSpec c;
    c.v = v;
    c.origin = origin;
    for (int f = 0; f < 6; ++f) {
        c.parentFace[f] = -1;
        for (int pf = 0; pf < 6; ++pf) {
            const uint8_t allowed = faceMask(pf);
            bool inside = true;
            for (int k = 0; k < 4 && inside; ++k) {
                const Recipe& r = v[kFace[f][k]];
                for (int i = 0; i < 8; ++i)
                    if (r[i] && !(allowed >> i & 1)) inside = false;
            }
            if (inside) c.parentFace[f] = int8_t(pf);
        }
    }
    return c;
}

ChildSpec childOfHalves(std::array<Half, 8> h, HexOrigin origin) {
    std::array<Recipe, 8> v;
    for (int i = 0; i < 8; ++i) v[i] = recipeOf(h[i]);
    return makeChild(v, origin);
}

Half permute(Half p, int a, int b) {  // swap axes a and b
    int c[3] = {p.x, p.y, p.z};
    std::swap(c[a], c[b]);
    return {c[0], c[1], c[2]};
}

// Canonical template: marked corners and children, before any symmetry.
struct Canonical {
    CaseKind kind;
    uint8_t marked;
    std::vector<ChildSpec> children;
    int unmarked = -1;
    std::array<MergeSpec, 2> merge{};
};

std::vector<Canonical> canonicalTemplates() {
    std::vector<Canonical> out;
    // 1-template: corner 0 marked; the octant at it and three hexes that each own one
    // far face and share the edge from the cell centre to the far corner.
    {
        Canonical t{CaseKind::One, 0x01, {}};
        t.children.push_back(childOfHalves(
            {{{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}}},
            HexOrigin::One));
        const std::array<Half, 8> hx = {
            {{1, 0, 0}, {2, 0, 0}, {2, 2, 0}, {1, 1, 0}, {1, 0, 1}, {2, 0, 2}, {2, 2, 2}, {1, 1, 1}}};
        t.children.push_back(childOfHalves(hx, HexOrigin::One));
        for (int other : {1, 2}) {
            std::array<Half, 8> h;
            for (int i = 0; i < 8; ++i) h[i] = permute(hx[i], 0, other);
            t.children.push_back(childOfHalves(h, HexOrigin::One));
        }
        out.push_back(std::move(t));
    }
    // 2-template: edge 0-3 (along y at x=0,z=0) marked; three prisms along y.
    {
        Canonical t{CaseKind::Two, uint8_t(0x01 | 0x08), {}};
        const int quads[3][4][2] = {{{0, 0}, {1, 0}, {1, 1}, {0, 1}},
                                    {{1, 0}, {2, 0}, {2, 2}, {1, 1}},
                                    {{0, 1}, {1, 1}, {2, 2}, {0, 2}}};
        for (const auto& q : quads) {
            std::array<Half, 8> h;
            for (int i = 0; i < 4; ++i) {
                h[i] = {q[i][0], 0, q[i][1]};
                h[i + 4] = {q[i][0], 2, q[i][1]};
            }
            t.children.push_back(childOfHalves(h, HexOrigin::Two));
        }
        out.push_back(std::move(t));
    }
    // 4-template: face z=0 marked; two halves.
    {
        Canonical t{CaseKind::Four, 0x0F, {}};
        for (int lo : {0, 1}) {
            std::array<Half, 8> h;
            for (int i = 0; i < 4; ++i) {
                h[i] = {2 * kCorner[i][0], 2 * kCorner[i][1], lo};
                h[i + 4] = {2 * kCorner[i][0], 2 * kCorner[i][1], lo + 1};
            }
            t.children.push_back(childOfHalves(h, HexOrigin::Four));
        }
        out.push_back(std::move(t));
    }
    // 3-template: corners 0,3,2 of face z=0 marked, U = corner 1. The midpoints of the
    // two plane edges at U merge into M0, the centres of the two side faces at U into
    // M1; the wedge around U goes to the neighbours A (across +x) and B (across -y).
    {
        Canonical t{CaseKind::Three, uint8_t(0x01 | 0x08 | 0x04), {}};
        t.unmarked = 1;
        const Recipe m0 = recipeOfCorners({{0, 4}, {1, 8}, {2, 4}});
        const Recipe m1 = recipeOfCorners({{0, 2}, {1, 4}, {2, 2}, {4, 2}, {5, 4}, {6, 2}});
        const Recipe v0 = recipeOf({0, 0, 0}), v2 = recipeOf({2, 2, 0}), v3 = recipeOf({0, 2, 0});
        const Recipe e04 = recipeOf({0, 0, 1}), e26 = recipeOf({2, 2, 1}), e37 = recipeOf({0, 2, 1});
        t.children.push_back(makeChild({v0, m0, v2, v3, e04, m1, e26, e37}, HexOrigin::ThreeKite));
        t.children.push_back(makeChild({e04, m1, e26, e37, recipeOf({0, 0, 2}), recipeOf({2, 0, 2}),
                                        recipeOf({2, 2, 2}), recipeOf({0, 2, 2})},
                                       HexOrigin::ThreeTop));
        t.merge[0] = {1, recipeOf({2, 1, 0}), recipeOf({2, 1, 1}), m0, m1};  // A across +x
        t.merge[1] = {2, recipeOf({1, 0, 0}), recipeOf({1, 0, 1}), m0, m1};  // B across -y
        // The side faces through M0/M1 no longer lie in the cell's faces but still
        // border A or B: they belong to the face whose merged nodes they carry.
        for (ChildSpec& ch : t.children)
            for (int f = 0; f < 6; ++f) {
                if (ch.parentFace[f] >= 0) continue;
                for (const MergeSpec& m : t.merge) {
                    bool inside = true;
                    for (int k = 0; k < 4 && inside; ++k) {
                        Recipe r = ch.v[kFace[f][k]];
                        if (r == m.m0) r = m.edgeMid;
                        else if (r == m.m1) r = m.faceCentre;
                        for (int i = 0; i < 8; ++i)
                            if (r[i] && !(faceMask(m.parentFace) >> i & 1)) inside = false;
                    }
                    if (inside) ch.parentFace[f] = int8_t(m.parentFace);
                }
            }
        out.push_back(std::move(t));
    }
    return out;
}

struct Symmetry {
    int perm[3];
    bool flip[3];
    int corner[8];  // canonical corner i -> actual corner
    bool reflects;
};

std::vector<Symmetry> cubeSymmetries() {
    std::vector<Symmetry> out;
    const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    const bool odd[6] = {false, true, true, false, false, true};
    for (int p = 0; p < 6; ++p)
        for (int f = 0; f < 8; ++f) {
            Symmetry s;
            int flips = 0;
            for (int a = 0; a < 3; ++a) {
                s.perm[a] = perms[p][a];
                s.flip[a] = (f >> a) & 1;
                flips += s.flip[a];
            }
            s.reflects = odd[p] != (flips % 2 == 1);
            for (int i = 0; i < 8; ++i) {
                int q[3];
                for (int a = 0; a < 3; ++a) {
                    const int c = kCorner[i][s.perm[a]];
                    q[a] = s.flip[a] ? 1 - c : c;
                }
                s.corner[i] = cornerIndex(q[0], q[1], q[2]);
            }
            out.push_back(s);
        }
    return out;
}

Recipe mapRecipe(const Recipe& r, const Symmetry& s) {
    Recipe o{};
    for (int i = 0; i < 8; ++i) o[s.corner[i]] = r[i];
    return o;
}

int mapFace(int f, const Symmetry& s) {
    uint8_t m = 0;
    for (int k = 0; k < 4; ++k) m |= uint8_t(1u << s.corner[kFace[f][k]]);
    for (int g = 0; g < 6; ++g)
        if (faceMask(g) == m) return g;
    throw InternalError("templates: a cube symmetry does not map faces to faces");
}

std::array<TemplateCase, 256> buildTable() {
    std::array<TemplateCase, 256> table;
    table[0].kind = CaseKind::Keep;
    table[255].kind = CaseKind::Keep;
    const auto syms = cubeSymmetries();
    for (const Canonical& t : canonicalTemplates()) {
        for (const Symmetry& s : syms) {
            uint8_t mask = 0;
            for (int i = 0; i < 8; ++i)
                if (t.marked >> i & 1) mask |= uint8_t(1u << s.corner[i]);
            TemplateCase& c = table[mask];
            if (c.kind != CaseKind::Invalid) continue;  // first symmetry wins: deterministic
            c.kind = t.kind;
            for (const ChildSpec& ch : t.children) {
                ChildSpec m;
                for (int i = 0; i < 8; ++i) m.v[i] = mapRecipe(ch.v[i], s);
                for (int f = 0; f < 6; ++f)
                    m.parentFace[f] = ch.parentFace[f] < 0 ? int8_t(-1) : int8_t(mapFace(ch.parentFace[f], s));
                m.origin = ch.origin;
                c.children.push_back(orient(m));
            }
            if (t.kind == CaseKind::One || t.kind == CaseKind::Two)
                for (int f = 0; f < 6; ++f)
                    if (!(mask & faceMask(f))) c.untaggedFaces |= uint8_t(1u << f);
            if (t.kind == CaseKind::Three || t.kind == CaseKind::Four)
                for (int f = 0; f < 6; ++f)
                    if ((mask & faceMask(f)) == mask) c.planeFace = f;
            if (t.kind == CaseKind::Three) {
                c.unmarked = s.corner[t.unmarked];
                for (int k = 0; k < 2; ++k) {
                    const MergeSpec& m = t.merge[k];
                    c.merge[k] = {mapFace(m.parentFace, s), mapRecipe(m.edgeMid, s),
                                  mapRecipe(m.faceCentre, s), mapRecipe(m.m0, s),
                                  mapRecipe(m.m1, s)};
                }
            }
        }
    }
    return table;
}

}  // namespace

const TemplateCase& templateCase(uint8_t mask) {
    static const std::array<TemplateCase, 256> table = buildTable();
    return table[mask];
}

std::string describeMask(uint8_t mask) {
    std::string s = "corners {";
    bool first = true;
    for (int i = 0; i < 8; ++i)
        if (mask >> i & 1) {
            if (!first) s += ",";
            s += std::to_string(i);
            first = false;
        }
    return s + "} marked";
}

Key applyRecipe(const Recipe& r, const std::array<Key, 8>& c) {
    Key s;
    for (int i = 0; i < 8; ++i) {
        if (!r[i]) continue;
        s.x += r[i] * c[i].x;
        s.y += r[i] * c[i].y;
        s.z += r[i] * c[i].z;
    }
    if ((s.x & 15) || (s.y & 15) || (s.z & 15))
        throw InternalError("templates: a sub-hex node falls between the integer node keys (key lattice too coarse)");
    return {s.x / 16, s.y / 16, s.z / 16};
}

}  // namespace hexrefine
