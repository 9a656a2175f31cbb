// `hexrefine check` on good and broken .vtu files, through the real binary: what VTK and
// meshio write is read, and every damaged or non-conformal file gets exit 1 (a check
// failed) or 2 (unreadable, with a message naming the problem), never "check passed".
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <cstring>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "tests/cli_fixture.h"
#include "tests/test_files.h"

namespace {

using hexrefine::testing::Cli;
using hexrefine::testing::readFile;
using hexrefine::testing::Result;
using hexrefine::testing::writeFile;

const std::string kData = std::string(HEXREFINE_SOURCE_DIR) + "/tests/data/vtk/";

// The first byte of an appended array's values in a hexrefine .vtu (raw, UInt64 headers).
size_t arrayData(const std::string& file, const std::string& name) {
    const size_t tag = file.find("Name=\"" + name + "\"");
    EXPECT_NE(tag, std::string::npos) << name;
    const size_t off = file.find("offset=\"", tag) + 8;
    const size_t start = file.find('_', file.find("<AppendedData")) + 1;
    return start + size_t(std::stoull(file.substr(off))) + 8;
}

template <typename T>
void put(std::string& file, size_t at, T v) {
    std::memcpy(&file[at], &v, sizeof(T));
}
template <typename T>
T get(const std::string& file, size_t at) {
    T v;
    std::memcpy(&v, &file[at], sizeof(T));
    return v;
}

// An ascii .vtu on hexrefine's lattice (base cell 1, 2^21 units, one level) of the given
// boxes (corner and size in units, level, template), with hexrefine's field data: base
// cell 0 is to be split.
struct LatticeBox {
    std::array<int64_t, 3> lo;
    int64_t size;
    int level, origin;
};
std::string latticeVtu(std::array<int64_t, 3> dims, bool whole, const std::vector<LatticeBox>& boxes) {
    const int shift = 21;
    const int corner[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
    std::map<std::array<int64_t, 3>, size_t> ids;
    std::vector<std::array<int64_t, 3>> keys;
    std::ostringstream conn, offsets, types, level, origin, sj, pts;
    for (size_t h = 0; h < boxes.size(); ++h) {
        for (const auto& c : corner) {
            std::array<int64_t, 3> k;
            for (int a = 0; a < 3; ++a) k[a] = boxes[h].lo[a] + c[a] * boxes[h].size;
            auto it = ids.emplace(k, keys.size()).first;
            if (it->second == keys.size()) keys.push_back(k);
            conn << it->second << " ";
        }
        offsets << 8 * (h + 1) << " ";
        types << "12 ";
        level << boxes[h].level << " ";
        origin << boxes[h].origin << " ";
        sj << "1 ";
    }
    pts.precision(17);
    for (const auto& k : keys) pts << double(k[0]) / (1 << shift) << " " << double(k[1]) / (1 << shift) << " "
                                   << double(k[2]) / (1 << shift) << "\n";
    auto array = [](const char* type, const char* name, const std::string& body, const char* more = "") {
        return std::string("<DataArray type=\"") + type + "\" Name=\"" + name + "\" format=\"ascii\"" + more + ">" +
               body + "</DataArray>\n";
    };
    std::ostringstream o;
    o << "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\">\n"
      << "<UnstructuredGrid>\n<FieldData>\n"
      << array("Int64", "hexrefine_dims", std::to_string(dims[0]) + " " + std::to_string(dims[1]) + " " +
                                              std::to_string(dims[2]),
               " NumberOfTuples=\"3\"")
      << array("Float64", "hexrefine_origin", "0 0 0", " NumberOfTuples=\"3\"")
      << array("Float64", "hexrefine_cell_size", "1", " NumberOfTuples=\"1\"")
      << array("Int32", "hexrefine_unit_shift", std::to_string(shift), " NumberOfTuples=\"1\"")
      << array("Int32", "hexrefine_whole_domain", whole ? "1" : "0", " NumberOfTuples=\"1\"")
      << array("Int32", "hexrefine_split_cells", "0 0 0 0", " NumberOfComponents=\"4\" NumberOfTuples=\"1\"")
      << "</FieldData>\n<Piece NumberOfPoints=\"" << keys.size() << "\" NumberOfCells=\"" << boxes.size() << "\">\n"
      << "<Points>\n" << array("Float64", "Points", pts.str(), " NumberOfComponents=\"3\"") << "</Points>\n"
      << "<Cells>\n" << array("Int32", "connectivity", conn.str()) << array("Int32", "offsets", offsets.str())
      << array("UInt8", "types", types.str()) << "</Cells>\n<CellData>\n" << array("UInt8", "level", level.str())
      << array("UInt8", "template", origin.str()) << array("Float32", "scaled_jacobian", sj.str())
      << "</CellData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
    return o.str();
}

// Base cell 0 split 1-to-8 into uniform level-1 children; base cell 1 (at x = 1) whole.
std::vector<LatticeBox> splitBesideWhole(bool splitBoth) {
    const int64_t F = int64_t(1) << 21, h = F / 2;
    std::vector<LatticeBox> b;
    for (int64_t cell = 0; cell < 2; ++cell) {
        if (cell == 1 && !splitBoth) {
            b.push_back({{F, 0, 0}, F, 0, 0});
            continue;
        }
        for (int c = 0; c < 8; ++c) b.push_back({{cell * F + (c & 1) * h, (c >> 1 & 1) * h, (c >> 2 & 1) * h}, h, 1, 1});
    }
    return b;
}

class Check : public Cli {
protected:
    // A small hexrefine mesh with transitions: 404 hexes, raw appended data.
    std::string hexrefineMesh() {
        const Result r = run("refine --dims 4,4,4 --refine-box 1,1,1:2,2,2=1 -q -o " + path("m.vtu"));
        EXPECT_EQ(r.status, 0) << r.err;
        const std::string m = readFile(path("m.vtu"));
        std::remove(path("m.vtu").c_str());
        return m;
    }
    // Exit 1, the reason in the verdict, never "check passed".
    void expectFails(const std::string& bytes, const std::string& reason) {
        writeFile(path("bad.vtu"), bytes);
        const Result r = run("check " + path("bad.vtu"));
        EXPECT_EQ(r.status, 1) << r.out << r.err;
        EXPECT_NE(r.out.find(reason), std::string::npos) << r.out;
        EXPECT_NE(r.out.find("check FAILED"), std::string::npos) << r.out;
        EXPECT_EQ(r.out.find("check passed"), std::string::npos) << r.out;
        std::remove(path("bad.vtu").c_str());
    }
    void expectUnreadable(const std::string& bytes, const std::string& message) {
        writeFile(path("bad.vtu"), bytes);
        expectRefused("check " + path("bad.vtu"), message);
        std::remove(path("bad.vtu").c_str());
    }
};

}  // namespace

TEST_F(Check, ReadsWhatVtkAndMeshioWrite) {
    // The same 3x2x2 block with VTK's own scaled Jacobians (vtkMeshQuality), written by
    // VTK 9.1 by default (appended base64, zlib, UInt32 headers), with UInt64 headers,
    // appended raw, inline binary, ascii, big-endian uncompressed; and by meshio.
    for (const char* f : {"block_default", "block_uint64", "block_raw", "block_binary", "block_ascii",
                          "block_big_endian", "block_meshio"}) {
        const Result r = run("check " + kData + f + ".vtu");
        EXPECT_EQ(r.status, 0) << f << "\n" << r.out << r.err;
        EXPECT_NE(r.out.find("hexes 12, nodes 36"), std::string::npos) << f << "\n" << r.out;
        EXPECT_NE(r.out.find("cell fields: ok (stored scaled_jacobian differs on 0 hexes)"), std::string::npos)
            << f << "\n" << r.out;
        EXPECT_NE(r.out.find("volume: 12 "), std::string::npos) << f << "\n" << r.out;
        EXPECT_NE(r.out.find("check passed"), std::string::npos) << f;
    }
    // An image's cells through vtkAppendFilter: voxels, read as hexahedra.
    const Result v = run("check " + kData + "voxels.vtu");
    EXPECT_EQ(v.status, 0) << v.out << v.err;
    EXPECT_NE(v.out.find("hexes 2, nodes 12"), std::string::npos) << v.out;
    // What it cannot read it says, with what to do.
    expectRefused("check " + kData + "block_lz4.vtu", "is compressed with vtkLZ4DataCompressor; hexrefine reads zlib");
}

TEST_F(Check, ReadsHexrefineFilesRewrittenByVtk) {
    // `refine --dims 5,2,2 --refine-box 0,0,0:1,1,1=1` read and written again by VTK with
    // default settings: the field data survives, so it is checked as hexrefine's, exactly.
    const Result c = run("check " + kData + "hexrefine_by_vtk.vtu");
    EXPECT_EQ(c.status, 0) << c.out << c.err;
    EXPECT_NE(c.out.find(": hexrefine mesh\n"), std::string::npos) << c.out;
    EXPECT_NE(c.out.find("cell fields: ok (stored scaled_jacobian differs on 0 hexes, level/template inconsistent on 0"),
              std::string::npos)
        << c.out;
    EXPECT_NE(c.out.find("coverage: ok"), std::string::npos) << c.out;
    EXPECT_NE(c.out.find("volume: ok (20 of 20)"), std::string::npos) << c.out;
}

TEST_F(Check, FindsHangingNodesWithoutADomainBox) {
    // A foreign file (VTK) and one on hexrefine's lattice recorded as a kept part: no box
    // tells which faces may be open, yet the split beside the whole cell is found.
    const Result f = run("check " + kData + "hanging.vtu");
    EXPECT_EQ(f.status, 1) << f.out << f.err;
    EXPECT_NE(f.out.find("faces with hanging nodes 5"), std::string::npos) << f.out;
    EXPECT_NE(f.out.find("lies on an edge of the -x face of hex 8 (a hanging node"), std::string::npos) << f.out;
    expectFails(latticeVtu({2, 1, 1}, false, splitBesideWhole(false)), "faces with hanging nodes 5");
    expectFails(latticeVtu({2, 1, 1}, true, splitBesideWhole(false)), "faces with hanging nodes 5");
    // Both cells split: conformal, a part and the whole grid.
    for (bool whole : {false, true}) {
        writeFile(path("ok.vtu"), latticeVtu({2, 1, 1}, whole, splitBesideWhole(true)));
        const Result r = run("check " + path("ok.vtu"));
        EXPECT_EQ(r.status, 0) << r.out << r.err;
    }
}

TEST_F(Check, FindsAnInvertedHex) {
    const Result f = run("check " + kData + "inverted.vtu");
    EXPECT_EQ(f.status, 1) << f.out << f.err;
    EXPECT_NE(f.out.find("hex 1 is inverted"), std::string::npos) << f.out;
    // In a hexrefine file: a hex's top and bottom swapped.
    std::string m = hexrefineMesh();
    const size_t conn = arrayData(m, "connectivity") + 32 * 200;
    std::string hex = m.substr(conn, 32);
    m.replace(conn, 16, hex.substr(16, 16));
    m.replace(conn + 16, 16, hex.substr(0, 16));
    expectFails(m, "hex 200 is inverted");
}

TEST_F(Check, ReadsTheOffsets) {
    // offsets[9] = 79: VTK would read a 7-node cell and a 9-node cell.
    std::string m = hexrefineMesh();
    const size_t off = arrayData(m, "offsets");
    ASSERT_EQ(get<int32_t>(m, off + 4 * 9), 80);
    put<int32_t>(m, off + 4 * 9, 79);
    expectUnreadable(m, "offsets[9] is 79, not 80: hexahedra have 8 nodes each");
}

TEST_F(Check, ComparesTheStoredCellFields) {
    const std::string m = hexrefineMesh();
    {
        std::string b = m;
        put<float>(b, arrayData(b, "scaled_jacobian") + 4 * 123, -0.5f);
        expectFails(b, "hex 123 at");
        expectFails(b, "has a stored scaled Jacobian of -0.5, but its shape gives");
    }
    {
        // The last bit of a stored value: hexrefine's are exact.
        std::string b = m;
        const size_t at = arrayData(b, "scaled_jacobian") + 4 * 5;
        put<float>(b, at, std::nextafter(get<float>(b, at), 2.0f));
        expectFails(b, "stored scaled_jacobian differs on 1 hexes");
    }
    {
        std::string b = m;
        const size_t at = arrayData(b, "level") + 300;
        b[at] = char(b[at] + 1);
        expectFails(b, "level/template inconsistent on 1 hexes");
    }
    {
        std::string b = m;
        const size_t at = arrayData(b, "template") + 300;
        b[at] = char(9);
        expectFails(b, "its template value is not a template");
    }
    {
        // A point moved by its last bit: no longer where its lattice key puts it.
        std::string b = m;
        const size_t at = arrayData(b, "Points") + 8 * 100;
        put<double>(b, at, std::nextafter(get<double>(b, at), 1e9));
        expectFails(b, "nodes off the recorded lattice: 1 points");
    }
}

TEST_F(Check, RefusesCutOffFiles) {
    const std::string m = hexrefineMesh();
    // The closing tags gone: every array is intact, but the file was cut.
    expectUnreadable(m.substr(0, m.rfind("</VTKFile>")), "is cut off: it does not end with </AppendedData>");
    expectUnreadable(m.substr(0, m.rfind("</AppendedData>")), "is cut off");
    for (double f : {0.05, 0.3, 0.5, 0.7, 0.95, 0.9999}) expectUnreadable(m.substr(0, size_t(f * double(m.size()))), "cut off");
    // An ascii file without </VTKFile>, or with a tag never closed.
    const std::string ascii = readFile(kData + "block_ascii.vtu");
    expectUnreadable(ascii.substr(0, ascii.rfind("</VTKFile>")), "<VTKFile> is never closed");
    std::string unclosed = ascii;
    unclosed.erase(unclosed.find("</Points>"), 9);
    expectUnreadable(unclosed, "where </Points> belongs");
    // A base64 array cut short, a zlib block damaged.
    std::string b64 = readFile(kData + "block_default.vtu");
    const size_t data = b64.find('_', b64.find("<AppendedData")) + 1;
    expectUnreadable(b64.substr(0, data + 40) + "\n  </AppendedData>\n</VTKFile>\n", "is cut off");
    b64[data + 40] = b64[data + 40] == 'A' ? 'B' : 'A';
    expectUnreadable(b64, "does not decompress");
}

TEST_F(Check, FlippedBytesNeverPass) {
    // Every 89th byte of a small hexrefine file inverted in turn (the exhaustive run is
    // test_io's): the verdict is a failure or a refusal, never a pass.
    const Result made = run("refine --dims 2,1,1 --refine-box 0,0,0:1,1,1=1 -q -o " + path("m.vtu"));
    ASSERT_EQ(made.status, 0) << made.err;
    const std::string m = readFile(path("m.vtu"));
    std::remove(path("m.vtu").c_str());
    // Not read: the declaration, the file version, the points' name and which cell array
    // is the active scalar (metadata that does not change the mesh).
    const size_t from = m.find("<UnstructuredGrid>");
    auto inValue = [&](size_t i, const std::string& value) {  // i within this attribute value
        const size_t b = m.find(value);
        return i >= b && i < b + value.size();
    };
    int failed = 0, refused = 0;
    for (size_t i = from; i < m.size(); i += 89) {
        if (inValue(i, "\"scaled_jacobian\">") || inValue(i, "\"Points\"")) continue;
        std::string b = m;
        b[i] = char(~b[i]);
        writeFile(path("flip.vtu"), b);
        const Result r = run("check " + path("flip.vtu"));
        ASSERT_TRUE(r.status == 1 || r.status == 2) << "byte " << i << ": " << r.status << "\n" << r.out << r.err;
        EXPECT_EQ(r.out.find("check passed"), std::string::npos) << "byte " << i;
        (r.status == 1 ? failed : refused)++;
    }
    EXPECT_GT(failed, 5);
    EXPECT_GT(refused, 5);
}

TEST_F(Check, ValidationIsTheSameForAnyThreadCount) {
    // `refine --validate`: the verdict printed and the one in the report, to the last
    // digit of the volume, for 1 and 8 threads (test_validate runs 1, 2, 3 and 8).
    const std::string targets = std::string(HEXREFINE_SOURCE_DIR) + "/examples/data/ball_targets.vdb";
    std::string printed, reported;
    for (const char* t : {"1", "8"}) {
        const Result r = run("refine --dims 32,32,32 --target-levels " + targets + " --threads " + t +
                             " --validate -q -o " + path("m.vtu") + " --report " + path("r.json"));
        ASSERT_EQ(r.status, 0) << r.err;
        const std::string json = readFile(path("r.json"));
        const size_t v = json.rfind("\"validation\"");  // the verdict, after the timings
        ASSERT_NE(v, std::string::npos);
        EXPECT_NE(r.out.find("volume: ok (32768 of 32768)"), std::string::npos) << r.out;
        if (printed.empty()) {
            printed = r.out, reported = json.substr(v);
            continue;
        }
        EXPECT_EQ(r.out, printed) << t << " threads";
        EXPECT_EQ(json.substr(v), reported) << t << " threads";
    }
}
