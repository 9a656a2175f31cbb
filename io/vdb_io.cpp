#include "io/vdb_io.h"

#include <fcntl.h>
#include <openvdb/io/File.h>
#include <openvdb/tree/LeafManager.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iomanip>
#include <memory>
#include <sstream>

#include "core/errors.h"
#include "core/level_set.h"
#include "io/atomic_file.h"
#include "io/output_file.h"
#include "io/vdb_check.h"

namespace hexrefine::io {

namespace {

// A library's message, cut to a readable length: a corrupt header can make OpenVDB echo
// megabytes of garbage back as a grid or map name.
std::string brief(const std::exception& e) {
    std::string m = e.what();
    for (char& c : m)
        if (c < 32 || c > 126) c = '?';
    m.erase(std::unique(m.begin(), m.end(), [](char a, char b) { return a == ' ' && b == ' '; }), m.end());
    if (m.size() > 200) m = m.substr(0, 200) + "...";
    return m;
}

std::string cellStr(const Coord& c) {
    std::ostringstream o;
    o << "(" << c.x() << "," << c.y() << "," << c.z() << ")";
    return o.str();
}

// Copy the active values of a scalar grid into a level tree, checking each value.
template <typename GridT>
void collect(const GridT& grid, const std::string& what, const GridSpec& spec, TargetLevels& out) {
    using V = typename GridT::ValueType;
    const double bg = double(grid.background());
    if (bg != 0.0)
        throw InputError(what + " has background value " + std::to_string(bg) +
                         ": every cell outside its active voxels would get that level; use background 0");
    openvdb::tree::ValueAccessor<Int32Tree> acc(*out.tree);
    const CoordBBox domain(Coord(0), Coord(int(spec.dims[0]) - 1, int(spec.dims[1]) - 1, int(spec.dims[2]) - 1));
    for (auto it = grid.cbeginValueOn(); it; ++it) {
        const double v = double(V(*it));
        CoordBBox box;
        it.getBoundingBox(box);
        if (!std::isfinite(v))
            throw InputError(what + ": value " + std::to_string(v) + " at voxel " + cellStr(box.min()) +
                             " is not a number; levels must be whole numbers >= 0");
        if (v < 0 || v != std::floor(v))
            throw InputError(what + ": value " + std::to_string(v) + " at voxel " + cellStr(box.min()) +
                             " is not a level; levels must be whole numbers >= 0");
        if (v > 16)
            throw InputError(what + ": level " + std::to_string(int64_t(v)) + " at voxel " + cellStr(box.min()) +
                             " is beyond what any machine can hold (16 levels split a cell into 2^48 hexes)");
        if (v == 0) continue;
        if (!domain.isInside(box))
            throw InputError(what + ": a level at voxel " + cellStr(box.min()) + " lies outside --dims " +
                             std::to_string(spec.dims[0]) + "," + std::to_string(spec.dims[1]) + "," +
                             std::to_string(spec.dims[2]) + " (cells 0..dims-1); enlarge --dims or move the marks");
        const int L = int(v);
        if (box.volume() == 1) acc.setValue(box.min(), L);
        else out.tree->fill(box, L, true);
    }
}

void summarize(TargetLevels& t) {
    t.maxLevel = 0;
    t.markedCells = 0;
    t.cellsPerLevel.assign(1, 0);
    for (auto it = t.tree->cbeginValueOn(); it; ++it) {
        const int L = *it;
        const int64_t n = int64_t(it.getVoxelCount());
        if (L <= 0) continue;
        t.maxLevel = std::max(t.maxLevel, L);
        if (int(t.cellsPerLevel.size()) <= L) t.cellsPerLevel.resize(size_t(L) + 1, 0);
        t.cellsPerLevel[size_t(L)] += n;
        t.markedCells += n;
    }
}

openvdb::math::Transform::Ptr cellTransform(const GridSpec& g, int L, bool nodeCentred) {
    const double h = g.cellSize / double(int64_t(1) << L);
    auto xf = openvdb::math::Transform::createLinearTransform(h);
    const double off = nodeCentred ? 0.0 : 0.5 * h;
    xf->postTranslate(openvdb::Vec3d(g.origin[0] + off, g.origin[1] + off, g.origin[2] + off));
    return xf;
}

// OpenVDB stamps every file with a random UUID (header bytes 21..56). Replace it by
// one derived from the file's contents, so the same refinement gives the same bytes.
void stampContentUuid(std::string& data) {
    constexpr size_t kAt = 21, kLen = 36;
    if (data.size() < kAt + kLen || data.compare(0, 4, " BDV") != 0 || data[kAt + 8] != '-')
        throw InternalError("unexpected VDB header layout");
    uint64_t h1 = 0xCBF29CE484222325ull, h2 = 0x84222325CBF29CE4ull;
    for (size_t i = kAt + kLen; i < data.size(); ++i) {
        h1 = (h1 ^ uint8_t(data[i])) * 0x100000001B3ull;
        h2 = (h2 ^ uint8_t(data[i])) * 0x00000100000001B3ull + 0x9E37;
    }
    char uuid[kLen + 1];
    std::snprintf(uuid, sizeof uuid, "%08x-%04x-%04x-%04x-%012llx", unsigned(h1 >> 32), unsigned(h1 >> 16) & 0xFFFF,
                  unsigned(h1) & 0xFFFF, unsigned(h2 >> 48), (unsigned long long)(h2 & 0xFFFFFFFFFFFFull));
    data.replace(kAt, kLen, uuid, kLen);
}

// OpenVDB's File::write neither checks its stream nor reports a failed close (a full
// disk gives a cut-off file and no error): the file is made in memory by the same
// archive writer, then written through OutputFile, which reports every failure.
class MemoryArchive : public openvdb::io::Archive {
public:
    std::string bytes(const openvdb::GridPtrVec& grids) const {
        std::stringstream s(std::ios::in | std::ios::out | std::ios::binary);
        write(s, grids, /*seekable=*/true);
        if (!s) throw InternalError("the VDB writer failed in memory");
        return s.str();
    }
};

// Three significant digits; rounded up when `up`, for a bound the user may type back.
std::string shortNumber(double v, bool up = false) {
    if (up && v > 0) {
        const double unit = std::pow(10.0, std::floor(std::log10(v)) - 2);
        v = std::ceil(v / unit * (1 - 1e-12)) * unit;
    }
    std::ostringstream o;
    o << std::setprecision(3) << v;
    return o.str();
}

// Decompresses delay-loaded leaf buffers in parallel (each leaf loads itself, under its
// own lock, from the mapped file); whatever remains, the tree loads serially.
template <typename GridT>
bool loadLeavesOf(openvdb::GridBase& g) {
    auto* grid = dynamic_cast<GridT*>(&g);
    if (!grid) return false;
    openvdb::tree::LeafManager<typename GridT::TreeType> lm(grid->tree());
    lm.foreach([](typename GridT::TreeType::LeafNodeType& leaf, size_t) { leaf.buffer().data(); });
    return true;
}

void loadAllLeaves(openvdb::GridBase& g) {
    loadLeavesOf<openvdb::FloatGrid>(g) || loadLeavesOf<openvdb::DoubleGrid>(g) || loadLeavesOf<openvdb::Int32Grid>(g) ||
        loadLeavesOf<openvdb::Int64Grid>(g);
    g.baseTree().readNonresidentBuffers();
}

// The file is mapped while it is read: refuse it if it changed meanwhile.
void refuseIfChanged(const std::string& path, const struct stat& before) {
    struct stat now;
    if (stat(path.c_str(), &now) != 0 || now.st_size != before.st_size || now.st_ino != before.st_ino ||
        now.st_mtim.tv_sec != before.st_mtim.tv_sec || now.st_mtim.tv_nsec != before.st_mtim.tv_nsec)
        throw InputError(path + " changed while it was being read; read it again once it is written");
}


// The input mapped read-only, for the format check (io/vdb_check) before OpenVDB opens
// it; and how it was when opened.
class MappedInput {
public:
    explicit MappedInput(const std::string& path) {
        const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
        if (fd < 0)
            throw InputError("cannot open " + path + ": " + (errno == ENOENT ? std::string("no such file") : std::strerror(errno)));
        if (fstat(fd, &st_) != 0 || !S_ISREG(st_.st_mode)) {
            ::close(fd);
            throw InputError(path + " is not a regular file; give a .vdb file");
        }
        size_ = int64_t(st_.st_size);
        if (size_ > 0) {
            void* p = mmap(nullptr, size_t(size_), PROT_READ, MAP_PRIVATE, fd, 0);
            if (p == MAP_FAILED) {
                const int err = errno;
                ::close(fd);
                throw InputError("cannot read " + path + ": " + std::strerror(err));
            }
            data_ = static_cast<const uint8_t*>(p);
        }
        ::close(fd);
    }
    ~MappedInput() {
        if (data_) munmap(const_cast<uint8_t*>(data_), size_t(size_));
    }
    MappedInput(const MappedInput&) = delete;
    MappedInput& operator=(const MappedInput&) = delete;

    const uint8_t* data() const { return data_; }
    int64_t size() const { return size_; }
    // Gives the pages read so far back (they stay in the page cache): the check reads the
    // whole file, and its pages would otherwise count in the process's resident memory
    // while a rank holds only its share of the grid.
    void release(int64_t upTo) const {
        const int64_t page = int64_t(sysconf(_SC_PAGESIZE));
        const int64_t n = std::min(upTo, size_) / page * page;
        if (data_ && n > 0) madvise(const_cast<uint8_t*>(data_), size_t(n), MADV_DONTNEED);
    }
    const struct stat& st() const { return st_; }

private:
    const uint8_t* data_ = nullptr;
    int64_t size_ = 0;
    struct stat st_;
};

struct Listing {
    std::vector<std::string> names;
    std::unique_ptr<MappedInput> input;  // the mapped file must stay as it was
    VdbLayout layout;
};

// Opens a VDB file and lists its grids, with the messages every reader shares. OpenVDB
// opens it only once its header, metadata, descriptors and grid headers passed the
// check; each grid's tree is checked when it is read.
Listing gridNames(openvdb::io::File& file, const std::string& path) {
    Listing listing;
    listing.input = std::make_unique<MappedInput>(path);
    listing.layout = checkVdbLayout(path, listing.input->data(), listing.input->size());
    try {
        // Delayed loading lets readNamed decompress the leaves on every core instead of
        // one. The file is mapped in place (no private copy): it must not change while
        // it is read, which is checked as far as it can be, here and after reading.
        // Without grid offsets OpenVDB reads every grid now, serially.
        file.setCopyMaxBytes(0);
        file.open(listing.layout.offsets);
    } catch (const std::exception& e) {
        throw InputError(path + " is not a readable VDB file (" + brief(e) + ")");
    }
    refuseIfChanged(path, listing.input->st());
    for (auto it = file.beginName(); it != file.endName(); ++it) listing.names.push_back(it.gridName());
    if (listing.names.empty()) throw InputError(path + " holds no grids");
    return listing;
}

// A grid name from a file, for a message: any bytes can be in it.
std::string shown(const std::string& name) {
    std::string s;
    for (size_t i = 0; i < name.size() && i < 80; ++i) s += (name[i] < 32 || name[i] > 126) ? '?' : name[i];
    return name.size() > 80 ? s + "..." : s;
}

// The first few names (a corrupt file may list thousands).
std::string listOf(const std::vector<std::string>& names) {
    std::string s;
    for (size_t i = 0; i < names.size() && i < 12; ++i) s += (s.empty() ? "" : ", ") + shown(names[i]);
    if (names.size() > 12) s += " and " + std::to_string(names.size() - 12) + " more";
    return s;
}

// Reads a grid once its tree passed the check.
openvdb::GridBase::Ptr readNamed(openvdb::io::File& file, const std::string& path, const std::string& name,
                                 Listing& listing, const ReadBoxFn& part = {}) {
    const auto& names = listing.names;
    const int index = findVdbGrid(listing.layout, name);
    if (std::find(names.begin(), names.end(), name) == names.end() || index < 0)
        throw InputError(path + " has no grid named '" + shown(name) + "'; it holds: " + listOf(names));
    const std::string& treeType = listing.layout.grids[size_t(index)].treeType;
    if (!vdbTreeTypeChecked(treeType))
        throw InputError("grid '" + shown(name) + "' of " + path + " is of type " +
                         openvdb::GridBase::createGrid(treeType)->valueType() +
                         ", which hexrefine does not read (it reads float, double, int32, int64, bool and mask grids)");
    // The part to read, from the grid's header (checkVdbLayout checked it) and its leaves
    // (the check's walk lists them).
    std::optional<openvdb::CoordBBox> box;
    openvdb::math::Transform::Ptr xf;
    VdbTreeCheck check;
    bool decided = false;  // by the check's callback
    openvdb::CoordBBox active;  // as the file records it; read by the check's callback, later
    if (part) {
        openvdb::GridBase::ConstPtr meta;
        try {
            meta = file.readGridMetadata(name);
        } catch (const std::exception& e) {
            throw InputError(path + " is cut off or corrupt (" + brief(e) + ")");
        }
        const auto lo = meta->getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MIN);
        const auto hi = meta->getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MAX);
        if (lo && hi) active = openvdb::CoordBBox(openvdb::Coord(lo->value()), openvdb::Coord(hi->value()));
        xf = meta->constTransform().copy();
        check.beforeDecode = [&](const std::vector<std::array<int32_t, 3>>& leaves, VdbTreeCheck& decode) {
            box = part(*xf, active, leaves);
            decided = true;
            if (!box) return;
            decode.within = true;
            for (int a = 0; a < 3; ++a) decode.lo[size_t(a)] = box->min()[a], decode.hi[size_t(a)] = box->max()[a];
        };
    }
    // The check reads the whole file: its pages are given back as it goes, so that they
    // do not count in the resident memory of a rank that keeps only its share.
    const MappedInput& input = *listing.input;
    check.doneBefore = [&input](int64_t pos) { input.release(pos); };
    checkVdbTree(path, listing.input->data(), listing.input->size(), listing.layout, index, check);
    listing.input->release(listing.input->size());
    if (part && !decided) box = part(*xf, active, {});  // checked before (no grid offsets): no leaves listed
    openvdb::GridBase::Ptr g;
    try {
        // OpenVDB rounds the world box's corners to the nearest voxel centres: the corner
        // voxels' centres come back as themselves.
        if (box)
            g = file.readGrid(name, openvdb::BBoxd(xf->indexToWorld(box->min().asVec3d()), xf->indexToWorld(box->max().asVec3d())));
        else
            g = file.readGrid(name);
        loadAllLeaves(*g);
        refuseIfChanged(path, listing.input->st());
        return g;
    } catch (const InputError&) {
        throw;
    } catch (const std::exception& e) {
        // Not expected once the check passed. A delay-loaded leaf whose data fails to
        // decompress is left in a state that OpenVDB 10 cannot destroy (it frees its
        // buffer as file info): the grid is abandoned, not freed. (The serial read
        // throws before it hands out a grid, so g is set only here.)
        if (g) new openvdb::GridBase::Ptr(std::move(g));
        throw InputError("cannot read grid '" + shown(name) + "' from " + path + ": the file is cut off or corrupt (" +
                         brief(e) + ")");
    }
}

}  // namespace

void splitGridSpec(const std::string& spec, std::string& path, std::string& name) {
    const auto p = spec.rfind(".vdb:");
    if (p == std::string::npos) return;
    path = spec.substr(0, p + 4);
    name = spec.substr(p + 5);
}

bool vdbGridsEndWithinFile(const std::string& path) {
    try {
        const MappedInput input(path);
        return checkVdbLayout(path, input.data(), input.size()).offsets;
    } catch (const InputError&) {
        return false;
    }
}

openvdb::FloatGrid::Ptr readLevelSet(const std::string& path, const std::string& nameIn, bool required,
                                     const ReadBoxFn& part, std::string* gridName) {
    openvdb::initialize();
    openvdb::io::File file(path);
    Listing listing = gridNames(file, path);
    const auto& names = listing.names;
    std::string name = nameIn;
    if (name.empty()) {
        std::vector<std::string> levelSets;
        for (auto it = file.beginName(); it != file.endName(); ++it) {
            openvdb::GridBase::ConstPtr meta;
            try {
                meta = file.readGridMetadata(it.gridName());
            } catch (const std::exception& e) {
                throw InputError(path + " is cut off or corrupt (" + brief(e) + ")");
            }
            if (meta->getGridClass() == openvdb::GRID_LEVEL_SET) levelSets.push_back(it.gridName());
        }
        if (levelSets.empty() && !required) return nullptr;
        if (levelSets.empty())
            throw InputError(path + " holds no level set (grids: " + listOf(names) +
                             "); pick a grid with --grid NAME, or refine by a feature grid with --feature-grid");
        if (levelSets.size() > 1)
            throw InputError(path + " holds " + std::to_string(levelSets.size()) + " level sets (" + listOf(levelSets) +
                             "); choose one with --grid NAME");
        name = levelSets[0];
    }
    openvdb::GridBase::Ptr g = readNamed(file, path, name, listing, part);
    if (gridName) *gridName = name;
    const std::string what = "grid '" + shown(name) + "' of " + path;
    openvdb::FloatGrid::Ptr out;
    if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g)) out = f;
    else if (auto d = openvdb::gridPtrCast<openvdb::DoubleGrid>(g)) {
        // Every value converted, inactive ones too: the inside of a level set is its
        // negative inactive values and tiles, which the inside test samples.
        out = openvdb::FloatGrid::create(std::make_shared<openvdb::FloatTree>(d->tree()));
        out->setTransform(d->transform().copy());
        out->setGridClass(d->getGridClass());
    } else {
        throw InputError(what + " is of type " + g->valueType() + "; a level set is a float or double grid");
    }
    out->setName(shown(name));  // as listed, printable: later messages name it
    if (out->getGridClass() != openvdb::GRID_LEVEL_SET && !nameIn.empty())
        throw InputError(what + " is not of class level set (it is '" +
                         openvdb::GridBase::gridClassToString(out->getGridClass()) +
                         "'); for a fog or density grid use --feature-grid");
    // The surface itself is checked when its bounds are taken.
    if (part) checkLevelSetHeader(*out, what);
    else checkLevelSet(*out, what);
    file.close();
    return out;
}

openvdb::FloatGrid::Ptr readFeatureGrid(const std::string& spec, const std::string& defaultFile, const ReadBoxFn& part) {
    openvdb::initialize();
    std::string path = defaultFile, name = spec;
    splitGridSpec(spec, path, name);
    if (path.empty()) throw InputError("--feature-grid " + spec + ": give it as FILE.vdb:NAME");
    openvdb::io::File file(path);
    Listing listing = gridNames(file, path);
    openvdb::GridBase::Ptr g = readNamed(file, path, name, listing, part);
    const std::string what = "feature grid '" + shown(name) + "' of " + path;
    checkUniformTransform(*g, what);
    auto out = openvdb::FloatGrid::create(0.f);
    out->setTransform(g->transform().copy());
    out->setName(shown(name));
    auto acc = out->getAccessor();
    auto copy = [&](const auto& grid, auto toFloat) {
        for (auto it = grid.cbeginValueOn(); it; ++it) {
            const float v = toFloat(*it);
            if (!std::isfinite(v))
                throw InputError(what + " holds a NaN or infinite value at voxel " + cellStr(it.getCoord()));
            if (it.isTileValue()) {
                CoordBBox b;
                it.getBoundingBox(b);
                out->tree().fill(b, v, true);
            } else {
                acc.setValueOn(it.getCoord(), v);
            }
        }
    };
    if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g)) copy(*f, [](float v) { return v; });
    else if (auto d = openvdb::gridPtrCast<openvdb::DoubleGrid>(g)) copy(*d, [](double v) { return float(v); });
    else if (auto i = openvdb::gridPtrCast<openvdb::Int32Grid>(g)) copy(*i, [](int32_t v) { return float(v); });
    else if (auto b = openvdb::gridPtrCast<openvdb::BoolGrid>(g)) copy(*b, [](bool v) { return v ? 1.f : 0.f; });
    else if (auto m = openvdb::gridPtrCast<openvdb::MaskGrid>(g)) copy(*m, [](bool) { return 1.f; });
    else throw InputError(what + " is of type " + g->valueType() + "; a feature grid is a float, double, int, bool or mask grid");
    if (!part && out->activeVoxelCount() == 0) throw InputError(what + " is empty (no active voxels)");
    file.close();
    return out;
}

TargetLevels readTargetLevels(const std::string& spec, const GridSpec& grid) {
    openvdb::initialize();
    std::string path = spec, name;
    splitGridSpec(spec, path, name);
    openvdb::io::File file(path);
    Listing listing = gridNames(file, path);
    const auto& names = listing.names;
    if (name.empty()) {
        if (names.size() > 1)
            throw InputError(path + " holds " + std::to_string(names.size()) + " grids (" + listOf(names) +
                             "); choose one with " + path + ":GRID");
        name = names[0];
    }
    openvdb::GridBase::Ptr g = readNamed(file, path, name, listing);
    TargetLevels out;
    out.gridName = name;
    out.tree = std::make_shared<Int32Tree>(0);
    const std::string what = "grid '" + shown(name) + "' of " + path;
    if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g)) collect(*f, what, grid, out);
    else if (auto d = openvdb::gridPtrCast<openvdb::DoubleGrid>(g)) collect(*d, what, grid, out);
    else if (auto i = openvdb::gridPtrCast<openvdb::Int32Grid>(g)) collect(*i, what, grid, out);
    else if (auto l = openvdb::gridPtrCast<openvdb::Int64Grid>(g)) collect(*l, what, grid, out);
    else if (auto b = openvdb::gridPtrCast<openvdb::BoolGrid>(g)) {
        // A bool grid marks cells for level 1 where it is true and active.
        openvdb::Int32Grid levels(0);
        openvdb::tree::ValueAccessor<Int32Tree> acc(levels.tree());
        for (auto it = b->cbeginValueOn(); it; ++it) {
            if (!*it) continue;
            CoordBBox box;
            it.getBoundingBox(box);
            levels.tree().fill(box, 1, true);
        }
        collect(levels, what, grid, out);
    } else if (auto m = openvdb::gridPtrCast<openvdb::MaskGrid>(g)) {
        openvdb::Int32Grid levels(0);
        for (auto it = m->cbeginValueOn(); it; ++it) {
            CoordBBox box;
            it.getBoundingBox(box);
            levels.tree().fill(box, 1, true);
        }
        collect(levels, what, grid, out);
    } else {
        throw InputError(what + " is of type " + g->valueType() +
                         "; target levels need a scalar (float, double, int) or bool/mask grid");
    }
    file.close();
    out.tree->prune();
    summarize(out);
    return out;
}

TargetLevels targetLevelsFromBoxes(const std::vector<RefineBox>& boxes, const GridSpec& grid) {
    TargetLevels out;
    out.gridName = "refine boxes";
    out.tree = std::make_shared<Int32Tree>(0);
    // Deeper levels win where boxes overlap: fill in increasing level order.
    std::vector<RefineBox> sorted = boxes;
    std::stable_sort(sorted.begin(), sorted.end(), [](const RefineBox& a, const RefineBox& b) { return a.level < b.level; });
    for (const RefineBox& b : sorted) {
        if (b.level <= 0) continue;
        const CoordBBox box(Coord(int(b.lo[0]), int(b.lo[1]), int(b.lo[2])),
                            Coord(int(b.hi[0]) - 1, int(b.hi[1]) - 1, int(b.hi[2]) - 1));
        out.tree->fill(box, b.level, true);
    }
    summarize(out);
    return out;
}

void checkVdbOutput(const GridSpec& grid, int levels) {
    openvdb::initialize();
    const int finest = std::clamp(levels, 1, 30) - 1;  // the grids go down to this level's cells
    for (int L = 0; L <= finest; ++L) {
        try {
            cellTransform(grid, L, false);
            cellTransform(grid, L, true);
        } catch (const std::exception&) {
            // ScaleMap refuses |det| < 3e-15: voxels under cbrt(3e-15).
            const double smallest = std::cbrt(3e-15);
            throw InputError("a .vdb output cannot hold the refinement: its level-" + std::to_string(L) + " cells of " +
                             shortNumber(grid.cellSize / double(int64_t(1) << L)) +
                             " are smaller than the voxels OpenVDB can store (" + shortNumber(smallest, true) +
                             " or larger); use a base cell of at least " +
                             shortNumber(smallest * double(int64_t(1) << finest), true) +
                             " (--cell-size) or fewer --levels, scale the model up, or drop the .vdb output");
        }
    }
}

void writeRefinementVdb(const std::string& path, const GridSpec& grid, const RefinementTargets& targets,
                        const RefineArtifacts& art, const std::vector<std::pair<int64_t, float>>& lowCells) {
    openvdb::initialize();
    checkVdbOutput(grid, int(art.regions.split.size()));
    openvdb::GridPtrVec grids;
    {
        auto g = openvdb::Int32Grid::create(maxLevelPerBaseCell(targets));
        g->setName("target_level");
        g->setTransform(cellTransform(grid, 0, false));
        g->insertMeta("description", openvdb::StringMetadata("deepest requested refinement level per base cell"));
        grids.push_back(g);
    }
    const char* passName[3] = {"X", "Y", "Z"};
    for (size_t L = 0; L < art.regions.split.size(); ++L) {
        auto boolOf = [](const MaskTree& m) {
            auto t = std::make_shared<openvdb::BoolTree>(m, false, true, openvdb::TopologyCopy());
            return t;
        };
        auto t = openvdb::BoolGrid::create(boolOf(*art.regions.required[L]));
        t->setName("target_L" + std::to_string(L));
        t->setTransform(cellTransform(grid, int(L), false));
        t->insertMeta("description", openvdb::StringMetadata("level-" + std::to_string(L) +
                                                             " cells the targets ask to split"));
        grids.push_back(t);
        auto g = openvdb::BoolGrid::create(boolOf(*art.regions.split[L]));
        g->setName("split_L" + std::to_string(L));
        g->setTransform(cellTransform(grid, int(L), false));
        g->insertMeta("description", openvdb::StringMetadata("level-" + std::to_string(L) +
                                                             " cells refined 1-to-8"));
        grids.push_back(g);
        if (L < art.marks.size())
            for (int d = 0; d < 3; ++d) {
                auto n = openvdb::BoolGrid::create(boolOf(*art.marks[L].nodes[size_t(d)]));
                n->setName("marks_L" + std::to_string(L) + "_" + passName[d]);
                n->setTransform(cellTransform(grid, int(L), true));
                n->insertMeta("description", openvdb::StringMetadata(std::string("marked nodes of pass ") +
                                                                     passName[d] + " at level " + std::to_string(L)));
                grids.push_back(n);
            }
    }
    {
        // Minimum scaled Jacobian per base cell (by hex centroid: core/cell_quality.h).
        const int64_t nx = grid.dims[0], ny = grid.dims[1], nz = grid.dims[2];
        std::vector<float> minSJ(size_t(nx * ny * nz), 1.0f);
        for (const auto& [cell, v] : lowCells) {
            if (cell < 0 || size_t(cell) >= minSJ.size()) throw InternalError(".vdb output: a quality cell outside the grid");
            minSJ[size_t(cell)] = v;
        }
        auto g = openvdb::FloatGrid::create(1.0f);
        openvdb::tree::ValueAccessor<openvdb::FloatTree> acc(g->tree());
        for (int64_t k = 0; k < nz; ++k)
            for (int64_t j = 0; j < ny; ++j)
                for (int64_t i = 0; i < nx; ++i)
                    acc.setValueOn(Coord(int(i), int(j), int(k)), minSJ[size_t(i + nx * (j + ny * k))]);
        g->setName("min_scaled_jacobian");
        g->setTransform(cellTransform(grid, 0, false));
        g->insertMeta("description", openvdb::StringMetadata("minimum scaled Jacobian of the hexes in each base cell"));
        grids.push_back(g);
    }
    std::string bytes;
    try {
        bytes = MemoryArchive().bytes(grids);
    } catch (const std::exception& e) {
        throw IoError("cannot write " + path + ": " + e.what());
    }
    stampContentUuid(bytes);
    OutputFile f(path);
    f.write(bytes.data(), bytes.size());
    f.close();
}

}  // namespace hexrefine::io
