#include "io/vdb_check.h"

#include <blosc.h>
#include <openvdb/io/DelayedLoadMetadata.h>
#include <openvdb/openvdb.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <map>
#include <set>

#include "core/errors.h"

namespace hexrefine::io {

namespace {

// What OpenVDB 10 reads (openvdb/version.h, io/Compression.h).
constexpr int64_t kMagic = 0x56444220;
constexpr uint32_t kOldestFormat = 222;  // per-node compression bytes; OpenVDB 3.0
constexpr uint32_t kZip = 0x1, kActiveMask = 0x2, kBlosc = 0x4;
constexpr char kSuffix = '\x1e';         // GridDescriptor's unique-name separator
// Tree nodes of a 5-4-3 tree: root children span 4096 voxels, lower nodes 128, leaves 8.
constexpr int kRootChildDim = 4096;
// Index coordinates beyond this would overflow OpenVDB's int32 arithmetic (fill loops
// step past a node's end); no real grid comes near it.
constexpr int32_t kCoordLimit = 1 << 30;
// Every leaf has its value mask in the topology, after the grid's metadata.
constexpr int64_t kLeafTopologyBytes = 64;

enum class Kind { CutOff, CutOrCorrupt, Corrupt };

// A problem found, in words that follow "FILE is cut off: " and the like.
struct Bad {
    Kind kind;
    std::string what;
};

using Coord3 = std::array<int32_t, 3>;

std::string num(int64_t v) { return std::to_string(v); }

std::string coordStr(const Coord3& c) { return "(" + num(c[0]) + "," + num(c[1]) + "," + num(c[2]) + ")"; }

// A corrupt file's names can hold any bytes; messages show them readable and short.
std::string printable(const std::string& s) {
    std::string o;
    for (size_t i = 0; i < s.size() && i < 80; ++i) {
        const unsigned char c = static_cast<unsigned char>(s[i]);
        o += (c < 32 || c > 126) ? '?' : char(c);
    }
    return s.size() > 80 ? o + "..." : o;
}

// Reads little-endian values in [pos, end). Running out is a problem: in the header,
// or anywhere in a file without grid offsets, `end` is the file's end (the file is cut
// off); inside a grid whose descriptor says where it ends, it is that end (corrupt).
class Cursor {
public:
    Cursor(const uint8_t* data, int64_t pos, int64_t end, bool fileEnd)
        : data_(data), pos_(pos), end_(end), fileEnd_(fileEnd) {}
    int64_t pos() const { return pos_; }
    int64_t end() const { return end_; }
    int64_t left() const { return end_ - pos_; }
    bool fileEnd() const { return fileEnd_; }

    // `what` names the part read: a string, or a callable that makes one (only when
    // there is a problem, so walking a tree's leaves builds no strings).
    template <typename What>
    const uint8_t* take(int64_t n, const What& what) {
        if (n < 0 || n > left()) throw runOut(text(what));
        const uint8_t* p = data_ + pos_;
        pos_ += n;
        return p;
    }
    template <typename T, typename What>
    T get(const What& what) {
        T v;
        std::memcpy(&v, take(sizeof v, what), sizeof v);
        return v;
    }
    std::string string(const std::string& what) {
        const uint32_t n = get<uint32_t>(what);
        return std::string(reinterpret_cast<const char*>(take(int64_t(n), what)), n);
    }
    // `count` items of at least `each` bytes must fit in what is left, before any is read
    // (a count that cannot fit is refused at once, not after a long loop).
    void fits(uint64_t count, int64_t each, const std::string& what, const char* items) const {
        if (count <= uint64_t(left() / each)) return;
        throw Bad{fileEnd_ ? Kind::CutOrCorrupt : Kind::Corrupt,
                  what + " lists " + num(int64_t(count)) + " " + items + ", more than the " + num(left()) +
                      " bytes left" + (fileEnd_ ? " in the file" : " in its grid") + " can hold"};
    }
    static std::string text(const std::string& s) { return s; }
    static std::string text(const char* s) { return s; }
    template <typename F>
    static std::string text(const F& f) {
        return f();
    }
    Bad runOut(const std::string& what) const {
        if (fileEnd_) return Bad{Kind::CutOff, "it ends inside " + what};
        return Bad{Kind::Corrupt, what + " runs past its grid's end at byte " + num(end_)};
    }

private:
    const uint8_t* data_;
    int64_t pos_, end_;
    bool fileEnd_;
};

[[noreturn]] void refuse(const std::string& path, int64_t size, const Bad& b) {
    switch (b.kind) {
    case Kind::CutOff:
        throw InputError(path + " is cut off: " + b.what + ", but the file has " + num(size) +
                         " bytes; copy or write the file again");
    case Kind::CutOrCorrupt:
        throw InputError(path + " is cut off or corrupt: " + b.what + "; copy or write the file again");
    case Kind::Corrupt:
        break;
    }
    throw InputError(path + " is corrupt: " + b.what + "; copy or write the file again");
}

Bad corrupt(const std::string& what) { return Bad{Kind::Corrupt, what}; }

// --- blosc and zlib chunks ----------------------------------------------------------------

// A blosc chunk whose header matches its size: blosc then stays inside it (blosc 1.21
// checks every block offset against the header's compressed size).
bool bloscHeaderFits(const uint8_t* p, int64_t n, size_t& nbytes) {
    return n >= BLOSC_MIN_HEADER_LENGTH && blosc_cbuffer_validate(p, size_t(n), &nbytes) == 0;
}

// Decodes a chunk exactly as OpenVDB does; true when it gives `expect` bytes.
bool decodes(uint8_t codec, const uint8_t* p, int64_t n, int64_t expect, std::vector<uint8_t>& out) {
    out.resize(size_t(std::max<int64_t>(expect, 1)));
    if (codec == kBlosc) return blosc_decompress_ctx(p, out.data(), size_t(expect), 1) == expect;
    uLongf len = uLongf(expect);
    return uncompress(out.data(), &len, p, uLong(n)) == Z_OK && int64_t(len) == expect;
}

bool allBools(const uint8_t* p, int64_t n) {
    for (int64_t i = 0; i < n; ++i)
        if (p[i] > 1) return false;
    return true;
}

// A blosc-compressed array inside the leaf index, decoded the way OpenVDB's
// compression::bloscDecompress accepts it (arrays under 128 bytes may be padded to 128).
std::vector<uint8_t> bloscArray(const uint8_t* p, int64_t n, int64_t expect, const std::string& what) {
    size_t nbytes = 0;
    if (!bloscHeaderFits(p, n, nbytes) || nbytes == 0 ||
        !(int64_t(nbytes) == expect || (nbytes == 128 && expect <= 128)))
        throw corrupt(what + " holds a compressed array that does not fit its size");
    std::vector<uint8_t> out;
    if (!decodes(kBlosc, p, n, int64_t(nbytes), out)) throw corrupt(what + " holds a compressed array that does not decompress");
    out.resize(size_t(expect));
    return out;
}

// --- metadata ---------------------------------------------------------------------------------

// OpenVDB's DelayedLoadMetadata::readValue, checked: its count bounded by the leaves
// the `roomAfter` bytes after it can hold (it allocates by the count), arrays decoded.
VdbLeafIndex leafIndex(const uint8_t* p, uint32_t n, const std::string& what, int64_t roomAfter) {
    VdbLeafIndex out;
    out.used = true;
    if (n == 0) return out;  // empty: lists no leaf
    Cursor d(p, 0, int64_t(n), false);
    const std::string inside = what + " (an index of leaf buffers)";
    auto get32 = [&] {
        if (d.left() < 4) throw corrupt(inside + " is shorter than what it lists");
        return d.get<uint32_t>(inside);
    };
    out.count = get32();
    if (int64_t(out.count) > roomAfter / kLeafTopologyBytes)
        throw corrupt(inside + " lists " + num(out.count) + " leaves, more than the grid's bytes can hold");
    auto array = [&](int64_t elemSize) {
        const uint32_t bytes = get32();
        const int64_t raw = int64_t(out.count) * elemSize;
        if (bytes > d.left() || (bytes == 0 && raw > d.left())) throw corrupt(inside + " is shorter than what it lists");
        if (bytes > 0) return bloscArray(d.take(bytes, inside), bytes, raw, inside);
        const uint8_t* q = d.take(raw, inside);
        return std::vector<uint8_t>(q, q + raw);
    };
    const std::vector<uint8_t> masks = array(1);
    out.masks.assign(masks.begin(), masks.end());
    if (d.left() < 4) throw corrupt(inside + " is shorter than what it lists");
    uint32_t marker;
    std::memcpy(&marker, p + d.pos(), 4);
    if (marker == 0xFFFFFFFFu) return out;  // no sizes stored
    const std::vector<uint8_t> sizes = array(8);
    out.hasSizes = true;
    out.sizes.resize(out.count);
    if (!sizes.empty()) std::memcpy(out.sizes.data(), sizes.data(), sizes.size());
    return out;
}

// A MetaMap as MetaMap::readMeta reads it. Every item's byte count must be what its
// type reads (typed values read their own size whatever the count says), names must
// be non-empty and of one type, bools 0 or 1. `leafIndexOut`: where the grid's index of
// leaf buffers goes.
// savedAsHalfOut: the grid's is_saved_as_half_float, which OpenVDB's Grid reads its
// internal nodes' values by (its leaves go by the "_HalfFloat" type suffix instead).
void metaMap(Cursor& c, const std::string& what, VdbLeafIndex* leafIndexOut, bool* savedAsHalfOut = nullptr) {
    const uint32_t count = c.get<uint32_t>(what);
    c.fits(count, 12, what, "items");
    std::map<std::string, std::string> types;
    std::map<std::string, uint32_t> fixedSize;
    const std::string dlType = openvdb::io::DelayedLoadMetadata::staticTypeName();
    for (uint32_t i = 0; i < count; ++i) {
        const std::string name = c.string(what);
        const std::string type = c.string(what);
        const uint32_t n = c.get<uint32_t>(what);
        const uint8_t* p = c.take(int64_t(n), what);
        const std::string item = "item '" + printable(name) + "' of " + what;
        const bool registered = openvdb::Metadata::isRegisteredType(type);
        if (registered || type.compare(0, 2, "__") != 0) {  // the ones OpenVDB keeps
            if (name.empty()) throw corrupt(what + " has an item without a name");
            const auto [it, fresh] = types.emplace(name, type);
            if (!fresh && it->second != type) throw corrupt(what + " has two items named '" + printable(name) +
                                                            "' of different types");
        }
        if (!registered || type == "string") continue;
        if (type == dlType) {
            VdbLeafIndex li = leafIndex(p, n, item, c.left());
            if (leafIndexOut && name == "file_delayed_load") *leafIndexOut = std::move(li);
            continue;
        }
        auto size = fixedSize.find(type);
        if (size == fixedSize.end()) size = fixedSize.emplace(type, openvdb::Metadata::createMetadata(type)->size()).first;
        if (n != size->second)
            throw corrupt(item + " is of type " + printable(type) + " but holds " + num(n) + " bytes, not " +
                          num(size->second));
        if (type == "bool" && p[0] > 1) throw corrupt(item + " is a bool of value " + num(p[0]));
        if (savedAsHalfOut && type == "bool" && name == openvdb::GridBase::META_SAVE_HALF_FLOAT)
            *savedAsHalfOut = p[0] == 1;
    }
}

// --- transforms -------------------------------------------------------------------------------

bool near(double a, double b) { return std::abs(a - b) <= 1e-9 * std::abs(b); }

std::vector<double> doubles(Cursor& c, int n, const std::string& what) {
    std::vector<double> v(static_cast<size_t>(n));
    std::memcpy(v.data(), c.take(8 * n, what), size_t(8 * n));
    for (double x : v)
        if (!std::isfinite(x)) throw corrupt(what + " holds a NaN or infinite number");
    return v;
}

// ScaleMap::read takes its cached voxel size and inverses as stored: they must be what
// its constructor computes from the scale.
std::array<double, 3> scaleValues(Cursor& c, bool uniform, const std::string& what) {
    const std::vector<double> v = doubles(c, 15, what);  // scale, voxel size, 1/s, 1/s^2, 1/(2s)
    std::array<double, 3> s{v[0], v[1], v[2]};
    for (int a = 0; a < 3; ++a) {
        const double inv = 1.0 / s[size_t(a)];
        if (s[size_t(a)] == 0 || !near(v[size_t(3 + a)], std::abs(s[size_t(a)])) || !near(v[size_t(6 + a)], inv) ||
            !near(v[size_t(9 + a)], inv * inv) || !near(v[size_t(12 + a)], inv / 2) || (uniform && !near(s[size_t(a)], s[0])))
            throw corrupt(what + " is inconsistent (its scale, voxel size and inverse scale disagree)");
    }
    return s;
}

bool linearMap(const std::string& type) {
    return type == "AffineMap" || type == "UnitaryMap" || type == "ScaleMap" || type == "UniformScaleMap" ||
           type == "TranslationMap" || type == "ScaleTranslateMap" || type == "UniformScaleTranslateMap";
}

// One map as its read() reads it. Reading an affine map computes its inverse (OpenVDB
// throws on a nearly singular one, |det| < 3e-15), and so does a frustum's second map.
void map(Cursor& c, const std::string& type, const std::string& what, bool second) {
    constexpr double kSingular = 3e-15;  // AffineMap::updateAcceleration, ScaleMap's constructor
    if (type == "AffineMap" || type == "UnitaryMap") {
        const std::vector<double> m = doubles(c, 16, what);  // row-major, translation in the last row
        if (m[3] != 0 || m[7] != 0 || m[11] != 0 || m[15] != 1) throw corrupt(what + " is not an affine matrix");
        const double det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                           m[2] * (m[4] * m[9] - m[5] * m[8]);
        if (!(std::abs(det) >= kSingular)) throw corrupt(what + " is singular (determinant " + std::to_string(det) + ")");
    } else if (type == "ScaleMap" || type == "UniformScaleMap" || type == "ScaleTranslateMap" ||
               type == "UniformScaleTranslateMap") {
        if (type.find("Translate") != std::string::npos) doubles(c, 3, what);
        const std::array<double, 3> s = scaleValues(c, type.compare(0, 7, "Uniform") == 0, what);
        if (second && !(std::abs(s[0] * s[1] * s[2]) >= kSingular)) throw corrupt(what + " is singular");
    } else if (type == "TranslationMap") {
        doubles(c, 3, what);
    } else if (type == "NonlinearFrustumMap" && !second) {
        const std::vector<double> v = doubles(c, 8, what);  // index box min, max; taper; depth
        for (int a = 0; a < 3; ++a)
            if (!(std::abs(v[size_t(3 + a)] - v[size_t(a)]) > 1e-12)) throw corrupt(what + " has an empty frustum box");
        if (v[6] == 0 || v[7] == 0) throw corrupt(what + " has a frustum of taper or depth 0");
        const std::string inner = c.string(what);
        if (!linearMap(inner)) throw corrupt(what + " has a frustum whose second map is of type '" + printable(inner) + "'");
        map(c, inner, what, true);
    } else {
        throw corrupt(what + " is of unknown type '" + printable(type) + "'");
    }
}

void transform(Cursor& c, const std::string& what) {
    const std::string type = c.string(what);
    map(c, type, what, false);
}

// --- trees ------------------------------------------------------------------------------------

// How a tree type's values are stored.
struct ValueKind {
    int size;      // bytes of a value
    int halfSize;  // bytes of a value saved as half; 0 if never (not floating point)
    bool boolean;  // stored as one byte, 0 or 1
    bool mask;     // a mask tree: leaves hold no values but their mask
};

bool valueKind(const std::string& treeType, ValueKind& k) {
    static const std::pair<const char*, ValueKind> kinds[] = {
        {"Tree_float_5_4_3", {4, 2, false, false}},  {"Tree_double_5_4_3", {8, 2, false, false}},
        {"Tree_int32_5_4_3", {4, 0, false, false}},  {"Tree_int64_5_4_3", {8, 0, false, false}},
        {"Tree_vec3s_5_4_3", {12, 6, false, false}}, {"Tree_vec3d_5_4_3", {24, 6, false, false}},
        {"Tree_vec3i_5_4_3", {12, 0, false, false}}, {"Tree_bool_5_4_3", {1, 0, true, false}},
        {"Tree_mask_5_4_3", {1, 0, true, true}},
    };
    for (const auto& [name, kind] : kinds)
        if (treeType == name) {
            k = kind;
            return true;
        }
    return false;
}

int popcount(const uint8_t* mask, int bytes) {
    int n = 0;
    for (int i = 0; i < bytes; i += 8) {
        uint64_t w;
        std::memcpy(&w, mask + i, 8);
        n += __builtin_popcountll(w);
    }
    return n;
}

bool bitOn(const uint8_t* mask, int i) { return (mask[i >> 3] >> (i & 7)) & 1; }

// A node of the tree, named only when there is a problem with it.
struct NodeRef {
    int log2;  // 3 leaf, 4 lower internal node, 5 upper internal node
    Coord3 origin;
};

// A compressed chunk to decode once the walk is done.
struct Chunk {
    int64_t pos, bytes, expect;
    uint8_t codec;  // kBlosc or kZip
    bool bools;     // the values are bools: every decoded byte 0 or 1
    NodeRef node;
};

// Walks one grid's tree as Tree::readTopology and readBuffers (delayed or not) read it.
class TreeWalk {
public:
    TreeWalk(const uint8_t* data, const VdbGridEntry& grid, const ValueKind& kind, const std::string& gridName)
        : data_(data), grid_(grid), kind_(kind), what_("the tree of " + gridName),
          index_("the index of leaf buffers of " + gridName), half_(grid.half && kind.halfSize > 0) {}

    void topology(Cursor& c) {
        const int32_t buffers = c.get<int32_t>(what_);
        if (buffers != 1) throw corrupt(what_ + " says its leaves hold " + num(buffers) + " buffers, not 1");
        value(c, [&] { return "the background of " + what_; });
        const uint32_t tiles = c.get<uint32_t>(what_), children = c.get<uint32_t>(what_);
        c.fits(tiles, 12 + kind_.size + 1, what_, "root tiles");
        c.fits(children, 12 + 2 * 4096 + 1, what_, "root children");
        c.fits(uint64_t(tiles) + children, 12 + kind_.size + 1, what_, "root tiles and children");
        std::vector<Coord3> tileKeys;
        tileKeys.reserve(tiles);
        auto tile = [&] { return "a root tile of " + what_; };
        for (uint32_t i = 0; i < tiles; ++i) {
            tileKeys.push_back(rootKey(c));
            value(c, tile);
            if (c.get<uint8_t>(tile) > 1) throw corrupt(tile() + " has an active flag that is not 0 or 1");
        }
        std::sort(tileKeys.begin(), tileKeys.end());
        if (std::adjacent_find(tileKeys.begin(), tileKeys.end()) != tileKeys.end())
            throw corrupt(what_ + " lists a root tile twice");
        Coord3 previous{};
        for (uint32_t i = 0; i < children; ++i) {
            const Coord3 key = rootKey(c);
            // Buffers are read in the root's key order: children must be listed in it.
            if (i > 0 && !(previous < key)) throw corrupt(what_ + " lists its root children out of order");
            if (std::binary_search(tileKeys.begin(), tileKeys.end(), key))
                throw corrupt(what_ + " has a root tile and a child both at " + coordStr(key));
            previous = key;
            internal(c, {5, key});
        }
    }

    void buffers(Cursor& c, const std::function<void(int64_t)>& doneBefore) {
        const VdbLeafIndex& index = grid_.leafIndex;
        if (index.used && !kind_.boolean && index.count != leaves_.size())
            throw corrupt(index_ + " lists " + num(index.count) + " leaves, but its tree has " +
                          num(int64_t(leaves_.size())));
        for (size_t i = 0; i < leaves_.size(); ++i) {
            const Leaf& leaf = leaves_[i];
            const NodeRef node{3, leaf.origin};
            auto where = [&] { return describe(node); };
            const uint8_t* mask = c.take(64, where);
            if (std::memcmp(mask, data_ + leaf.maskPos, 64) != 0)
                throw corrupt(where() + " has another mask in its buffers than in its topology");
            if (kind_.boolean) {
                // Bool and mask leaves store their origin, which OpenVDB takes as it is.
                Coord3 origin;
                std::memcpy(origin.data(), c.take(12, where), 12);
                if (origin != leaf.origin) throw corrupt(where() + " says it is at " + coordStr(origin));
                if (!kind_.mask) c.take(64, where);  // its values, a bit each
                continue;
            }
            values(c, 512, popcount(mask, 64), 64, node, int64_t(i));
            if (doneBefore && (i & 1023) == 1023) doneBefore(c.pos());
        }
    }

    std::vector<Coord3> leafOrigins() const {
        std::vector<Coord3> out;
        out.reserve(leaves_.size());
        for (const Leaf& l : leaves_) out.push_back(l.origin);
        return out;
    }

    // Decodes every compressed chunk in parallel; reports the first bad one in file order.
    void decodeAll(const VdbTreeCheck& check) const {
        std::atomic<size_t> firstBad{chunks_.size()};
        auto skipped = [&](const NodeRef& n) {  // a leaf outside the box a clipped read reads
            if (!check.within || n.log2 != 3) return false;
            for (size_t a = 0; a < 3; ++a)
                if (int64_t(n.origin[a]) + 7 < check.lo[a] || n.origin[a] > check.hi[a]) return true;
            return false;
        };
        tbb::parallel_for(tbb::blocked_range<size_t>(0, chunks_.size(), 64), [&](const tbb::blocked_range<size_t>& r) {
            std::vector<uint8_t> out;
            for (size_t i = r.begin(); i < r.end() && i < firstBad.load(); ++i) {
                const Chunk& ch = chunks_[i];
                if (skipped(ch.node)) continue;
                if (decodes(ch.codec, data_ + ch.pos, ch.bytes, ch.expect, out) &&
                    (!ch.bools || allBools(out.data(), ch.expect)))
                    continue;
                size_t seen = firstBad.load();
                while (i < seen && !firstBad.compare_exchange_weak(seen, i)) {
                }
            }
        });
        if (firstBad.load() == chunks_.size()) return;
        const Chunk& ch = chunks_[firstBad.load()];
        throw corrupt("the compressed values of " + describe(ch.node) + " do not decompress to the " + num(ch.expect) +
                      (ch.bools ? " bytes of bools" : " bytes") + " they should (at byte " + num(ch.pos) + ")");
    }

private:
    struct Leaf {
        int64_t maskPos;  // its value mask in the topology
        Coord3 origin;
    };

    std::string describe(const NodeRef& n) const {
        const char* kind = n.log2 == 3 ? "the leaf" : n.log2 == 4 ? "the lower internal node" : "the upper internal node";
        return kind + std::string(" at ") + coordStr(n.origin) + " of " + what_;
    }

    Coord3 rootKey(Cursor& c) const {
        Coord3 key;
        std::memcpy(key.data(), c.take(12, what_), 12);
        for (int32_t k : key) {
            if (k % kRootChildDim != 0)
                throw corrupt(what_ + " has a root entry at " + coordStr(key) + ", off the 4096-voxel lattice");
            if (k < -kCoordLimit || k > kCoordLimit - kRootChildDim)
                throw corrupt(what_ + " has a root entry at " + coordStr(key) +
                              ", far outside any real grid (hexrefine reads index coordinates within +-2^30)");
        }
        return key;
    }

    // A value stored in full (background, root tiles, inactive values).
    template <typename What>
    void value(Cursor& c, const What& where) const {
        const uint8_t* p = c.take(kind_.size, where);
        if (kind_.boolean && p[0] > 1) throw corrupt(Cursor::text(where) + " is a bool of value " + num(p[0]));
    }

    // An internal node, then its children (the nodes below, or the leaves' value masks).
    void internal(Cursor& c, const NodeRef& node) {
        const int log2 = node.log2, size = 1 << (3 * log2), maskBytes = size / 8;
        auto where = [&] { return describe(node); };
        const uint8_t* childMask = c.take(maskBytes, where);
        const uint8_t* valueMask = c.take(maskBytes, where);
        for (int i = 0; i < maskBytes; ++i)
            if (childMask[i] & valueMask[i]) throw corrupt(where() + " marks a child as an active tile");
        values(c, size, popcount(valueMask, maskBytes), maskBytes, node, -1);
        const int childDim = log2 == 5 ? 128 : 8, n = (1 << log2) - 1;
        for (int i = 0; i < size; ++i) {
            if (!bitOn(childMask, i)) continue;
            const Coord3 o = node.origin;
            const Coord3 child{o[0] + ((i >> (2 * log2)) & n) * childDim, o[1] + ((i >> log2) & n) * childDim,
                               o[2] + (i & n) * childDim};
            if (log2 == 5) {
                internal(c, {4, child});
            } else {
                leaves_.push_back({c.pos(), child});
                c.take(64, [&] { return describe({3, child}); });  // its value mask (a mask leaf's values)
            }
        }
    }

    // io::readCompressedValues: a compression byte, the inactive values it names, a
    // selection mask, then the values (all, or the active ones), raw or as a chunk.
    // `leaf`: the leaf's number, for the index of leaf buffers; -1 for internal nodes.
    void values(Cursor& c, int64_t all, int64_t active, int maskBytes, const NodeRef& node, int64_t leaf) {
        auto where = [&] { return describe(node); };
        const uint32_t compression = grid_.compression;
        const bool maskCompressed = compression & kActiveMask;
        const int8_t m = c.get<int8_t>(where);
        // Without mask compression a delayed read skips this byte only: it must not
        // announce inactive values or a selection mask.
        if (maskCompressed ? (m < 0 || m > 6) : !(m == 0 || m == 1 || m == 6))
            throw corrupt(where() + " has an unknown compression byte " + num(m));
        const VdbLeafIndex& index = grid_.leafIndex;
        const bool indexed = leaf >= 0 && index.used;
        if (indexed && maskCompressed && index.masks[size_t(leaf)] != m)
            throw corrupt(index_ + " disagrees with " + where());
        auto inactive = [&] { return "an inactive value of " + where(); };
        if (m == 2 || m == 4 || m == 5) value(c, inactive);
        if (m == 5) value(c, inactive);
        if (m == 3 || m == 4 || m == 5) c.take(maskBytes, where);  // selects between the inactive values
        const int64_t count = maskCompressed && m != 6 ? active : all;
        if (half_ && count < 1) return;  // HalfReader reads nothing then
        const int64_t expect = count * (half_ ? kind_.halfSize : kind_.size);
        const int64_t start = c.pos();
        if (compression & (kBlosc | kZip)) {
            const uint8_t codec = (compression & kBlosc) ? kBlosc : kZip;
            const int64_t n = c.get<int64_t>(where);
            if (n <= 0) {
                // Stored raw: OpenVDB reads -n bytes into a buffer of `expect`.
                if (n != -expect)
                    throw corrupt(where() + " holds " + std::to_string(uint64_t(0) - uint64_t(n)) + " raw bytes where " +
                                  num(expect) + " belong");
                rawValues(c.take(expect, where), expect, where);
            } else {
                const uint8_t* p = c.take(n, where);
                size_t nbytes = 0;
                if (codec == kBlosc && (!bloscHeaderFits(p, n, nbytes) || int64_t(nbytes) != expect))
                    throw corrupt("the compressed values of " + where() + " do not match their size");
                chunks_.push_back({start + 8, n, expect, codec, kind_.boolean, node});
            }
            // A delayed read skips the chunk by the index's size.
            if (indexed && (!index.hasSizes || index.sizes[size_t(leaf)] != c.pos() - start))
                throw corrupt(index_ + " disagrees with the size of " + where());
        } else {
            rawValues(c.take(expect, where), expect, where);
        }
    }

    template <typename What>
    void rawValues(const uint8_t* p, int64_t n, const What& where) const {
        if (kind_.boolean && !allBools(p, n)) throw corrupt(where() + " holds a bool that is not 0 or 1");
    }

    const uint8_t* data_;
    const VdbGridEntry& grid_;
    ValueKind kind_;
    std::string what_, index_;
    bool half_;
    std::vector<Leaf> leaves_;
    std::vector<Chunk> chunks_;
};

std::string gridWhat(const VdbGridEntry& g) { return "grid '" + printable(g.name) + "'"; }

// The whole tree of a grid: topology from `c`, leaf buffers after it (at blockPos with
// grid offsets: OpenVDB does not seek there, so the topology must end exactly there).
void walkTree(const uint8_t* data, Cursor& c, const VdbGridEntry& g, bool offsets, const VdbTreeCheck& check) {
    ValueKind kind;
    if (!valueKind(g.treeType, kind))
        throw Bad{Kind::Corrupt, gridWhat(g) + " is of type " + printable(g.treeType) +
                                     ", which hexrefine cannot check in a file without grid offsets"};
    TreeWalk walk(data, g, kind, gridWhat(g));
    walk.topology(c);
    if (offsets && c.pos() != g.blockPos)
        throw corrupt("the topology of " + gridWhat(g) + " ends at byte " + num(c.pos()) +
                      ", not where its descriptor says its leaf data begins (" + num(g.blockPos) + ")");
    walk.buffers(c, check.doneBefore);
    if (offsets && c.pos() != g.endPos)
        throw corrupt("the leaf data of " + gridWhat(g) + " ends at byte " + num(c.pos()) +
                      ", not where its descriptor says the grid ends (" + num(g.endPos) + ")");
    if (check.beforeDecode) {
        VdbTreeCheck decode = check;
        check.beforeDecode(walk.leafOrigins(), decode);
        walk.decodeAll(decode);
    } else {
        walk.decodeAll(check);
    }
}

// Compression flags, metadata and transform: what readGridMetadata reads of a grid.
void gridHead(Cursor& c, VdbGridEntry& g, const VdbLayout& layout) {
    const std::string what = gridWhat(g);
    g.compression = c.get<uint32_t>("the header of " + what);
    if (g.compression & ~(kZip | kActiveMask | kBlosc))
        throw corrupt(what + " has unknown compression flags " + num(g.compression));
    bool savedAsHalf = false;
    metaMap(c, "the metadata of " + what, &g.leafIndex, &savedAsHalf);
    // OpenVDB writes both from one setting; read with different ones, a tree's internal
    // and leaf values would be read at different widths and the reads go astray (found
    // by fuzz_vdb_level_set: a 112 GB allocation).
    if (savedAsHalf != g.half)
        throw corrupt(what + (g.half ? " is of a half-float type, but its metadata does not say is_saved_as_half_float"
                                     : " says is_saved_as_half_float in its metadata, but its type is not a half-float type"));
    // OpenVDB drops the index of files older than 6.2 (it may be stale there).
    const bool recent = layout.libraryMajor > 6 || (layout.libraryMajor == 6 && layout.libraryMinor >= 2);
    g.leafIndex.used = g.leafIndex.used && recent;
    transform(c, "the transform of " + what);
    g.treePos = c.pos();
}

std::string stripSuffix(const std::string& n) { return n.substr(0, n.find(kSuffix)); }

// GridDescriptor::nameAsString and stringAsUniqueName.
std::string nameAsString(const std::string& unique) {
    const auto p = unique.find(kSuffix);
    return p == std::string::npos ? unique : unique.substr(0, p) + "[" + unique.substr(p + 1) + "]";
}

std::string stringAsUniqueName(const std::string& s) {
    std::string r = s;
    if (!r.empty() && r.back() == ']') {
        const auto p = r.find('[');
        if (p != std::string::npos) {
            r.pop_back();
            r.replace(p, 1, 1, kSuffix);
        }
    }
    return r;
}

bool validUuid(const uint8_t* p) {
    for (int i = 0; i < 36; ++i) {
        const bool dash = i == 8 || i == 13 || i == 18 || i == 23;
        if (dash ? p[i] != '-' : !std::isxdigit(p[i])) return false;
    }
    return true;
}

// The grids by name, for File::findDescriptor's lookup: grids of that name in file
// order, else of the name without its "[N]"; the first, unless an "[N]" picks one.
class GridIndex {
public:
    explicit GridIndex(const VdbLayout& layout) : layout_(layout) {
        for (size_t i = 0; i < layout.grids.size(); ++i) byName_[stripSuffix(layout.grids[i].uniqueName)].push_back(int(i));
    }
    int find(const std::string& name) const {
        const std::string unique = stringAsUniqueName(name);
        auto it = byName_.find(name);
        if (it == byName_.end()) it = byName_.find(stripSuffix(unique));
        if (it == byName_.end()) return -1;
        if (name == unique) return it->second.front();
        for (int i : it->second)
            if (layout_.grids[size_t(i)].uniqueName == unique || layout_.grids[size_t(i)].uniqueName == name) return i;
        return -1;
    }

private:
    const VdbLayout& layout_;
    std::map<std::string, std::vector<int>> byName_;
};

// Instances share their parent's tree: the parent must be there, with a tree of its own
// of the same type (Grid::setTree refuses another).
void checkInstances(const VdbLayout& layout) {
    const GridIndex index(layout);
    std::map<std::string, int> byUniqueName;  // a stream's grids are connected by unique name
    for (size_t i = 0; i < layout.grids.size(); ++i) byUniqueName[layout.grids[i].uniqueName] = int(i);
    for (const VdbGridEntry& g : layout.grids) {
        if (g.parent.empty()) continue;
        int p = -1;
        if (layout.offsets) {
            p = index.find(nameAsString(g.parent));
        } else {
            const auto it = byUniqueName.find(g.parent);
            if (it != byUniqueName.end()) p = it->second;
        }
        if (p < 0) throw corrupt(gridWhat(g) + " is an instance of '" + printable(nameAsString(g.parent)) + "', which the file does not hold");
        const VdbGridEntry& parent = layout.grids[size_t(p)];
        if (!parent.parent.empty() || parent.treeType != g.treeType)
            throw corrupt(gridWhat(g) + " is an instance of " + gridWhat(parent) + ", which has no tree of its type");
    }
}

VdbLayout layoutOf(const uint8_t* data, int64_t size) {
    VdbLayout layout;
    Cursor c(data, 8, size, true);
    layout.version = c.get<uint32_t>("its header");  // checked by the caller
    layout.libraryMajor = c.get<uint32_t>("its header");
    layout.libraryMinor = c.get<uint32_t>("its header");
    layout.offsets = c.get<uint8_t>("its header") != 0;
    if (!validUuid(c.take(36, "its header"))) throw Bad{Kind::CutOrCorrupt, "its header holds no valid UUID"};
    metaMap(c, "the file's metadata", nullptr);
    const int32_t count = c.get<int32_t>("its list of grids");
    if (count < 0) throw Bad{Kind::CutOrCorrupt, "it lists " + num(count) + " grids"};
    c.fits(uint64_t(count), 36, "the file", "grids");
    std::set<std::string> uniqueNames;
    for (int32_t i = 0; i < count; ++i) {
        VdbGridEntry g;
        const std::string which = "the description of grid " + num(i + 1) + " of " + num(count);
        g.uniqueName = c.string(which);
        g.name = nameAsString(g.uniqueName);
        g.treeType = c.string(which);
        static const std::string kHalf = "_HalfFloat";
        if (g.treeType.size() >= kHalf.size() && g.treeType.compare(g.treeType.size() - kHalf.size(), kHalf.size(), kHalf) == 0) {
            g.half = true;
            g.treeType.erase(g.treeType.size() - kHalf.size());
        }
        g.parent = c.string(which);
        if (!openvdb::GridBase::isRegistered(g.treeType))
            throw corrupt(gridWhat(g) + " is of type '" + printable(g.treeType) + "', which OpenVDB does not know");
        if (!uniqueNames.insert(g.uniqueName).second) throw corrupt("it holds two grids named '" + printable(g.name) + "'");
        g.gridPos = c.get<int64_t>(which);
        g.blockPos = c.get<int64_t>(which);
        g.endPos = c.get<int64_t>(which);
        if (!layout.offsets) {
            // Without offsets the grid follows its descriptor, and OpenVDB reads it all now.
            gridHead(c, g, layout);
            if (g.parent.empty()) walkTree(data, c, g, false, VdbTreeCheck{});
            g.treeChecked = true;
            layout.grids.push_back(std::move(g));
            continue;
        }
        const bool instance = !g.parent.empty();
        if (g.gridPos < c.pos() || g.endPos < g.gridPos ||
            (instance ? g.blockPos != 0 : (g.blockPos < g.gridPos || g.blockPos > g.endPos)))
            throw Bad{Kind::CutOrCorrupt, which + " gives offsets out of order (grid at " + num(g.gridPos) +
                                              ", leaf data at " + num(g.blockPos) + ", end at " + num(g.endPos) + ")"};
        if (g.endPos > size) throw Bad{Kind::CutOff, "its " + gridWhat(g) + " should end at byte " + num(g.endPos)};
        Cursor head(data, g.gridPos, instance ? g.endPos : g.blockPos, false);
        gridHead(head, g, layout);
        if (instance && head.pos() != g.endPos)
            throw corrupt(gridWhat(g) + " (an instance) ends at byte " + num(head.pos()) + ", not at " + num(g.endPos));
        c = Cursor(data, g.endPos, size, true);  // the next descriptor
        layout.grids.push_back(std::move(g));
    }
    checkInstances(layout);
    return layout;
}

}  // namespace

bool vdbTreeTypeChecked(const std::string& treeType) {
    ValueKind k;
    return valueKind(treeType, k);
}

VdbLayout checkVdbLayout(const std::string& path, const uint8_t* data, int64_t size) {
    openvdb::initialize();
    int64_t magic = 0;
    if (size >= 8) std::memcpy(&magic, data, 8);
    if (magic != kMagic)
        throw InputError(path + " is not a readable VDB file (it does not begin with OpenVDB's magic number); give a "
                         ".vdb file written by OpenVDB");
    if (size >= 12) {
        uint32_t v;
        std::memcpy(&v, data + 8, 4);
        if (v < kOldestFormat)
            throw InputError(path + " is in VDB format " + num(v) + ", older than the format " + num(kOldestFormat) +
                             " of OpenVDB 3 (2014) and later that hexrefine reads; save it again with a current OpenVDB");
        if (v > openvdb::OPENVDB_FILE_VERSION)
            throw InputError(path + " is in VDB format " + num(v) + ", newer than this OpenVDB reads (format " +
                             num(openvdb::OPENVDB_FILE_VERSION) + "); save it in an older format");
    }
    try {
        return layoutOf(data, size);
    } catch (const Bad& b) {
        refuse(path, size, b);
    }
}

int findVdbGrid(const VdbLayout& layout, const std::string& name) { return GridIndex(layout).find(name); }

void checkVdbTree(const std::string& path, const uint8_t* data, int64_t size, VdbLayout& layout, int index,
                  const VdbTreeCheck& check) {
    VdbGridEntry& g = layout.grids.at(size_t(index));
    if (g.treeChecked) return;
    if (!g.parent.empty()) {  // File::readGrid reads its parent's tree (there, checkVdbLayout made sure)
        checkVdbTree(path, data, size, layout, findVdbGrid(layout, nameAsString(g.parent)), check);
        g.treeChecked = true;
        return;
    }
    try {
        Cursor c(data, g.treePos, g.endPos, false);
        walkTree(data, c, g, true, check);
        g.treeChecked = true;
    } catch (const Bad& b) {
        refuse(path, size, b);
    }
}

}  // namespace hexrefine::io
