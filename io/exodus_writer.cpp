#include <exodusII.h>
#include <netcdf.h>
#include <H5public.h>
#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <functional>
#include <memory>
#include <optional>

#include <cstdlib>
#include <cstring>
#include <ctime>

#include "core/hex_topology.h"
#include "dist/fe_piece.h"
#include "dist/joined_model.h"
#include "io/atomic_file.h"
#include "io/fe_writers.h"

namespace hexrefine::io {

namespace {

// exerrval holds the netCDF status of the call that failed (Exodus 6.02).
void check(int rc, const std::string& what, const std::string& path) {
    if (rc >= 0) return;
    const std::string why = exerrval != 0 ? nc_strerror(exerrval) : "error " + std::to_string(rc);
    throw IoError("Exodus: cannot write " + what + " to " + path + " (" + why + "; is the disk full?)");
}

// A file whose write failed part way is left open, untouched. After a failed write
// (a full disk) HDF5 cannot close it: ex_close stops at its sync, nc_abort crashes in
// HDF5, and so would HDF5's own clean-up at exit, which is therefore switched off before
// the first file is created (H5dont_atexit must precede HDF5's initialisation; if the
// caller has already used HDF5 it is a no-op). Files that succeed are closed by
// ex_close as usual. The cost of a failure is one leaked handle; the temporary file is
// removed by the caller's CommitGroup.
void keepHdf5OutOfExit() {
    static const bool once = [] {
        H5dont_atexit();
        return true;
    }();
    (void)once;
}

std::vector<char*> cstrings(std::vector<std::string>& s) {
    std::vector<char*> out;
    for (auto& x : s) out.push_back(x.data());
    return out;
}

}  // namespace

int exodusSide(int face);

namespace {

// QA and info records.
void writeRecords(int id, const FeWriteInfo& info, const std::string& path) {
    {
        // The same input must give the same bytes: the QA date is SOURCE_DATE_EPOCH
        // when set (the reproducible-builds convention), else left as a placeholder.
        char qa[1][4][MAX_STR_LENGTH + 1];
        std::snprintf(qa[0][0], MAX_STR_LENGTH + 1, "hexrefine");
        std::snprintf(qa[0][1], MAX_STR_LENGTH + 1, "0.1.0");
        std::snprintf(qa[0][2], MAX_STR_LENGTH + 1, "--");
        std::snprintf(qa[0][3], MAX_STR_LENGTH + 1, "--");
        if (const char* epoch = std::getenv("SOURCE_DATE_EPOCH")) {
            const std::time_t t = std::time_t(std::strtoll(epoch, nullptr, 10));
            std::tm tm{};
            gmtime_r(&t, &tm);
            std::strftime(qa[0][2], MAX_STR_LENGTH + 1, "%Y-%m-%d", &tm);
            std::strftime(qa[0][3], MAX_STR_LENGTH + 1, "%H:%M:%S", &tm);
        }
        char* rec[1][4] = {{qa[0][0], qa[0][1], qa[0][2], qa[0][3]}};
        check(ex_put_qa(id, 1, rec), "QA records", path);
        if (!info.info.empty()) {
            std::vector<std::string> lines;
            for (const auto& l : info.info)
                for (size_t p = 0; p < l.size() || p == 0; p += MAX_LINE_LENGTH) lines.push_back(l.substr(p, MAX_LINE_LENGTH));
            auto p = cstrings(lines);
            check(ex_put_info(id, int(lines.size()), p.data()), "info records", path);
        }
    }
}

}  // namespace

int exodusSide(int face) {
    static const int map[6] = {4, 2, 1, 3, 5, 6};
    return map[face];
}

namespace {

// The Nemesis I part of a rank's file: where its nodes and elements sit in the whole
// model and what it shares with which rank (ids and local numbers 1-based). Written
// through the 64-bit API, so that ids past 2^31 go through when the file stores 64 bits.
void writeNemesis(int exo, const FeModel& m, const dist::FeShare& sh, const std::string& path) {
    using I = int64_t;
    const int me = sh.rank;
    auto ptr = [](std::vector<I>& v) { return v.empty() ? nullptr : v.data(); };
    check(ex_set_int64_status(exo, EX_ALL_INT64_API), "the 64-bit API", path);
    char parallel[] = "p";
    check(ex_put_init_info(exo, sh.ranks, 1, parallel), "the Nemesis header", path);
    check(ex_put_init_global(exo, sh.globalNodes, sh.globalHexes, I(m.blocks.size()), I(m.nodeSets.size()),
                             I(m.sideSets.size())),
          "the whole model's sizes", path);
    {
        std::vector<I> ids, counts(sh.blockCounts.begin(), sh.blockCounts.end());
        for (const ElementBlock& b : m.blocks) ids.push_back(b.id);
        if (!ids.empty()) check(ex_put_eb_info_global(exo, ids.data(), counts.data()), "the whole model's blocks", path);
        ids.clear();
        for (const NodeSet& s : m.nodeSets) ids.push_back(s.id);
        std::vector<I> n(sh.nodeSetCounts.begin(), sh.nodeSetCounts.end()), df(ids.size(), 0);
        if (!ids.empty()) check(ex_put_ns_param_global(exo, ids.data(), n.data(), df.data()), "the whole model's node sets", path);
        ids.clear();
        for (const SideSet& s : m.sideSets) ids.push_back(s.id);
        std::vector<I> sd(sh.sideSetCounts.begin(), sh.sideSetCounts.end());
        df.assign(ids.size(), 0);
        if (!ids.empty()) check(ex_put_ss_param_global(exo, ids.data(), sd.data(), df.data()), "the whole model's side sets", path);
    }
    const size_t nn = m.mesh.nodes.size(), nh = m.mesh.hexCount();
    std::vector<I> nodeI, nodeB, nodeE, elemI, elemB;
    for (size_t n = 0; n < nn; ++n) (sh.borderNode[n] ? nodeB : nodeI).push_back(I(n) + 1);
    for (size_t h = 0; h < nh; ++h) {
        bool border = false;
        for (uint32_t n : m.mesh.hexes[h]) border = border || sh.borderNode[n];
        (border ? elemB : elemI).push_back(I(h) + 1);
    }
    check(ex_put_loadbal_param(exo, I(nodeI.size()), I(nodeB.size()), 0, I(elemI.size()), I(elemB.size()),
                               I(sh.nodeMaps.size()), I(sh.faceMaps.size()), me),
          "the load balance parameters", path);
    std::vector<I> nIds, nCounts, eIds, eCounts;
    for (const auto& nm : sh.nodeMaps) {
        nIds.push_back(nm.rank);
        nCounts.push_back(I(nm.nodes.size()));
    }
    for (const auto& fm : sh.faceMaps) {
        eIds.push_back(fm.rank);
        eCounts.push_back(I(fm.faces.size()));
    }
    check(ex_put_cmap_params(exo, ptr(nIds), ptr(nCounts), ptr(eIds), ptr(eCounts), me), "the communication maps", path);
    check(ex_put_processor_node_maps(exo, ptr(nodeI), ptr(nodeB), ptr(nodeE), me), "the internal and border nodes", path);
    check(ex_put_processor_elem_maps(exo, ptr(elemI), ptr(elemB), me), "the internal and border elements", path);
    for (const auto& nm : sh.nodeMaps) {
        std::vector<I> nodes, procs(nm.nodes.size(), nm.rank);
        for (uint32_t n : nm.nodes) nodes.push_back(I(n) + 1);
        check(ex_put_node_cmap(exo, nm.rank, nodes.data(), procs.data(), me), "a node communication map", path);
    }
    for (const auto& fm : sh.faceMaps) {
        std::vector<I> elems, sides, procs(fm.faces.size(), fm.rank);
        for (const auto& [h, f] : fm.faces) {
            elems.push_back(I(h) + 1);
            sides.push_back(exodusSide(f));
        }
        check(ex_put_elem_cmap(exo, fm.rank, elems.data(), sides.data(), procs.data(), me), "an element communication map",
              path);
    }
    std::vector<I> nodeMap, elemMap;
    for (int64_t g : sh.nodeIds) nodeMap.push_back(g + 1);
    for (int64_t g : sh.hexIds) elemMap.push_back(g + 1);
    if (!nodeMap.empty()) check(ex_put_id_map(exo, EX_NODE_MAP, nodeMap.data()), "the node id map", path);
    if (!elemMap.empty()) check(ex_put_id_map(exo, EX_ELEM_MAP, elemMap.data()), "the element id map", path);
    check(ex_set_int64_status(exo, 0), "the 32-bit API", path);  // the arrays that follow are 32-bit
}

}  // namespace

namespace {

// The file's shape: its sizes, blocks (count: hexes in the block) and sets.
struct ExodusLayout {
    int64_t nodes = 0, hexes = 0;
    std::vector<ElementBlock> blocks;
    struct Set {
        int id = 0;
        std::string name;
        int64_t count = 0;
    };
    std::vector<Set> nodeSets, sideSets;
    bool wideFile = false;  // 64-bit integers in the file
    bool wideApi = false;   // ... and through the API (the arrays' ids are past 32 bits)
};

// Integers out, 32- or 64-bit as the file takes them.
struct Ints {
    int* narrow = nullptr;
    int64_t* wide = nullptr;
    void set(uint64_t i, int64_t v) const {
        if (wide) wide[i] = v;
        else narrow[i] = int(v);
    }
};

// A chunk of an array with an item for every node or every hex of a block: which field
// of which axis or block, and its items [b0, b0 + n) (the joined model's read).
using DenseChunk = dist::JoinedModel::Read;
using Field = dist::JoinedModel::Field;
// The element variables' fields, in the file's order (level, template, scaled_jacobian).
constexpr Field kVarField[3] = {Field::Level, Field::Template, Field::ScaledJacobian};

// Where item [b0, b0 + n) of each array comes from: the model in memory, or the ranks'
// pieces. Values are Exodus', 1-based.
struct ExodusArrays {
    std::function<void(int axis, uint64_t b0, uint64_t n, double*)> coords;
    // Optional: told, before any array is read, the chunks of the coordinates,
    // connectivity and variables in the order they will be read.
    std::function<void(const std::vector<DenseChunk>&)> plan;
    std::function<void(size_t block, uint64_t b0, uint64_t n, Ints)> conn;  // 8 per hex
    std::function<void(size_t set, uint64_t b0, uint64_t n, Ints)> nodeSet;
    std::function<void(size_t set, uint64_t b0, uint64_t n, Ints elems, Ints sides)> sideSet;
    std::function<void(size_t block, int var, uint64_t b0, uint64_t n, double*)> var;
    // The next chunk is made while HDF5 writes this one: for chunks from other ranks,
    // whose time is mostly waiting. From memory, both stream memory, and overlapped they
    // took longer than one after the other (the 96^3 shell's write on 2 threads: 0.12 s
    // against 0.09 s; the conversion, on one thread beside HDF5's, 2.4 times as long).
    bool overlap = false;
};

void writeExodusFile(const std::string& path, const ExodusLayout& L, const ExodusArrays& arrays, const FeWriteInfo& info,
                     const std::function<void(int)>& nemesis) {
    const bool wide = L.wideApi;
    int cpuWs = 8, ioWs = 8;
    keepHdf5OutOfExit();
    // netCDF-4 (HDF5) storage: the classic format's posix layer writes in file-system
    // blocks (a million 1 KB writes and seeks for a million hexes); HDF5 writes each array
    // in a few large pieces. Every current Exodus reader (SEACAS, VTK/ParaView) reads it.
    const int exo = ex_create(path.c_str(), EX_CLOBBER | EX_NETCDF4 | EX_NOCLASSIC | (L.wideFile ? EX_ALL_INT64_DB : 0), &cpuWs,
                              &ioWs);
    if (exo < 0) throw IoError("Exodus: cannot create " + path);
    int oldFill;
    nc_set_fill(exo, NC_NOFILL, &oldFill);  // every array is written in full: no fill pass
    const std::string title = info.title.substr(0, MAX_LINE_LENGTH);
    check(ex_put_init(exo, title.c_str(), 3, L.nodes, L.hexes, int64_t(L.blocks.size()), int64_t(L.nodeSets.size()),
                      int64_t(L.sideSets.size())),
          "the header", path);

    // Everything is defined first, then the arrays are written: netCDF leaves define
    // mode once.
    std::vector<std::string> blockNames, nsNames, ssNames;
    for (const ElementBlock& b : L.blocks) {
        check(ex_put_elem_block(exo, b.id, "HEX8", int64_t(b.count), 8, 0), "block " + b.name, path);
        blockNames.push_back(b.name);
    }
    for (const auto& s : L.nodeSets) {
        check(ex_put_node_set_param(exo, s.id, s.count, 0), "node set " + s.name, path);
        nsNames.push_back(s.name);
    }
    for (const auto& s : L.sideSets) {
        check(ex_put_side_set_param(exo, s.id, s.count, 0), "side set " + s.name, path);
        ssNames.push_back(s.name);
    }
    {
        std::vector<std::string> coord = {"x", "y", "z"}, vars = {"level", "template", "scaled_jacobian"};
        auto c = cstrings(coord), v = cstrings(vars), bn = cstrings(blockNames);
        check(ex_put_coord_names(exo, c.data()), "coordinate names", path);
        check(ex_put_names(exo, EX_ELEM_BLOCK, bn.data()), "block names", path);
        if (!nsNames.empty()) {
            auto p = cstrings(nsNames);
            check(ex_put_names(exo, EX_NODE_SET, p.data()), "node set names", path);
        }
        if (!ssNames.empty()) {
            auto p = cstrings(ssNames);
            check(ex_put_names(exo, EX_SIDE_SET, p.data()), "side set names", path);
        }
        check(ex_put_var_param(exo, "e", 3), "element variables", path);
        check(ex_put_var_names(exo, "e", 3, v.data()), "element variable names", path);
        std::vector<int> truth(L.blocks.size() * 3, 1);
        check(ex_put_elem_var_tab(exo, int(L.blocks.size()), 3, truth.data()), "truth table", path);
    }
    writeRecords(exo, info, path);
    if (nemesis) nemesis(exo);
    if (wide) check(ex_set_int64_status(exo, EX_ALL_INT64_API), "the 64-bit API", path);

    // The arrays go out in chunks through Exodus' partial writes: each chunk is prepared
    // (converted on every thread, or fetched from the ranks) into one of two small
    // buffers, then written by HDF5 (on this thread); with arrays.overlap, the next chunk
    // is prepared on the others while HDF5 writes this one. Small buffers are reused while
    // they are in cache, and the write needs no memory the size of the mesh. The chunks
    // are the same whichever the source: so are the bytes.
    const uint64_t chunk = std::max<uint64_t>(1, info.writeChunk);
    struct Buffer {
        std::vector<double> real;
        std::vector<int> a, b;
        std::vector<int64_t> a8, b8;
        Ints ints(uint64_t n, bool second) {  // n integers, in the second array of a pair or the first
            if (wideInts) {
                auto& v = second ? b8 : a8;
                v.resize(n);
                return Ints{nullptr, v.data()};
            }
            auto& v = second ? b : a;
            v.resize(n);
            return Ints{v.data(), nullptr};
        }
        const void* ptr(bool second) const {
            if (wideInts) return (second ? b8 : a8).data();
            return (second ? b : a).data();
        }
        bool wideInts = false;
    };
    struct Stream {
        uint64_t count;
        std::function<void(Buffer&, uint64_t, uint64_t)> prepare, put;  // items [begin, begin + n)
        // An item per node or per hex of a block: which field of which axis or block.
        std::optional<DenseChunk> chunk{};  // none: a set
    };
    std::vector<Stream> streams;
    for (int a = 0; a < 3; ++a)
        streams.push_back({uint64_t(L.nodes),
                           [&, a](Buffer& x, uint64_t b0, uint64_t n) {
                               x.real.resize(n);
                               arrays.coords(a, b0, n, x.real.data());
                           },
                           [&, a](Buffer& x, uint64_t b0, uint64_t n) {
                               const double* v = x.real.data();
                               check(ex_put_partial_coord(exo, int64_t(b0 + 1), int64_t(n), a == 0 ? v : nullptr,
                                                          a == 1 ? v : nullptr, a == 2 ? v : nullptr),
                                     "coordinates", path);
                           },
                           DenseChunk{Field::Position, size_t(a), 0, 0}});
    for (size_t k = 0; k < L.blocks.size(); ++k) {
        const ElementBlock& b = L.blocks[k];
        streams.push_back({b.count, [&, k](Buffer& x, uint64_t b0, uint64_t n) { arrays.conn(k, b0, n, x.ints(n * 8, false)); },
                           [&](Buffer& x, uint64_t b0, uint64_t n) {
                               check(ex_put_partial_elem_conn(exo, b.id, int64_t(b0 + 1), int64_t(n), x.ptr(false)),
                                     "connectivity of " + b.name, path);
                           },
                           DenseChunk{Field::Connectivity, k, 0, 0}});
    }
    // The element variables are HDF5-chunked (they run over time steps), a chunk per
    // block and step of up to about 10 MB. With a chunk cache, HDF5 builds each chunk in
    // a new buffer that it first zeroes, from the windows written into it, and writes it
    // when evicted: 113 MB of new memory for the 96^3 shell, and half of a one-thread
    // write's time. With none, each window goes straight to its place in the file. The
    // values are the same; where HDF5 puts the chunks differs, and is the same again for
    // the same calls.
    {
        auto nc = [&](int rc, const char* what) {
            if (rc != NC_NOERR) throw IoError(std::string("Exodus: ") + what + " of " + path + ": " + nc_strerror(rc));
        };
        int nvars = 0;
        nc(nc_inq_nvars(exo, &nvars), "cannot count the variables");
        for (int id = 0; id < nvars; ++id) {
            int storage = NC_CONTIGUOUS;
            nc(nc_inq_var_chunking(exo, id, &storage, nullptr), "cannot read a variable's storage");
            if (storage == NC_CHUNKED) nc(nc_set_var_chunk_cache(exo, id, 0, 0, 0.0f), "cannot set a chunk cache");
        }
    }
    const double time = 0.0;
    check(ex_put_time(exo, 1, &time), "time", path);
    for (size_t k = 0; k < L.blocks.size(); ++k)
        for (int var = 0; var < 3; ++var) {
            const ElementBlock& b = L.blocks[k];
            streams.push_back({b.count,
                               [&, k, var](Buffer& x, uint64_t b0, uint64_t n) {
                                   x.real.resize(n);
                                   arrays.var(k, var, b0, n, x.real.data());
                               },
                               [&, var](Buffer& x, uint64_t b0, uint64_t n) {
                                   check(ex_put_partial_var(exo, 1, EX_ELEM_BLOCK, var + 1, b.id, int64_t(b0 + 1),
                                                            int64_t(n), x.real.data()),
                                         "element variable", path);
                               },
                               DenseChunk{kVarField[var], k, 0, 0}});
        }
    // The sets last: every dense array (coordinates, connectivity, variables) then comes
    // in one run, which a joined write reads ahead of across arrays (arrays.plan).
    for (size_t k = 0; k < L.nodeSets.size(); ++k) {
        const auto& s = L.nodeSets[k];
        streams.push_back({uint64_t(s.count), [&, k](Buffer& x, uint64_t b0, uint64_t n) { arrays.nodeSet(k, b0, n, x.ints(n, false)); },
                           [&](Buffer& x, uint64_t b0, uint64_t n) {
                               check(ex_put_partial_set(exo, EX_NODE_SET, s.id, int64_t(b0 + 1), int64_t(n), x.ptr(false),
                                                        nullptr),
                                     "node set " + s.name, path);
                           }});
    }
    for (size_t k = 0; k < L.sideSets.size(); ++k) {
        const auto& s = L.sideSets[k];
        streams.push_back({uint64_t(s.count),
                           [&, k](Buffer& x, uint64_t b0, uint64_t n) {
                               const Ints e = x.ints(n, false), f = x.ints(n, true);
                               arrays.sideSet(k, b0, n, e, f);
                           },
                           [&](Buffer& x, uint64_t b0, uint64_t n) {
                               check(ex_put_partial_set(exo, EX_SIDE_SET, s.id, int64_t(b0 + 1), int64_t(n), x.ptr(false),
                                                        x.ptr(true)),
                                     "side set " + s.name, path);
                           }});
    }
    struct Step {
        const Stream* stream;
        uint64_t begin, n;
    };
    std::vector<Step> steps;
    auto addStep = [&](const Stream& st, uint64_t b0) { steps.push_back({&st, b0, std::min(chunk, st.count - b0)}); };
    // The coordinates chunk by chunk, x, y and z of a chunk in turn: all three are made
    // from the same node keys (24 bytes a node), which y and z so find in cache. Axis
    // after axis, each read them all from memory again.
    for (uint64_t b0 = 0; b0 < uint64_t(L.nodes); b0 += chunk)
        for (size_t a = 0; a < 3; ++a) addStep(streams[a], b0);
    for (size_t k = 3; k < streams.size(); ++k)
        for (uint64_t b0 = 0; b0 < streams[k].count; b0 += chunk) addStep(streams[k], b0);
    if (arrays.plan) {
        std::vector<DenseChunk> dense;
        for (const Step& st : steps)
            if (st.stream->chunk) {
                DenseChunk c = *st.stream->chunk;
                c.b0 = st.begin;
                c.n = st.n;
                dense.push_back(c);
            }
        arrays.plan(dense);
    }
    Buffer buf[2];
    buf[0].wideInts = buf[1].wideInts = wide;
    if (!steps.empty()) steps[0].stream->prepare(buf[0], steps[0].begin, steps[0].n);
    auto prepareAfter = [&](size_t k) {
        if (k + 1 < steps.size()) steps[k + 1].stream->prepare(buf[(k + 1) & 1], steps[k + 1].begin, steps[k + 1].n);
    };
    for (size_t k = 0; k < steps.size(); ++k) {
        if (!arrays.overlap) {
            steps[k].stream->put(buf[k & 1], steps[k].begin, steps[k].n);
            prepareAfter(k);
            continue;
        }
        tbb::task_group next;
        next.run([&] { prepareAfter(k); });
        try {
            steps[k].stream->put(buf[k & 1], steps[k].begin, steps[k].n);
        } catch (...) {
            next.wait();
            throw;
        }
        next.wait();
    }

    check(ex_close(exo), "the file", path);
}

}  // namespace

void writeExodus(const std::string& path, const FeModel& m, const FeWriteInfo& info, const dist::FeShare* share) {
    const HexMesh& mesh = m.mesh;
    if (mesh.nodes.size() >= (size_t(1) << 31) || mesh.hexes.size() >= (size_t(1) << 31))
        throw IoError("Exodus: more than 2^31 nodes or hexes in one file; write .vtu, or per-rank files (--per-rank)");
    ExodusLayout L;
    L.nodes = int64_t(mesh.nodes.size());
    L.hexes = int64_t(mesh.hexes.size());
    L.blocks = m.blocks;
    for (const NodeSet& s : m.nodeSets) L.nodeSets.push_back({s.id, s.name, int64_t(s.nodes.size())});
    for (const SideSet& s : m.sideSets) L.sideSets.push_back({s.id, s.name, int64_t(s.sides.size())});
    // A rank's file of a whole model past 2^31 nodes or elements stores 64-bit integers
    // (its own connectivity and sets are written as 32-bit values, converted by Exodus).
    const bool wideIds = share && (share->globalNodes >= (int64_t(1) << 31) || share->globalHexes >= (int64_t(1) << 31));
    const double sc = mesh.grid.cellSize / double(int64_t(1) << mesh.unitShift);
    ExodusArrays arrays;
    arrays.coords = [&](int a, uint64_t b0, uint64_t n, double* out) {
        tbb::parallel_for(uint64_t(0), n, [&](uint64_t i) {
            out[i] = mesh.grid.origin[size_t(a)] + double(mesh.nodes[b0 + i][a]) * sc;
        });
    };
    arrays.conn = [&](size_t k, uint64_t b0, uint64_t n, Ints out) {
        const ElementBlock& b = m.blocks[k];
        tbb::parallel_for(uint64_t(0), n, [&](uint64_t h) {
            const auto& hex = mesh.hexes[size_t(b.begin + b0 + h)];
            for (int v = 0; v < 8; ++v) out.set(h * 8 + uint64_t(v), int64_t(hex[size_t(v)]) + 1);
        });
    };
    arrays.nodeSet = [&](size_t k, uint64_t b0, uint64_t n, Ints out) {
        const NodeSet& s = m.nodeSets[k];
        tbb::parallel_for(uint64_t(0), n, [&](uint64_t i) { out.set(i, int64_t(s.nodes[b0 + i]) + 1); });
    };
    arrays.sideSet = [&](size_t k, uint64_t b0, uint64_t n, Ints elems, Ints sides) {
        const SideSet& s = m.sideSets[k];
        tbb::parallel_for(uint64_t(0), n, [&](uint64_t i) {
            elems.set(i, int64_t(s.sides[b0 + i].first) + 1);
            sides.set(i, exodusSide(s.sides[b0 + i].second));
        });
    };
    arrays.var = [&](size_t k, int var, uint64_t b0, uint64_t n, double* out) {
        const ElementBlock& b = m.blocks[k];
        tbb::parallel_for(uint64_t(0), n, [&](uint64_t h) {
            const size_t e = size_t(b.begin + b0 + h);
            out[h] = var == 0 ? double(mesh.level[e])
                              : (var == 1 ? double(int(mesh.origin[e])) : double(m.scaledJacobian[e]));
        });
    };
    std::function<void(int)> nemesis;
    if (share) nemesis = [&](int exo) { writeNemesis(exo, m, *share, path); };
    // The rank's own arrays fit 32 bits (checked above) and go through the 32-bit API
    // even into a 64-bit file.
    L.wideFile = wideIds;
    writeExodusFile(path, L, arrays, info, nemesis);
}

int64_t writeExodusJoined(const std::string& path, const dist::FePiece& fe, const FeWriteInfo& info, Comm* comm) {
    const FeModel& m = fe.model;
    const dist::FeShare& sh = fe.share;
    // Past 2^31 nodes or hexes the ids need 64 bits, in the file and through the API.
    const bool wide = sh.globalNodes >= info.wideFrom || sh.globalHexes >= info.wideFrom;
    dist::JoinedModel j(fe, comm, wide, 1);  // Exodus counts nodes from 1
    if (!j.root()) {
        j.serve();
        return 0;
    }
    ExodusLayout L;
    L.nodes = j.nodes;
    L.hexes = j.hexes;
    L.wideFile = L.wideApi = wide;
    L.blocks = j.blocks;
    for (size_t k = 0; k < m.nodeSets.size(); ++k) L.nodeSets.push_back({m.nodeSets[k].id, m.nodeSets[k].name, j.nodeSetCounts[k]});
    for (size_t k = 0; k < m.sideSets.size(); ++k) L.sideSets.push_back({m.sideSets[k].id, m.sideSets[k].name, j.sideSetCounts[k]});

    // The values as writeExodus makes them from a model in memory, to the bit. Prepare
    // calls follow each other, so one set of buffers serves them all.
    std::vector<uint8_t> bytes;
    std::vector<float> floats;
    ExodusArrays arrays;
    arrays.overlap = comm != nullptr;
    arrays.coords = [&](int a, uint64_t b0, uint64_t n, double* out) { j.nodePositions(a, b0, n, out); };
    arrays.plan = [&](const std::vector<DenseChunk>& chunks) { j.plan(chunks); };
    // The ids arrive 1-based in the buffer's own width (both follow `wide`).
    arrays.conn = [&](size_t k, uint64_t b0, uint64_t n, Ints out) {
        j.connectivityRaw(k, b0, n, out.wide ? reinterpret_cast<char*>(out.wide) : reinterpret_cast<char*>(out.narrow));
    };
    arrays.var = [&](size_t k, int var, uint64_t b0, uint64_t n, double* out) {
        if (var == 2) {
            j.scaledJacobians(k, b0, n, floats);
            for (uint64_t i = 0; i < n; ++i) out[i] = double(floats[i]);
            return;
        }
        if (var == 0) j.levels(k, b0, n, bytes);
        else j.templates(k, b0, n, bytes);
        for (uint64_t i = 0; i < n; ++i) out[i] = double(int(bytes[i]));
    };
    arrays.nodeSet = [&](size_t k, uint64_t, uint64_t n, Ints out) {
        const uint64_t* keys = j.nodeSet(k, n);
        for (uint64_t i = 0; i < n; ++i) out.set(i, int64_t(keys[i]) + 1);
    };
    arrays.sideSet = [&](size_t k, uint64_t, uint64_t n, Ints elems, Ints sides) {
        const uint64_t* keys = j.sideSet(k, n);
        for (uint64_t i = 0; i < n; ++i) {
            elems.set(i, int64_t(keys[i] / 8) + 1);
            sides.set(i, exodusSide(int(keys[i] % 8)));
        }
    };
    writeExodusFile(path, L, arrays, info, nullptr);
    j.finish();
    // Off the plan the file is the same, but every window waits for the others' packing.
    if (comm && comm->size() > 1 && !j.readAsPlanned())
        throw InternalError("Exodus: the joined write read its arrays in another order than it planned");
    return j.peakWindowBytes();
}

}  // namespace hexrefine::io
