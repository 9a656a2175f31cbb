// vdb_check.h: checks a .vdb file's bytes before OpenVDB reads them.
//
// OpenVDB's reader trusts every count, size and offset in a file: one flipped byte can
// make it allocate gigabytes, loop for hours, overrun a heap buffer, load a bool that is
// neither true nor false, or trip an assertion. This pre-parser walks the structure
// OpenVDB 10 reads (formats 222 to 224: header, metadata, grid descriptors, transforms,
// tree topology, every leaf buffer and the index of leaf buffers delayed loading skips
// with) and checks every count and size against the bytes left, every offset against the
// layout, every bool OpenVDB would load, and that every compressed chunk decompresses to
// exactly the bytes OpenVDB asks of it (decoded in parallel; the first bad chunk in file
// order is reported, so the message is the same for any thread count). A file it passes
// is one OpenVDB reads without an error; anything else is an InputError that says which
// part is cut off or corrupt.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace hexrefine::io {

// OpenVDB's index of a grid's leaf buffers (grid metadata "file_delayed_load"): its
// per-leaf compression byte and chunk size, with which a delayed read skips the leaves.
struct VdbLeafIndex {
    bool used = false;       // present, and a file of OpenVDB 6.2 or later (else dropped)
    uint32_t count = 0;
    std::vector<int8_t> masks;
    bool hasSizes = false;
    std::vector<int64_t> sizes;
};

struct VdbGridEntry {
    std::string uniqueName;  // as stored: a repeated name carries a suffix after '\x1e'
    std::string name;        // as OpenVDB lists it ("a[1]" for that suffix)
    std::string treeType;    // e.g. Tree_float_5_4_3, without "_HalfFloat"
    std::string parent;      // unique name of the instance parent; empty if it has its own tree
    bool half = false;       // floating-point values stored as 16-bit halves
    int64_t gridPos = 0, blockPos = 0, endPos = 0;  // from the descriptor (files with offsets)
    uint32_t compression = 0;
    int64_t treePos = 0;     // where its topology begins
    bool treeChecked = false;
    VdbLeafIndex leafIndex;
};

struct VdbLayout {
    uint32_t version = 0;
    uint32_t libraryMajor = 0, libraryMinor = 0;
    bool offsets = false;  // grids are read one at a time; without, all when the file is opened
    std::vector<VdbGridEntry> grids;
};

// Everything OpenVDB's File::open and readGridMetadata read: the header, the file's
// metadata, every grid descriptor, and every grid's metadata and transform (in a file
// without grid offsets, which OpenVDB reads whole when it opens it, every grid's tree
// too). Throws InputError naming `path`.
VdbLayout checkVdbLayout(const std::string& path, const uint8_t* data, int64_t size);

// The grid File::readGrid(name) reads (OpenVDB's lookup rules), or -1.
int findVdbGrid(const VdbLayout& layout, const std::string& name);

// What of a tree to check, for a clipped read (a rank's share of a grid): every chunk of
// leaf values is decoded unless `within` is set, then only those of leaves that meet it
// (inclusive index box; OpenVDB's clipped read skips the others by their sizes, which
// the walk checks). `doneBefore(pos)` is told as the walk passes byte `pos`, so that a
// caller holding a file mapping can give the pages before it back.
struct VdbTreeCheck {
    bool within = false;
    std::array<int32_t, 3> lo{}, hi{};
    std::function<void(int64_t)> doneBefore;
    // Called once the walk has found every leaf (by origin), before any chunk is decoded:
    // may set `within` from them.
    std::function<void(const std::vector<std::array<int32_t, 3>>& leafOrigins, VdbTreeCheck& self)> beforeDecode;
};

// Everything File::readGrid reads for grid `index` (topology and leaf buffers, every
// compressed chunk decoded), unless already checked. An instance's tree is its parent's:
// check that one. Throws InputError naming `path`.
void checkVdbTree(const std::string& path, const uint8_t* data, int64_t size, VdbLayout& layout, int index,
                  const VdbTreeCheck& check = {});

// Which tree types checkVdbTree reads (the standard 5-4-3 trees of scalar, vector, bool
// and mask values; not point grids).
bool vdbTreeTypeChecked(const std::string& treeType);

}  // namespace hexrefine::io
