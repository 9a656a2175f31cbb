#include "io/vtu.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>

#include "io/atomic_file.h"
#include "io/output_file.h"

namespace hexrefine::io {

namespace {

constexpr uint8_t kVtkHexahedron = 12;

// One array of the appended block: its XML description and a writer for its bytes.
struct Block {
    std::string xml;  // attributes except offset
    uint64_t bytes;
    std::function<void(OutputFile&)> write;
};

template <typename T, typename Get>
void writeConverted(OutputFile& f, size_t n, Get get) {
    std::vector<T> buf;
    const size_t chunk = size_t(1) << 18;
    buf.reserve(chunk);
    for (size_t i = 0; i < n; ++i) {
        buf.push_back(get(i));
        if (buf.size() == chunk) {
            f.write(buf.data(), buf.size() * sizeof(T));
            buf.clear();
        }
    }
    f.write(buf.data(), buf.size() * sizeof(T));
}

}  // namespace

void writeVtu(const std::string& path, const HexMesh& m, const BigVector<float>& sj,
              const std::vector<SplitCell>& targets, const Progress& progress, bool wholeDomain) {
    const size_t nn = m.nodes.size(), nh = m.hexes.size();
    if (sj.size() != nh) throw IoError("internal: scaled Jacobians do not match the hexes");
    const bool wide = nn >= (size_t(1) << 31) || 8 * nh >= (size_t(1) << 31);
    const std::string idType = wide ? "Int64" : "Int32";
    const size_t idSize = wide ? 8 : 4;
    const double scale = m.grid.cellSize / double(int64_t(1) << m.unitShift);

    std::vector<Block> field, pts, cells, cellData;
    field.push_back({"type=\"Int64\" Name=\"hexrefine_dims\" NumberOfTuples=\"3\"", 24, [&](OutputFile& f) {
                         f.write(m.grid.dims.data(), 24);
                     }});
    field.push_back({"type=\"Float64\" Name=\"hexrefine_origin\" NumberOfTuples=\"3\"", 24, [&](OutputFile& f) {
                         f.write(m.grid.origin.data(), 24);
                     }});
    field.push_back({"type=\"Float64\" Name=\"hexrefine_cell_size\" NumberOfTuples=\"1\"", 8, [&](OutputFile& f) {
                         f.write(&m.grid.cellSize, 8);
                     }});
    field.push_back({"type=\"Int32\" Name=\"hexrefine_unit_shift\" NumberOfTuples=\"1\"", 4, [&](OutputFile& f) {
                         const int32_t s = m.unitShift;
                         f.write(&s, 4);
                     }});
    field.push_back({"type=\"Int32\" Name=\"hexrefine_whole_domain\" NumberOfTuples=\"1\"", 4, [&](OutputFile& f) {
                         const int32_t w = wholeDomain ? 1 : 0;
                         f.write(&w, 4);
                     }});
    field.push_back({"type=\"Int32\" Name=\"hexrefine_split_cells\" NumberOfComponents=\"4\" NumberOfTuples=\"" +
                         std::to_string(targets.size()) + "\"",
                     targets.size() * 16, [&](OutputFile& f) { f.write(targets.data(), targets.size() * 16); }});
    pts.push_back({"type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\"", nn * 24, [&](OutputFile& f) {
                       writeConverted<double>(f, nn * 3, [&](size_t i) {
                           return m.grid.origin[i % 3] + double(m.nodes[i / 3][int(i % 3)]) * scale;
                       });
                   }});
    cells.push_back({"type=\"" + idType + "\" Name=\"connectivity\"", nh * 8 * idSize, [&](OutputFile& f) {
                         if (!wide) {
                             // uint32 ids below 2^31 are valid Int32: write them as they are.
                             const size_t chunk = size_t(1) << 20;
                             for (size_t h = 0; h < nh; h += chunk) {
                                 const size_t n = std::min(chunk, nh - h);
                                 f.write(m.hexes[h].data(), n * 32);
                                 if (progress) progress(0.2 + 0.6 * double(h + n) / double(nh));
                             }
                         } else {
                             writeConverted<int64_t>(f, nh * 8, [&](size_t i) { return int64_t(m.hexes[i / 8][i % 8]); });
                         }
                     }});
    cells.push_back({"type=\"" + idType + "\" Name=\"offsets\"", nh * idSize, [&](OutputFile& f) {
                         if (wide) writeConverted<int64_t>(f, nh, [](size_t i) { return int64_t(8 * (i + 1)); });
                         else writeConverted<int32_t>(f, nh, [](size_t i) { return int32_t(8 * (i + 1)); });
                     }});
    cells.push_back({"type=\"UInt8\" Name=\"types\"", nh, [&](OutputFile& f) {
                         writeConverted<uint8_t>(f, nh, [](size_t) { return kVtkHexahedron; });
                     }});
    cellData.push_back({"type=\"UInt8\" Name=\"level\"", nh, [&](OutputFile& f) { f.write(m.level.data(), nh); }});
    cellData.push_back({"type=\"UInt8\" Name=\"template\"", nh, [&](OutputFile& f) { f.write(m.origin.data(), nh); }});
    cellData.push_back({"type=\"Float32\" Name=\"scaled_jacobian\"", nh * 4, [&](OutputFile& f) { f.write(sj.data(), nh * 4); }});

    uint64_t offset = 0;
    auto describe = [&](std::vector<Block>& blocks, std::ostringstream& x, const char* indent) {
        for (Block& b : blocks) {
            x << indent << "<DataArray " << b.xml << " format=\"appended\" offset=\"" << offset << "\"/>\n";
            offset += 8 + b.bytes;
        }
    };
    std::ostringstream x;
    x << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
      << "  <UnstructuredGrid>\n    <FieldData>\n";
    describe(field, x, "      ");
    x << "    </FieldData>\n    <Piece NumberOfPoints=\"" << nn << "\" NumberOfCells=\"" << nh << "\">\n"
      << "      <Points>\n";
    describe(pts, x, "        ");
    x << "      </Points>\n      <Cells>\n";
    describe(cells, x, "        ");
    x << "      </Cells>\n      <CellData Scalars=\"scaled_jacobian\">\n";
    describe(cellData, x, "        ");
    x << "      </CellData>\n    </Piece>\n  </UnstructuredGrid>\n  <AppendedData encoding=\"raw\">\n   _";

    OutputFile f(path);
    f.text(x.str());
    for (auto* group : {&field, &pts, &cells, &cellData})
        for (Block& b : *group) {
            f.write(&b.bytes, 8);
            b.write(f);
        }
    f.text("\n  </AppendedData>\n</VTKFile>\n");
    f.close();
    if (progress) progress(1.0);
}

// --- reading -----------------------------------------------------------------------

namespace {

struct ArrayInfo {
    std::string section, name, type, format;
    int components = 1;
    uint64_t offset = 0;
    std::string inlineText;
};

// A whole-number attribute; anything else is a malformed file, not a crash.
int64_t attrInt(const std::string& tag, const std::string& key, int64_t fallback, const std::string& path) {
    const std::string v = [&] {
        const std::string k = " " + key + "=\"";
        const auto p = tag.find(k);
        if (p == std::string::npos) return std::string();
        const auto e = tag.find('"', p + k.size());
        return tag.substr(p + k.size(), e - p - k.size());
    }();
    if (v.empty()) return fallback;
    char* end = nullptr;
    errno = 0;
    const long long x = std::strtoll(v.c_str(), &end, 10);
    if (end != v.c_str() + v.size() || errno == ERANGE || x < 0)
        throw IoError(path + ": attribute " + key + "=\"" + v + "\" is not a count");
    return int64_t(x);
}

std::string attr(const std::string& tag, const std::string& key) {
    const std::string k = " " + key + "=\"";
    const auto p = tag.find(k);
    if (p == std::string::npos) return "";
    const auto e = tag.find('"', p + k.size());
    return tag.substr(p + k.size(), e - p - k.size());
}

size_t typeSize(const std::string& t) {
    if (t == "Int8" || t == "UInt8") return 1;
    if (t == "Int16" || t == "UInt16") return 2;
    if (t == "Int32" || t == "UInt32" || t == "Float32") return 4;
    if (t == "Int64" || t == "UInt64" || t == "Float64") return 8;
    return 0;
}

double readAs(const std::string& t, const uint8_t* p) {
    auto get = [&](auto v) {
        std::memcpy(&v, p, sizeof(v));
        return double(v);
    };
    if (t == "Int8") return get(int8_t());
    if (t == "UInt8") return get(uint8_t());
    if (t == "Int16") return get(int16_t());
    if (t == "UInt16") return get(uint16_t());
    if (t == "Int32") return get(int32_t());
    if (t == "UInt32") return get(uint32_t());
    if (t == "Int64") return get(int64_t());
    if (t == "UInt64") return get(uint64_t());
    if (t == "Float32") return get(float());
    return get(double());
}

std::vector<uint8_t> base64(const std::string& s) {
    std::vector<uint8_t> out;
    uint32_t acc = 0;
    int bits = 0;
    for (char ch : s) {
        int v;
        if (ch >= 'A' && ch <= 'Z') v = ch - 'A';
        else if (ch >= 'a' && ch <= 'z') v = ch - 'a' + 26;
        else if (ch >= '0' && ch <= '9') v = ch - '0' + 52;
        else if (ch == '+') v = 62;
        else if (ch == '/') v = 63;
        else continue;
        acc = (acc << 6) | uint32_t(v);
        bits += 6;
        if (bits >= 8) {
            bits -= 8;
            out.push_back(uint8_t(acc >> bits));
        }
    }
    return out;
}

}  // namespace

VtuContents readVtu(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError("cannot open " + path + ": " + std::strerror(errno));
    std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (data.find("<VTKFile") == std::string::npos || data.find("UnstructuredGrid") == std::string::npos)
        throw IoError(path + " is not a VTK XML unstructured grid (.vtu) file");
    if (data.find("compressor=") != std::string::npos)
        throw IoError(path + " is compressed; write it uncompressed (hexrefine writes raw binary)");
    const bool header64 = data.find("header_type=\"UInt64\"") != std::string::npos;
    const auto appendedTag = data.find("<AppendedData");
    size_t appendedStart = std::string::npos;
    if (appendedTag != std::string::npos) {
        appendedStart = data.find('_', data.find('>', appendedTag));
        if (appendedStart == std::string::npos) throw IoError(path + ": malformed AppendedData");
        ++appendedStart;
    }
    const size_t xmlEnd = appendedTag == std::string::npos ? data.size() : appendedTag;

    std::vector<ArrayInfo> arrays;
    std::string section;
    int64_t numPoints = -1, numCells = -1;
    for (size_t p = data.find('<'); p < xmlEnd; p = data.find('<', p + 1)) {
        const size_t e = data.find('>', p);
        if (e == std::string::npos) throw IoError(path + " is cut off (unterminated XML tag)");
        const std::string tag = data.substr(p, e - p + 1);
        if (tag.rfind("<Piece", 0) == 0) {
            numPoints = attrInt(tag, "NumberOfPoints", -1, path);
            numCells = attrInt(tag, "NumberOfCells", -1, path);
        }
        for (const char* s : {"Points", "Cells", "CellData", "PointData", "FieldData"}) {
            if (tag == std::string("<") + s + ">" || tag.rfind(std::string("<") + s + " ", 0) == 0) section = s;
        }
        if (tag.rfind("<DataArray", 0) == 0) {
            ArrayInfo a;
            a.section = section;
            a.name = attr(tag, "Name");
            a.type = attr(tag, "type");
            a.format = attr(tag, "format");
            const std::string nc = attr(tag, "NumberOfComponents");
            a.components = int(std::min<int64_t>(attrInt(tag, "NumberOfComponents", 1, path), 64));
            if (a.format == "appended") a.offset = uint64_t(attrInt(tag, "offset", 0, path));
            else if (tag[tag.size() - 2] != '/') {
                const size_t close = data.find("</DataArray>", e);
                if (close == std::string::npos) throw IoError(path + " is cut off inside a DataArray");
                a.inlineText = data.substr(e + 1, close - e - 1);
            }
            if (!typeSize(a.type)) throw IoError(path + ": unsupported array type '" + a.type + "'");
            arrays.push_back(a);
        }
    }
    if (numPoints < 0 || numCells < 0) throw IoError(path + ": no <Piece> with point and cell counts");

    // Values of an array as doubles.
    auto values = [&](const ArrayInfo& a) {
        const size_t ts = typeSize(a.type);
        std::vector<double> out;
        if (a.format == "ascii") {
            std::istringstream s(a.inlineText);
            double v;
            while (s >> v) out.push_back(v);
            return out;
        }
        std::vector<uint8_t> raw;
        const uint8_t* bytes = nullptr;
        uint64_t n = 0;
        if (a.format == "appended") {
            if (appendedStart == std::string::npos) throw IoError(path + ": appended array without AppendedData");
            const size_t hs = header64 ? 8 : 4;
            if (a.offset > data.size() - appendedStart || hs > data.size() - appendedStart - a.offset)
                throw IoError(path + " is cut off (array '" + a.name + "')");
            const size_t at = appendedStart + a.offset;
            if (header64) std::memcpy(&n, data.data() + at, 8);
            else {
                uint32_t n32;
                std::memcpy(&n32, data.data() + at, 4);
                n = n32;
            }
            if (n > data.size() - at - hs) throw IoError(path + " is cut off (array '" + a.name + "')");
            bytes = reinterpret_cast<const uint8_t*>(data.data() + at + hs);
        } else {
            raw = base64(a.inlineText);
            const size_t hs = header64 ? 8 : 4;
            if (raw.size() < hs) throw IoError(path + ": bad inline binary array '" + a.name + "'");
            if (header64) std::memcpy(&n, raw.data(), 8);
            else {
                uint32_t n32;
                std::memcpy(&n32, raw.data(), 4);
                n = n32;
            }
            if (raw.size() < hs + n) throw IoError(path + " is cut off (array '" + a.name + "')");
            bytes = raw.data() + hs;
        }
        out.resize(n / ts);
        for (size_t i = 0; i < out.size(); ++i) out[i] = readAs(a.type, bytes + i * ts);
        return out;
    };
    auto find = [&](const std::string& sec, const std::string& name) -> const ArrayInfo* {
        for (const ArrayInfo& a : arrays)
            if (a.section == sec && (name.empty() || a.name == name)) return &a;
        return nullptr;
    };

    VtuContents out;
    HexMesh& m = out.mesh;
    const ArrayInfo* pts = find("Points", "");
    const ArrayInfo* conn = find("Cells", "connectivity");
    const ArrayInfo* types = find("Cells", "types");
    if (!pts || !conn || !types) throw IoError(path + ": missing points, connectivity or cell types");
    const std::vector<double> P = values(*pts);
    const std::vector<double> C = values(*conn);
    const std::vector<double> T = values(*types);
    if (int64_t(P.size()) != 3 * numPoints) throw IoError(path + ": point array has the wrong length");
    if (int64_t(T.size()) != numCells) throw IoError(path + ": cell type array has the wrong length");
    for (double t : T)
        if (int(t) != kVtkHexahedron) throw IoError(path + ": contains non-hexahedral cells; check handles hex meshes");
    if (int64_t(C.size()) != 8 * numCells) throw IoError(path + ": connectivity has the wrong length for hexahedra");

    // The lattice: hexrefine's own, or a fine one over the bounding box.
    if (const ArrayInfo* d = find("FieldData", "hexrefine_dims")) {
        // hexrefine's own grid: every array present, of the right length, in range.
        auto field = [&](const char* name, size_t n) {
            const ArrayInfo* a = find("FieldData", name);
            if (!a) throw IoError(path + ": has hexrefine_dims but no " + name + " (a damaged hexrefine file)");
            std::vector<double> v = values(*a);
            if (v.size() < n) throw IoError(path + ": " + name + " is too short");
            for (double x : v)
                if (!std::isfinite(x)) throw IoError(path + ": " + name + " holds a non-finite value");
            return v;
        };
        const auto dims = field("hexrefine_dims", 3);
        const auto org = field("hexrefine_origin", 3);
        const auto cs = field("hexrefine_cell_size", 1);
        const auto sh = field("hexrefine_unit_shift", 1);
        (void)d;
        for (int a = 0; a < 3; ++a) {
            if (dims[size_t(a)] < 1 || dims[size_t(a)] >= double(1 << 30) || dims[size_t(a)] != std::floor(dims[size_t(a)]))
                throw IoError(path + ": hexrefine_dims out of range");
            m.grid.dims[size_t(a)] = int64_t(dims[size_t(a)]);
            m.grid.origin[size_t(a)] = org[size_t(a)];
        }
        if (!(cs[0] > 0)) throw IoError(path + ": hexrefine_cell_size must be positive");
        if (sh[0] < 0 || sh[0] > 50 || sh[0] != std::floor(sh[0])) throw IoError(path + ": hexrefine_unit_shift out of range");
        m.grid.cellSize = cs[0];
        m.unitShift = int(sh[0]);
        out.hexrefineGrid = true;
        const ArrayInfo* whole = find("FieldData", "hexrefine_whole_domain");
        if (whole) {
            const auto w = values(*whole);
            out.wholeDomain = w.empty() || w[0] != 0;
        } else {
            out.wholeDomain = true;
        }
        if (const ArrayInfo* t = find("FieldData", "hexrefine_split_cells")) {
            const auto tv = values(*t);
            for (size_t i = 0; i + 3 < tv.size(); i += 4) {
                for (size_t k = 0; k < 4; ++k)
                    if (!(tv[i + k] >= 0 && tv[i + k] < double(INT32_MAX)))
                        throw IoError(path + ": recorded split cell out of range");
                const SplitCell c = {int32_t(tv[i]), int32_t(tv[i + 1]), int32_t(tv[i + 2]), int32_t(tv[i + 3])};
                if (c[0] < 0 || c[0] > 30) throw IoError(path + ": recorded split cell has a bad level");
                for (int a = 0; a < 3; ++a)
                    if (c[size_t(a) + 1] < 0 || c[size_t(a) + 1] >= (m.grid.dims[size_t(a)] << c[0]))
                        throw IoError(path + ": recorded split cell outside the grid");
                out.targets.push_back(c);
            }
            out.hasTargets = true;
        }
    } else {
        double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
        for (size_t i = 0; i < P.size(); ++i) {
            lo[i % 3] = std::min(lo[i % 3], P[i]);
            hi[i % 3] = std::max(hi[i % 3], P[i]);
        }
        double ext = 0;
        for (int a = 0; a < 3; ++a) ext = std::max(ext, hi[a] - lo[a]);
        m.grid.cellSize = ext > 0 ? ext : 1.0;
        m.grid.dims = {1, 1, 1};
        for (int a = 0; a < 3; ++a) m.grid.origin[size_t(a)] = lo[a];
        m.unitShift = 40;
    }
    const double inv = double(int64_t(1) << m.unitShift) / m.grid.cellSize;
    m.nodes.resize(size_t(numPoints));
    for (int64_t n = 0; n < numPoints; ++n)
        for (int a = 0; a < 3; ++a) {
            const double u = (P[size_t(3 * n + a)] - m.grid.origin[size_t(a)]) * inv;
            const double r = std::nearbyint(u);
            if (!(std::abs(r) < 4e18)) throw IoError(path + ": point " + std::to_string(n) + " lies far outside the grid");
            out.maxSnapError = std::max(out.maxSnapError, std::abs(u - r) / double(int64_t(1) << m.unitShift));
            m.nodes[size_t(n)][a] = int64_t(r);
        }
    m.hexes.resize(size_t(numCells));
    for (int64_t h = 0; h < numCells; ++h)
        for (int v = 0; v < 8; ++v) {
            const double id = C[size_t(8 * h + v)];
            if (id < 0 || id >= double(numPoints)) throw IoError(path + ": connectivity refers to a missing point");
            m.hexes[size_t(h)][size_t(v)] = uint32_t(id);
        }
    m.level.assign(size_t(numCells), 0);
    m.origin.assign(size_t(numCells), HexOrigin::Base);
    if (const ArrayInfo* a = find("CellData", "level")) {
        const auto v = values(*a);
        for (size_t i = 0; i < v.size() && i < m.level.size(); ++i) m.level[i] = uint8_t(v[i]);
    }
    if (const ArrayInfo* a = find("CellData", "template")) {
        const auto v = values(*a);
        for (size_t i = 0; i < v.size() && i < m.origin.size(); ++i) m.origin[i] = HexOrigin(uint8_t(v[i]));
    }
    if (const ArrayInfo* a = find("CellData", "scaled_jacobian")) {
        const auto v = values(*a);
        if (int64_t(v.size()) == numCells) out.scaledJacobian.assign(v.begin(), v.end());
    }
    return out;
}

}  // namespace hexrefine::io
