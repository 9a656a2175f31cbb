#include "core/reference_refiner.h"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <unordered_set>

#include "core/errors.h"
#include "core/hex_topology.h"
#include "core/templates.h"
#include "core/units.h"

namespace hexrefine {

namespace {

using KeySet = std::unordered_set<Key, KeyHash>;

struct SubHex {
    std::array<Key, 8> v;
    uint8_t tags = 0;
    HexOrigin origin = HexOrigin::Base;
};

struct Cell {
    Key c;  // level-L index
    std::vector<SubHex> hexes;
};

using FaceKey = std::array<Key, 4>;
struct FaceKeyHash {
    size_t operator()(const FaceKey& f) const noexcept {
        KeyHash h;
        size_t s = 0;
        for (const Key& k : f) s = s * 0x100000001B3ull ^ h(k);
        return s;
    }
};
FaceKey faceKey(const SubHex& h, int f) {
    FaceKey k = {h.v[kFace[f][0]], h.v[kFace[f][1]], h.v[kFace[f][2]], h.v[kFace[f][3]]};
    std::sort(k.begin(), k.end());
    return k;
}

struct EdgeKey {
    Key a, b;
    friend bool operator==(const EdgeKey& x, const EdgeKey& y) { return x.a == y.a && x.b == y.b; }
};
struct EdgeKeyHash {
    size_t operator()(const EdgeKey& e) const noexcept {
        KeyHash h;
        return h(e.a) * 31 ^ h(e.b);
    }
};
EdgeKey edgeKey(Key a, Key b) {
    if (b < a) std::swap(a, b);
    return {a, b};
}

struct FaceRef {
    int cell, hex, face;
};

struct SheetFace {
    std::array<Key, 4> loop;  // in the orientation of refs[0]'s face
    FaceRef refs[2];
    int nrefs;
};

class LevelRun {
public:
    LevelRun(const GridSpec& grid, int level, int shift, const RefineOptions& opt) : L_(level), opt_(opt) {
        size_ = int64_t(1) << (shift - level);
        for (int a = 0; a < 3; ++a) {
            nCells_[a] = grid.dims[a] << level;
            extent_[a] = grid.dims[a] << shift;
        }
    }

    void addCell(const Key& c, bool inRegion) {
        Cell cell;
        cell.c = c;
        SubHex h;
        for (int i = 0; i < 8; ++i)
            h.v[i] = {(c.x + kCorner[i][0]) * size_, (c.y + kCorner[i][1]) * size_,
                      (c.z + kCorner[i][2]) * size_};
        h.origin = L_ == 0 ? HexOrigin::Base : HexOrigin::Uniform;
        cell.hexes.push_back(h);
        index_[c] = int(cells_.size());
        cells_.push_back(std::move(cell));
        inR_.push_back(inRegion);
    }

    void run(LevelStats& stats) {
        std::vector<char> region = inR_;
        for (int d = 0; d < 3; ++d) pass(d, region, stats);
    }

    // Final hexes of this level and the next level's cells (children of R_L).
    void collect(std::vector<SubHex>& out, std::vector<uint8_t>& outLevel,
                 std::vector<Key>& nextCells) const {
        const int64_t half = size_ / 2;
        for (size_t ci = 0; ci < cells_.size(); ++ci) {
            const Cell& cell = cells_[ci];
            if (!inR_[ci]) {
                for (const SubHex& h : cell.hexes) {
                    out.push_back(h);
                    outLevel.push_back(uint8_t(L_));
                }
                continue;
            }
            // A region cell must have ended as its eight children, exactly.
            bool ok = cell.hexes.size() == 8;
            std::vector<Key> seen;
            for (const SubHex& h : cell.hexes) {
                if (!ok) break;
                std::array<Key, 8> v = h.v, cube;
                std::sort(v.begin(), v.end());
                const Key& o = v[0];
                for (int i = 0; i < 8; ++i)
                    cube[i] = {o.x + kCorner[i][0] * half, o.y + kCorner[i][1] * half,
                               o.z + kCorner[i][2] * half};
                std::sort(cube.begin(), cube.end());
                ok = v == cube && std::find(seen.begin(), seen.end(), o) == seen.end();
                seen.push_back(o);
            }
            if (!ok)
                throw InternalError("reference: level " + std::to_string(L_) + " cell (" +
                                    std::to_string(cell.c.x) + "," + std::to_string(cell.c.y) +
                                    "," + std::to_string(cell.c.z) +
                                    ") marked for 1-to-8 refinement did not end as 8 cubes");
            for (int i = 0; i < 8; ++i)
                nextCells.push_back({2 * cell.c.x + kCorner[i][0], 2 * cell.c.y + kCorner[i][1],
                                     2 * cell.c.z + kCorner[i][2]});
        }
    }

private:
    bool inDomain(const Key& c) const { return index_.count(c) != 0; }

    bool onPhysicalBoundaryEdge(const Key& a, const Key& b, int d) const {
        for (int ax = 0; ax < 3; ++ax) {
            if (ax == d) continue;
            if (a[ax] == b[ax] && (a[ax] == 0 || a[ax] == extent_[ax])) return true;
        }
        return false;
    }

    // True if k lies on a face between a cell of this level and a hex of the previous
    // level (a node those hexes own: marking it would mean re-templating them).
    bool onFrozenBoundary(const Key& k) const {
        if (L_ == 0) return false;
        for (int a = 0; a < 3; ++a) {
            if (k[a] % size_ != 0 || k[a] <= 0 || k[a] >= extent_[a]) continue;
            const int b = (a + 1) % 3, c = (a + 2) % 3;
            std::vector<int64_t> cb, cc;
            auto cand = [&](int ax, std::vector<int64_t>& out) {
                const int64_t q = k[ax] / size_;
                if (k[ax] % size_ == 0) {
                    if (q - 1 >= 0) out.push_back(q - 1);
                    if (q < nCells_[ax]) out.push_back(q);
                } else {
                    out.push_back(q);
                }
            };
            cand(b, cb);
            cand(c, cc);
            for (int64_t ib : cb)
                for (int64_t ic : cc) {
                    Key lo, hi;
                    lo[a] = k[a] / size_ - 1;
                    hi[a] = k[a] / size_;
                    lo[b] = hi[b] = ib;
                    lo[c] = hi[c] = ic;
                    if (inDomain(lo) != inDomain(hi)) return true;
                }
        }
        return false;
    }

    void pass(int d, std::vector<char>& region, LevelStats& stats) {
        // 1. Faces of all sub-hexes; the sheet is the faces between sub-hexes whose
        //    cells are the two layers of one odd-even pair (found topologically).
        std::unordered_map<FaceKey, std::vector<FaceRef>, FaceKeyHash> faces;
        for (int ci = 0; ci < int(cells_.size()); ++ci)
            for (int hi = 0; hi < int(cells_[ci].hexes.size()); ++hi)
                for (int f = 0; f < 6; ++f)
                    faces[faceKey(cells_[ci].hexes[hi], f)].push_back({ci, hi, f});
        std::vector<SheetFace> sheet;
        for (auto& [fk, refs] : faces) {
            if (refs.size() > 2) throw InternalError("reference: a face shared by more than two hexes");
            const SubHex& h0 = cells_[refs[0].cell].hexes[refs[0].hex];
            SheetFace s;
            for (int k = 0; k < 4; ++k) s.loop[k] = h0.v[kFace[refs[0].face][k]];
            if (refs.size() == 2) {
                const Key& c1 = cells_[refs[0].cell].c;
                const Key& c2 = cells_[refs[1].cell].c;
                if (c1[d] == c2[d] || (c1[d] >> 1) != (c2[d] >> 1)) continue;
                s.refs[0] = refs[0];
                s.refs[1] = refs[1];
                s.nrefs = 2;
                sheet.push_back(s);
            } else if (opt_.oneSidedBoundaryPlane && (nCells_[d] & 1)) {
                // The last odd node plane is the domain boundary: one-sided sheet.
                const Key& c1 = cells_[refs[0].cell].c;
                if (c1[d] != nCells_[d] - 1) continue;
                bool on = true;
                for (const Key& k : s.loop) on = on && k[d] == extent_[d];
                if (!on) continue;
                s.refs[0] = refs[0];
                s.nrefs = 1;
                sheet.push_back(s);
            }
        }

        // 2. Mark the nodes of every sheet face that borders a region cell.
        KeySet marks;
        for (const SheetFace& s : sheet) {
            bool r = false;
            for (int i = 0; i < s.nrefs; ++i) r = r || region[s.refs[i].cell];
            if (r)
                for (const Key& k : s.loop) marks.insert(k);
        }
        const size_t baseMarks = marks.size();

        // 3. Fix-ups to a fixpoint, in rounds that read the previous round's marks
        //    (so the result does not depend on any visiting order).
        std::unordered_map<EdgeKey, std::vector<int>, EdgeKeyHash> edges;
        for (int si = 0; si < int(sheet.size()); ++si)
            for (int k = 0; k < 4; ++k)
                edges[edgeKey(sheet[si].loop[k], sheet[si].loop[(k + 1) % 4])].push_back(si);
        auto count = [&](const SheetFace& s, int* unmarked) {
            int n = 0;
            for (int k = 0; k < 4; ++k) {
                if (marks.count(s.loop[k])) ++n;
                else if (unmarked) *unmarked = k;
            }
            return n;
        };
        for (;;) {
            std::vector<int> cnt(sheet.size());
            std::vector<int> un(sheet.size(), -1);
            for (size_t si = 0; si < sheet.size(); ++si) cnt[si] = count(sheet[si], &un[si]);
            KeySet add;
            for (size_t si = 0; si < sheet.size(); ++si) {
                const SheetFace& s = sheet[si];
                if (cnt[si] == 2) {
                    // two marks on a diagonal: corners 0 and 2 agree
                    if (marks.count(s.loop[0]) == marks.count(s.loop[2]))
                        for (const Key& k : s.loop)
                            if (!marks.count(k)) add.insert(k);
                } else if (cnt[si] == 3) {
                    const int u = un[si];
                    const Key U = s.loop[u];
                    for (const Key& other : {s.loop[(u + 3) % 4], s.loop[(u + 1) % 4]}) {
                        for (int sj : edges[edgeKey(U, other)])
                            if (sj != int(si) && cnt[sj] == 3) add.insert(U);
                        if (opt_.boundaryThreeTemplateRule && onPhysicalBoundaryEdge(U, other, d))
                            add.insert(U);
                    }
                }
            }
            if (add.empty()) break;
            for (const Key& k : add) marks.insert(k);
        }
        stats.fixupMarks += int64_t(marks.size() - baseMarks);

        // 4. Propagation (paper 3.6): a fully marked sheet face that carries a tag on one
        //    side leaves that sub-hex whole and marks its opposite face.
        if (opt_.propagation && d > 0) {
            KeySet add;
            for (const SheetFace& s : sheet) {
                if (count(s, nullptr) != 4) continue;
                for (int i = 0; i < s.nrefs; ++i) {
                    const SubHex& h = cells_[s.refs[i].cell].hexes[s.refs[i].hex];
                    if (!(h.tags >> s.refs[i].face & 1)) continue;
                    for (int k = 0; k < 4; ++k) add.insert(h.v[kFace[s.refs[i].face ^ 1][k]]);
                }
            }
            for (const Key& k : add)
                if (marks.insert(k).second) ++stats.propagatedMarks;
        }

        stats.markedNodes[d] = int64_t(marks.size());
        for (const Key& k : marks)
            if (onFrozenBoundary(k)) ++stats.retemplateViolations;

        // 5. Apply the templates, hex by hex; 3-templates record node merges.
        std::unordered_map<Key, Key, KeyHash> merge;
        std::vector<char> templated(cells_.size(), 0);
        for (int ci = 0; ci < int(cells_.size()); ++ci) {
            Cell& cell = cells_[ci];
            std::vector<SubHex> out;
            for (const SubHex& h : cell.hexes) {
                uint8_t mask = 0;
                for (int i = 0; i < 8; ++i)
                    if (marks.count(h.v[i])) mask |= uint8_t(1u << i);
                const TemplateCase& tc = templateCase(mask);
                if (tc.kind == CaseKind::Invalid)
                    throw InternalError("reference: no template for " + describeMask(mask) +
                                        " at level " + std::to_string(L_) + " pass " +
                                        std::to_string(d));
                if (tc.kind == CaseKind::Keep) {
                    out.push_back(h);
                    continue;
                }
                templated[ci] = 1;
                const uint8_t fresh =
                    (d < 2 && (tc.kind == CaseKind::One || tc.kind == CaseKind::Two))
                        ? tc.untaggedFaces
                        : 0;
                const uint8_t source = opt_.inheritTags ? uint8_t(h.tags | fresh) : fresh;
                for (const ChildSpec& cs : tc.children) {
                    SubHex c;
                    for (int i = 0; i < 8; ++i) c.v[i] = applyRecipe(cs.v[i], h.v);
                    for (int f = 0; f < 6; ++f)
                        if (cs.parentFace[f] >= 0 && (source >> cs.parentFace[f] & 1))
                            c.tags |= uint8_t(1u << f);
                    c.origin = cs.origin;
                    out.push_back(c);
                }
                if (tc.kind == CaseKind::Three) {
                    ++stats.threeTemplates;
                    for (const MergeSpec& m : tc.merge) {
                        const std::pair<Key, Key> moves[2] = {
                            {applyRecipe(m.edgeMid, h.v), applyRecipe(m.m0, h.v)},
                            {applyRecipe(m.faceCentre, h.v), applyRecipe(m.m1, h.v)}};
                        for (const auto& [from, to] : moves) {
                            auto [it, fresh2] = merge.emplace(from, to);
                            if (!fresh2 && it->second != to)
                                throw InternalError("reference: two 3-templates move one node");
                        }
                    }
                }
            }
            cell.hexes = std::move(out);
        }
        if (!merge.empty())
            for (Cell& cell : cells_)
                for (SubHex& h : cell.hexes) {
                    bool moved = false;
                    for (Key& k : h.v) {
                        auto it = merge.find(k);
                        if (it != merge.end()) {
                            k = it->second;
                            moved = true;
                        }
                    }
                    if (moved && h.origin != HexOrigin::ThreeKite && h.origin != HexOrigin::ThreeTop)
                        h.origin = HexOrigin::Merged;
                }

        // 6. Recently refined cells join the region (paper 3.5).
        int64_t nt = 0;
        for (size_t ci = 0; ci < cells_.size(); ++ci) {
            nt += templated[ci];
            if (templated[ci]) region[ci] = 1;
        }
        stats.templatedCells[d] = nt;
    }

    int L_;
    RefineOptions opt_;
    int64_t size_;
    std::array<int64_t, 3> nCells_, extent_;
    std::vector<Cell> cells_;
    std::unordered_map<Key, int, KeyHash> index_;
    std::vector<char> inR_;
};

int maxTarget(const std::vector<uint8_t>& targets) {
    int n = 0;
    for (uint8_t t : targets) n = std::max(n, int(t));
    return n;
}

}  // namespace

std::vector<std::vector<Key>> referenceRegions(const GridSpec& grid,
                                               const std::vector<uint8_t>& targets,
                                               int pad) {
    const int N = maxTarget(targets);
    std::vector<std::unordered_set<Key, KeyHash>> R(N);
    const int64_t nx = grid.dims[0], ny = grid.dims[1], nz = grid.dims[2];
    // T_L: level-L cells inside base cells whose target is deeper than L.
    for (int64_t k = 0; k < nz; ++k)
        for (int64_t j = 0; j < ny; ++j)
            for (int64_t i = 0; i < nx; ++i) {
                const int t = targets[size_t(i + nx * (j + ny * k))];
                for (int L = 0; L < t; ++L) {
                    const int64_t m = int64_t(1) << L;
                    for (int64_t c = 0; c < m; ++c)
                        for (int64_t b = 0; b < m; ++b)
                            for (int64_t a = 0; a < m; ++a)
                                R[L].insert({i * m + a, j * m + b, k * m + c});
                }
            }
    // R_L = T_L + parent(dilate26(R_{L+1}, pad)), from the finest level up.
    for (int L = N - 2; L >= 0; --L) {
        const int64_t fx = nx << (L + 1), fy = ny << (L + 1), fz = nz << (L + 1);
        std::unordered_set<Key, KeyHash> parents;
        for (const Key& c : R[L + 1])
            for (int64_t dz = -pad; dz <= pad; ++dz)
                for (int64_t dy = -pad; dy <= pad; ++dy)
                    for (int64_t dx = -pad; dx <= pad; ++dx) {
                        const Key n{c.x + dx, c.y + dy, c.z + dz};
                        if (n.x < 0 || n.y < 0 || n.z < 0 || n.x >= fx || n.y >= fy || n.z >= fz)
                            continue;
                        parents.insert({n.x >> 1, n.y >> 1, n.z >> 1});
                    }
        R[L].insert(parents.begin(), parents.end());
    }
    std::vector<std::vector<Key>> out(N);
    for (int L = 0; L < N; ++L) {
        out[L].assign(R[L].begin(), R[L].end());
        std::sort(out[L].begin(), out[L].end());
    }
    return out;
}

HexMesh refineReference(const GridSpec& grid, const std::vector<uint8_t>& targets,
                        const RefineOptions& options, RefineReport* report) {
    if (int64_t(targets.size()) != grid.cellCount())
        throw InputError("target levels: expected one value per base cell");
    const auto regions = referenceRegions(grid, targets, options.paddingFineLayers);
    const int N = int(regions.size());
    const int shift = unitShift(N);

    RefineReport local;
    RefineReport& rep = report ? *report : local;  // filled as levels complete
    rep = RefineReport{};
    std::vector<SubHex> finals;
    std::vector<uint8_t> finalLevel;
    std::vector<Key> cells;  // this level's cells
    for (int64_t k = 0; k < grid.dims[2]; ++k)
        for (int64_t j = 0; j < grid.dims[1]; ++j)
            for (int64_t i = 0; i < grid.dims[0]; ++i) cells.push_back({i, j, k});
    for (int L = 0; L <= N; ++L) {
        rep.levels.emplace_back();
        LevelStats& stats = rep.levels.back();
        LevelRun run(grid, L, shift, options);
        std::unordered_set<Key, KeyHash> inR;
        if (L < N) inR.insert(regions[L].begin(), regions[L].end());
        std::sort(cells.begin(), cells.end());
        for (const Key& c : cells) run.addCell(c, inR.count(c) != 0);
        if (L < N) run.run(stats);
        std::vector<Key> next;
        const size_t before = finals.size();
        run.collect(finals, finalLevel, next);
        stats.regionCells = L < N ? int64_t(regions[L].size()) : 0;
        stats.finalCells = int64_t(cells.size()) - stats.regionCells;
        (void)before;
        cells = std::move(next);
    }

    HexMesh mesh;
    mesh.grid = grid;
    mesh.unitShift = shift;
    std::vector<Key> keys;
    keys.reserve(finals.size() * 8);
    for (const SubHex& h : finals) keys.insert(keys.end(), h.v.begin(), h.v.end());
    std::sort(keys.begin(), keys.end());
    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
    mesh.nodes.assign(keys.begin(), keys.end());
    mesh.hexes.reserve(finals.size());
    for (size_t h = 0; h < finals.size(); ++h) {
        std::array<uint32_t, 8> conn;
        for (int i = 0; i < 8; ++i)
            conn[i] = uint32_t(std::lower_bound(keys.begin(), keys.end(), finals[h].v[i]) -
                               keys.begin());
        mesh.hexes.push_back(conn);
        mesh.level.push_back(finalLevel[h]);
        mesh.origin.push_back(finals[h].origin);
    }
    return mesh;
}

}  // namespace hexrefine
