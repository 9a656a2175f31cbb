#include "core/patterns.h"

#include <tbb/concurrent_vector.h>

#include <algorithm>
#include <string>

#include "core/errors.h"
#include "core/hex_topology.h"
#include "core/quality.h"

namespace hexrefine {

namespace {

constexpr int kShards = 64;
constexpr int64_t F = kCellUnits;

uint64_t mix(uint64_t h, uint64_t v) {
    h ^= v + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
    return h * 0xBF58476D1CE4E5B9ull;
}

uint64_t contentHash(const Pattern& p) {
    uint64_t h = 0xCBF29CE484222325ull;
    for (const Key& k : p.nodes) h = mix(mix(mix(h, uint64_t(k.x)), uint64_t(k.y)), uint64_t(k.z));
    for (size_t i = 0; i < p.hexes.size(); ++i) {
        for (uint16_t n : p.hexes[i]) h = mix(h, n);
        h = mix(h, p.tags[i] | (uint64_t(p.origin[i]) << 8));
        for (uint8_t c : p.neighbour[i]) h = mix(h, c);
    }
    return h;
}

bool sameContent(const Pattern& a, const Pattern& b) {
    return a.nodes == b.nodes && a.hexes == b.hexes && a.tags == b.tags && a.origin == b.origin &&
           a.neighbour == b.neighbour;
}

}  // namespace

uint64_t transitionHash(const TransitionInput& in) {
    uint64_t h = mix(mix(mix(0x84222325CBF29CE4ull, in.pattern), in.pass), uint64_t(in.side + 2));
    for (int i = 0; i < in.nMerges; ++i) h = mix(h, in.merges[i].face * 2u + in.merges[i].uHigh);
    for (uint64_t w : in.marks.words()) h = mix(h, w);
    return h;
}

bool sameTransition(const TransitionInput& a, const TransitionInput& b) {
    if (a.pattern != b.pattern || a.pass != b.pass || a.side != b.side || a.nMerges != b.nMerges)
        return false;
    for (int i = 0; i < a.nMerges; ++i)
        if (!(a.merges[i] == b.merges[i])) return false;
    return a.marks == b.marks;
}

namespace {

bool onBoxBoundaryOrOutside(const Key& k) {
    for (int a = 0; a < 3; ++a)
        if (k[a] <= 0 || k[a] >= F) return true;
    return false;
}

void derive(Pattern& p) {
    const size_t nn = p.nodes.size();
    for (const Key& k : p.nodes)
        for (int a = 0; a < 3; ++a) p.reachesOut = p.reachesOut || k[a] < 0 || k[a] > F;
    p.sj.resize(p.hexes.size());
    for (size_t h = 0; h < p.hexes.size(); ++h) {
        HexPoints pts;
        for (int i = 0; i < 8; ++i) {
            const Key& k = p.nodes[p.hexes[h][i]];
            pts[i] = {double(k.x) / double(F), double(k.y) / double(F), double(k.z) / double(F)};
        }
        p.sj[h] = float(scaledJacobian(pts));
    }
    for (int d = 0; d < 3; ++d)
        for (int s = 0; s < 2; ++s) {
            const int side = s ? 1 : -1;
            PatternNodeBits sheet(nn), prop(nn);
            for (size_t h = 0; h < p.hexes.size(); ++h)
                for (int f = 0; f < 6; ++f) {
                    if (offsetComponent(p.neighbour[h][f], d) != side) continue;
                    for (int k = 0; k < 4; ++k) sheet.set(p.hexes[h][kFace[f][k]]);
                    if (p.tags[h] >> f & 1)
                        for (int k = 0; k < 4; ++k) prop.set(p.hexes[h][kFace[f ^ 1][k]]);
                }
            std::vector<Key> onBoundary;
            for (size_t n = 0; n < nn; ++n)
                if (prop.test(n) && onBoxBoundaryOrOutside(p.nodes[n])) onBoundary.push_back(p.nodes[n]);
            p.sheet[2 * d + s] = std::move(sheet);
            p.propagated[2 * d + s] = std::move(prop);
            p.propagatedOnBoundary[2 * d + s] = std::move(onBoundary);
        }
    for (int flags = 0; flags < 8; ++flags) {
        std::vector<uint16_t> claimed;
        std::vector<int32_t> index(nn, -1);
        for (size_t n = 0; n < nn; ++n) {
            bool in = true;
            for (int a = 0; a < 3; ++a) {
                const int64_t v = p.nodes[n][a];
                const bool closedTop = flags >> a & 1;
                in = in && v >= 0 && (v < F || (closedTop && v == F));
            }
            if (in) {
                index[n] = int32_t(claimed.size());
                claimed.push_back(uint16_t(n));
            }
        }
        p.claimed[flags] = std::move(claimed);
        p.claimedIndex[flags] = std::move(index);
    }
    p.byKey.clear();
    for (size_t n = 0; n < nn; ++n) p.byKey.push_back({p.nodes[n], uint16_t(n)});
    std::sort(p.byKey.begin(), p.byKey.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
}

Pattern makeCube(HexOrigin origin) {
    Pattern p;
    for (int i = 0; i < 8; ++i) p.nodes.push_back({kCorner[i][0] * F, kCorner[i][1] * F, kCorner[i][2] * F});
    p.hexes.push_back({0, 1, 2, 3, 4, 5, 6, 7});
    p.tags.push_back(0);
    p.origin.push_back(origin);
    std::array<uint8_t, 6> nb;
    for (int f = 0; f < 6; ++f) {
        int o[3] = {0, 0, 0};
        o[f >> 1] = (f & 1) ? 1 : -1;
        nb[f] = offsetCode(o[0], o[1], o[2]);
    }
    p.neighbour.push_back(nb);
    p.isCube = true;
    derive(p);
    return p;
}

}  // namespace

int Pattern::findNode(const Key& k) const {
    auto it = std::lower_bound(byKey.begin(), byKey.end(), k,
                               [](const std::pair<Key, uint16_t>& e, const Key& x) { return e.first < x; });
    if (it == byKey.end() || it->first != k) return -1;
    return it->second;
}

struct PatternTable::Impl {
    tbb::concurrent_vector<std::unique_ptr<Pattern>> patterns;
    struct InternShard {
        std::mutex m;
        std::unordered_map<uint64_t, std::vector<uint32_t>> map;
    };
    struct CacheShard {
        std::mutex m;
        std::unordered_map<uint64_t, std::vector<std::pair<TransitionInput, uint32_t>>> map;
    };
    InternShard intern[kShards];
    CacheShard cache[kShards];
};

PatternTable::PatternTable(const RefineOptions& options) : opt_(options), impl_(new Impl) {
    cubeBase_ = intern(makeCube(HexOrigin::Base));
    cubeUniform_ = intern(makeCube(HexOrigin::Uniform));
}

PatternTable::~PatternTable() = default;

const Pattern& PatternTable::operator[](uint32_t id) const { return *impl_->patterns[id]; }
size_t PatternTable::size() const { return impl_->patterns.size(); }

uint32_t PatternTable::intern(Pattern&& p) {
    const uint64_t h = contentHash(p);
    auto& shard = impl_->intern[h % kShards];
    std::lock_guard<std::mutex> lock(shard.m);
    auto& bucket = shard.map[h];
    for (uint32_t id : bucket)
        if (sameContent(*impl_->patterns[id], p)) return id;
    if (p.sj.empty()) derive(p);
    auto it = impl_->patterns.push_back(std::make_unique<Pattern>(std::move(p)));
    const uint32_t id = uint32_t(it - impl_->patterns.begin());
    bucket.push_back(id);
    return id;
}

uint32_t PatternTable::apply(const TransitionInput& in) {
    const uint64_t h = transitionHash(in);
    auto& shard = impl_->cache[h % kShards];
    {
        std::lock_guard<std::mutex> lock(shard.m);
        auto it = shard.map.find(h);
        if (it != shard.map.end())
            for (const auto& [k, v] : it->second)
                if (sameTransition(k, in)) {
                    ++hits_;
                    return v;
                }
    }
    ++misses_;
    Pattern next = compute((*this)[in.pattern], in);
    const uint32_t id = intern(std::move(next));
    std::lock_guard<std::mutex> lock(shard.m);
    shard.map[h].push_back({in, id});
    return id;
}

uint32_t LocalTransitions::apply(const TransitionInput& in) {
    const uint64_t h = transitionHash(in);
    auto& bucket = map_[h];
    for (const auto& [k, v] : bucket)
        if (sameTransition(k, in)) return v;
    const uint32_t id = table_.apply(in);
    bucket.push_back({in, id});
    return id;
}

Pattern PatternTable::compute(const Pattern& p, const TransitionInput& in) const {
    Pattern out;
    out.nodes = p.nodes;
    std::unordered_map<Key, uint16_t, KeyHash> index;
    index.reserve(p.nodes.size() * 2);
    for (size_t n = 0; n < p.nodes.size(); ++n) index.emplace(p.nodes[n], uint16_t(n));
    auto node = [&](const Key& k) -> uint16_t {
        auto [it, fresh] = index.emplace(k, uint16_t(out.nodes.size()));
        if (fresh) {
            if (out.nodes.size() >= 65535) throw InternalError("pattern: too many nodes in one cell");
            out.nodes.push_back(k);
        }
        return it->second;
    };
    const int d = in.pass;
    for (size_t h = 0; h < p.hexes.size(); ++h) {
        const auto& hv = p.hexes[h];
        uint8_t mask = 0;
        for (int i = 0; i < 8; ++i)
            if (in.marks.test(hv[i])) mask |= uint8_t(1u << i);
        const TemplateCase& tc = templateCase(mask);
        if (tc.kind == CaseKind::Invalid)
            throw InternalError("no template for " + describeMask(mask) + " in pass " + std::to_string(d));
        if (tc.kind == CaseKind::Keep) {
            out.hexes.push_back(hv);
            out.tags.push_back(p.tags[h]);
            out.origin.push_back(p.origin[h]);
            out.neighbour.push_back(p.neighbour[h]);
            continue;
        }
        std::array<Key, 8> corners;
        for (int i = 0; i < 8; ++i) corners[i] = p.nodes[hv[i]];
        const uint8_t fresh = (d < 2 && (tc.kind == CaseKind::One || tc.kind == CaseKind::Two))
                                  ? tc.untaggedFaces
                                  : 0;
        const uint8_t source = opt_.inheritTags ? uint8_t(p.tags[h] | fresh) : fresh;
        for (const ChildSpec& cs : tc.children) {
            std::array<uint16_t, 8> c;
            for (int i = 0; i < 8; ++i) c[i] = node(applyRecipe(cs.v[i], corners));
            uint8_t tags = 0;
            std::array<uint8_t, 6> nb;
            for (int f = 0; f < 6; ++f) {
                const int pf = cs.parentFace[f];
                nb[f] = pf >= 0 ? p.neighbour[h][pf] : kInteriorFace;
                if (pf >= 0 && (source >> pf & 1)) tags |= uint8_t(1u << f);
            }
            out.hexes.push_back(c);
            out.tags.push_back(tags);
            out.origin.push_back(cs.origin);
            out.neighbour.push_back(nb);
        }
    }

    // Merges asked by 3-templates in the plane next to this cell: move the midpoint of
    // the shared plane edge to M0 and the shared face's centre to M1; the face of the
    // wedge (through U, M0, M1) now borders the 3-template's other neighbour.
    const int64_t pd = in.side > 0 ? F : 0;
    for (int mi = 0; mi < in.nMerges; ++mi) {
        const MergeDesc& md = in.merges[mi];
        const int a = md.face >> 1, sigma = (md.face & 1) ? 1 : -1;
        const int b = 3 - d - a;
        const int64_t a0 = sigma > 0 ? F : 0, ub = md.uHigh ? F : 0;
        Key U, m1, cx, M0, M1;
        U[a] = a0, U[b] = ub, U[d] = pd;
        m1[a] = a0, m1[b] = F / 2, m1[d] = pd;
        cx[a] = a0, cx[b] = F / 2, cx[d] = F / 2;
        M0[a] = a0 + sigma * F / 4, M0[b] = md.uHigh ? 3 * F / 4 : F / 4, M0[d] = pd;
        M1 = M0;
        M1[d] = F / 2;
        auto i1 = index.find(m1), i2 = index.find(cx), iu = index.find(U);
        if (i1 == index.end() || i2 == index.end() || iu == index.end() || index.count(M0) || index.count(M1))
            throw InternalError("3-template merge: the neighbour's template does not fit");
        const uint16_t n1 = i1->second, n2 = i2->second, nu = iu->second;
        out.nodes[n1] = M0;
        out.nodes[n2] = M1;
        index.erase(m1);
        index.erase(cx);
        index.emplace(M0, n1);
        index.emplace(M1, n2);
        int o[3] = {0, 0, 0};
        o[a] = sigma;
        const uint8_t toward = offsetCode(o[0], o[1], o[2]);
        o[b] = md.uHigh ? 1 : -1;
        const uint8_t beyond = offsetCode(o[0], o[1], o[2]);
        for (size_t h = 0; h < out.hexes.size(); ++h) {
            const auto& hv = out.hexes[h];
            bool touches = false;
            for (uint16_t n : hv) touches = touches || n == n1 || n == n2;
            if (!touches) continue;
            if (out.origin[h] != HexOrigin::ThreeKite && out.origin[h] != HexOrigin::ThreeTop)
                out.origin[h] = HexOrigin::Merged;
            for (int f = 0; f < 6; ++f) {
                if (out.neighbour[h][f] != toward) continue;
                bool hasU = false, has1 = false, has2 = false;
                for (int k = 0; k < 4; ++k) {
                    const uint16_t n = hv[kFace[f][k]];
                    hasU = hasU || n == nu;
                    has1 = has1 || n == n1;
                    has2 = has2 || n == n2;
                }
                if (hasU && has1 && has2) out.neighbour[h][f] = beyond;
            }
        }
    }

    // Drop nodes no hex uses any more (U of a 3-template), keeping the order.
    std::vector<int32_t> remap(out.nodes.size(), -1);
    for (const auto& hv : out.hexes)
        for (uint16_t n : hv) remap[n] = 0;
    std::vector<Key> kept;
    for (size_t n = 0; n < out.nodes.size(); ++n)
        if (remap[n] == 0) {
            remap[n] = int32_t(kept.size());
            kept.push_back(out.nodes[n]);
        }
    for (auto& hv : out.hexes)
        for (uint16_t& n : hv) n = uint16_t(remap[n]);
    out.nodes = std::move(kept);
    return out;
}

}  // namespace hexrefine
