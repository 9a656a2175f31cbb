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

#include <zlib.h>

#include "core/units.h"
#include "dist/joined_model.h"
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

namespace {

// The file's shape and the writers of its mesh-sized arrays (the mesh in memory, or the
// ranks' pieces); the header, field data, offsets and types follow from the shape.
struct VtuLayout {
    GridSpec grid;
    int unitShift = 0;
    uint64_t nodes = 0, hexes = 0;
    bool wholeDomain = true;
};
struct VtuArrays {
    // points: 3 Float64 per node; connectivity: 8 ids per hex, Int32 unless `wide`; then
    // per hex its level, template (UInt8) and scaled Jacobian (Float32).
    std::function<void(OutputFile&, bool wide)> points, connectivity;
    std::function<void(OutputFile&)> level, templ, sj;
};

void writeVtuFile(const std::string& path, const VtuLayout& L, const VtuArrays& arrays,
                  const std::vector<SplitCell>& targets, const VtuGlobalIds* ids) {
    const uint64_t nn = L.nodes, nh = L.hexes;
    const bool wide = nn >= (uint64_t(1) << 31) || 8 * nh >= (uint64_t(1) << 31);
    const std::string idType = wide ? "Int64" : "Int32";
    const size_t idSize = wide ? 8 : 4;
    const GridSpec& grid = L.grid;

    std::vector<Block> field, pts, cells, cellData, pointData;
    field.push_back({"type=\"Int64\" Name=\"hexrefine_dims\" NumberOfTuples=\"3\"", 24, [&](OutputFile& f) {
                         f.write(grid.dims.data(), 24);
                     }});
    field.push_back({"type=\"Float64\" Name=\"hexrefine_origin\" NumberOfTuples=\"3\"", 24, [&](OutputFile& f) {
                         f.write(grid.origin.data(), 24);
                     }});
    field.push_back({"type=\"Float64\" Name=\"hexrefine_cell_size\" NumberOfTuples=\"1\"", 8, [&](OutputFile& f) {
                         f.write(&grid.cellSize, 8);
                     }});
    field.push_back({"type=\"Int32\" Name=\"hexrefine_unit_shift\" NumberOfTuples=\"1\"", 4, [&](OutputFile& f) {
                         const int32_t s = L.unitShift;
                         f.write(&s, 4);
                     }});
    field.push_back({"type=\"Int32\" Name=\"hexrefine_whole_domain\" NumberOfTuples=\"1\"", 4, [&](OutputFile& f) {
                         const int32_t w = L.wholeDomain ? 1 : 0;
                         f.write(&w, 4);
                     }});
    field.push_back({"type=\"Int32\" Name=\"hexrefine_split_cells\" NumberOfComponents=\"4\" NumberOfTuples=\"" +
                         std::to_string(targets.size()) + "\"",
                     targets.size() * 16, [&](OutputFile& f) { f.write(targets.data(), targets.size() * 16); }});
    pts.push_back({"type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\"", nn * 24,
                   [&](OutputFile& f) { arrays.points(f, wide); }});
    cells.push_back({"type=\"" + idType + "\" Name=\"connectivity\"", nh * 8 * idSize,
                     [&](OutputFile& f) { arrays.connectivity(f, wide); }});
    cells.push_back({"type=\"" + idType + "\" Name=\"offsets\"", nh * idSize, [&](OutputFile& f) {
                         if (wide) writeConverted<int64_t>(f, nh, [](size_t i) { return int64_t(8 * (i + 1)); });
                         else writeConverted<int32_t>(f, nh, [](size_t i) { return int32_t(8 * (i + 1)); });
                     }});
    cells.push_back({"type=\"UInt8\" Name=\"types\"", nh, [&](OutputFile& f) {
                         writeConverted<uint8_t>(f, nh, [](size_t) { return kVtkHexahedron; });
                     }});
    cellData.push_back({"type=\"UInt8\" Name=\"level\"", nh, arrays.level});
    cellData.push_back({"type=\"UInt8\" Name=\"template\"", nh, arrays.templ});
    cellData.push_back({"type=\"Float32\" Name=\"scaled_jacobian\"", nh * 4, arrays.sj});
    if (ids) {
        if (ids->nodes->size() != nn || ids->hexes->size() != nh)
            throw IoError("internal: global ids do not match the piece");
        cellData.push_back({"type=\"Int64\" Name=\"GlobalCellId\"", nh * 8,
                            [&](OutputFile& f) { f.write(ids->hexes->data(), nh * 8); }});
        pointData.push_back({"type=\"Int64\" Name=\"GlobalNodeId\"", nn * 8,
                             [&](OutputFile& f) { f.write(ids->nodes->data(), nn * 8); }});
    }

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
    x << "    </FieldData>\n    <Piece NumberOfPoints=\"" << nn << "\" NumberOfCells=\"" << nh << "\">\n";
    if (!pointData.empty()) {
        x << "      <PointData>\n";
        describe(pointData, x, "        ");
        x << "      </PointData>\n";
    }
    x << "      <Points>\n";
    describe(pts, x, "        ");
    x << "      </Points>\n      <Cells>\n";
    describe(cells, x, "        ");
    x << "      </Cells>\n      <CellData Scalars=\"scaled_jacobian\">\n";
    describe(cellData, x, "        ");
    x << "      </CellData>\n    </Piece>\n  </UnstructuredGrid>\n  <AppendedData encoding=\"raw\">\n   _";

    OutputFile f(path);
    f.text(x.str());
    for (auto* group : {&field, &pointData, &pts, &cells, &cellData})
        for (Block& b : *group) {
            f.write(&b.bytes, 8);
            b.write(f);
        }
    f.text("\n  </AppendedData>\n</VTKFile>\n");
    f.close();
}

}  // namespace

void writeVtu(const std::string& path, const HexMesh& m, const BigVector<float>& sj,
              const std::vector<SplitCell>& targets, const Progress& progress, bool wholeDomain,
              const VtuGlobalIds* ids) {
    const size_t nn = m.nodes.size(), nh = m.hexes.size();
    if (sj.size() != nh) throw IoError("internal: scaled Jacobians do not match the hexes");
    const double scale = m.grid.cellSize / double(int64_t(1) << m.unitShift);
    VtuArrays a;
    a.points = [&](OutputFile& f, bool) {
        writeConverted<double>(f, nn * 3, [&](size_t i) {
            return m.grid.origin[i % 3] + double(m.nodes[i / 3][int(i % 3)]) * scale;
        });
    };
    a.connectivity = [&](OutputFile& f, bool wide) {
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
    };
    a.level = [&](OutputFile& f) { f.write(m.level.data(), nh); };
    a.templ = [&](OutputFile& f) { f.write(m.origin.data(), nh); };
    a.sj = [&](OutputFile& f) { f.write(sj.data(), nh * 4); };
    writeVtuFile(path, VtuLayout{m.grid, m.unitShift, nn, nh, wholeDomain}, a, targets, ids);
    if (progress) progress(1.0);
}

int64_t writeVtuJoined(const std::string& path, const dist::FePiece& piece, const std::vector<SplitCell>& targets,
                       bool wholeDomain, Comm* comm, uint64_t windowItems) {
    const dist::FeShare& sh = piece.share;
    // Node ids travel in 64 bits only when they need them.
    dist::JoinedModel j(piece, comm, sh.globalNodes >= (int64_t(1) << 31));
    if (!j.root()) {
        j.serve();
        return 0;
    }
    const uint64_t window = std::max<uint64_t>(1, windowItems);
    std::vector<int64_t> ints;
    std::vector<double> xyz[3];
    std::vector<uint8_t> bytes;
    std::vector<float> floats;
    VtuArrays a;
    a.points = [&](OutputFile& f, bool) {
        std::vector<double> out;
        dist::forEachWindow(uint64_t(j.nodes), window, [&](uint64_t b0, uint64_t n) {
            for (int k = 0; k < 3; ++k) j.nodePositions(k, b0, n, xyz[k]);
            out.resize(n * 3);
            for (uint64_t i = 0; i < n * 3; ++i) out[i] = xyz[i % 3][i / 3];
            f.write(out.data(), out.size() * sizeof(double));
        });
    };
    // Every block's hexes in turn, window by window: the whole model's order.
    auto perBlock = [&](const std::function<void(size_t, uint64_t, uint64_t)>& fn) {
        for (size_t k = 0; k < j.blocks.size(); ++k)
            dist::forEachWindow(j.blocks[k].count, window, [&](uint64_t b0, uint64_t n) { fn(k, b0, n); });
    };
    a.connectivity = [&](OutputFile& f, bool wide) {
        std::vector<int32_t> narrow;
        perBlock([&](size_t k, uint64_t b0, uint64_t n) {
            j.connectivity(k, b0, n, ints);
            if (wide) {
                f.write(ints.data(), ints.size() * sizeof(int64_t));
                return;
            }
            narrow.assign(ints.begin(), ints.end());
            f.write(narrow.data(), narrow.size() * sizeof(int32_t));
        });
    };
    a.level = [&](OutputFile& f) {
        perBlock([&](size_t k, uint64_t b0, uint64_t n) {
            j.levels(k, b0, n, bytes);
            f.write(bytes.data(), n);
        });
    };
    a.templ = [&](OutputFile& f) {
        perBlock([&](size_t k, uint64_t b0, uint64_t n) {
            j.templates(k, b0, n, bytes);
            f.write(bytes.data(), n);
        });
    };
    a.sj = [&](OutputFile& f) {
        perBlock([&](size_t k, uint64_t b0, uint64_t n) {
            j.scaledJacobians(k, b0, n, floats);
            f.write(floats.data(), n * sizeof(float));
        });
    };
    writeVtuFile(path, VtuLayout{j.grid(), j.unitShift(), uint64_t(j.nodes), uint64_t(j.hexes), wholeDomain}, a, targets,
                 nullptr);
    j.finish();
    return j.peakWindowBytes();
}

void writePvtu(const std::string& path, const std::vector<std::string>& pieces) {
    std::ostringstream x;
    x << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"PUnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
      << "  <PUnstructuredGrid GhostLevel=\"0\">\n"
      << "    <PPointData>\n      <PDataArray type=\"Int64\" Name=\"GlobalNodeId\"/>\n    </PPointData>\n"
      << "    <PCellData Scalars=\"scaled_jacobian\">\n"
      << "      <PDataArray type=\"UInt8\" Name=\"level\"/>\n"
      << "      <PDataArray type=\"UInt8\" Name=\"template\"/>\n"
      << "      <PDataArray type=\"Float32\" Name=\"scaled_jacobian\"/>\n"
      << "      <PDataArray type=\"Int64\" Name=\"GlobalCellId\"/>\n"
      << "    </PCellData>\n"
      << "    <PPoints>\n      <PDataArray type=\"Float64\" NumberOfComponents=\"3\"/>\n    </PPoints>\n";
    for (const std::string& p : pieces) x << "    <Piece Source=\"" << p << "\"/>\n";
    x << "  </PUnstructuredGrid>\n</VTKFile>\n";
    OutputFile f(path);
    f.text(x.str());
    f.close();
}

// --- reading -----------------------------------------------------------------------
//
// A .vtu is XML markup, then optionally a block of appended array data. The markup is
// parsed in full (nesting and closing tags) up to <AppendedData>, whose end is found
// from the file's end, so a file cut off anywhere is missing its closing tags. Every
// array is decoded to exactly the length the piece's counts give, and every length a
// header claims is checked against the bytes actually there before anything is
// allocated for it (a zlib block against zlib's largest ratio).

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) { throw IoError(path + ": " + what); }

// A foreign file's lattice: 2^36 units over a power of two at least its bounding box's
// size (so that dyadic coordinates, integers among them, are exact keys), within the
// 2^37 units a hex may span for exact arithmetic.
constexpr int kForeignShift = 36;

bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
bool isNameChar(char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == ':' ||
           c == '-' || c == '.';
}

struct Element {
    std::string name;
    std::vector<std::pair<std::string, std::string>> attrs;
    std::vector<size_t> children;
    bool hasText = false;
    size_t textBegin = 0, textEnd = 0;  // its character data before any child

    const std::string* attr(const std::string& key) const {
        for (const auto& [k, v] : attrs)
            if (k == key) return &v;
        return nullptr;
    }
};

struct Markup {
    std::vector<Element> elements;  // elements[0] is the root
    std::string appendedEncoding;   // set when there is an <AppendedData>
    size_t appendedBegin = 0, appendedEnd = 0;  // after its '_', up to </AppendedData>
    bool appended = false;
};

class MarkupParser {
public:
    MarkupParser(const std::string& data, const std::string& path) : d_(data), path_(path) {}

    Markup parse() {
        size_t p = d_.compare(0, 3, "\xEF\xBB\xBF") == 0 ? 3 : 0;
        while (true) {
            const size_t lt = d_.find('<', p);
            text(p, lt == std::string::npos ? d_.size() : lt);
            if (lt == std::string::npos) break;
            if (d_.compare(lt, 2, "<?") == 0) {
                p = skipPast(lt, "?>");
            } else if (d_.compare(lt, 4, "<!--") == 0) {
                p = skipPast(lt + 4, "-->");
            } else if (d_.compare(lt, 2, "<!") == 0) {
                fail(path_, "uses an XML construct that a .vtu does not need (a DTD or CDATA) at byte " +
                                std::to_string(lt));
            } else if (d_.compare(lt, 2, "</") == 0) {
                p = endTag(lt);
            } else {
                p = startTag(lt);
                if (mk_.appended) return std::move(mk_);
            }
        }
        if (!open_.empty()) {
            const std::string& n = mk_.elements[open_.back()].name;
            fail(path_, "is cut off: <" + n + "> is never closed (no </" + n + ">)");
        }
        if (mk_.elements.empty()) fail(path_, "holds no XML element");
        return std::move(mk_);
    }

private:
    size_t skipPast(size_t from, const char* end) const {
        const size_t q = d_.find(end, from);
        if (q == std::string::npos) fail(path_, "is cut off inside XML markup");
        return q + std::strlen(end);
    }
    bool blank(size_t b, size_t e) const {
        for (size_t i = b; i < e; ++i)
            if (!isSpace(d_[i])) return false;
        return true;
    }
    void text(size_t b, size_t e) {
        if (open_.empty()) {
            if (!blank(b, e)) fail(path_, "has text outside its XML elements at byte " + std::to_string(b));
            return;
        }
        Element& el = mk_.elements[open_.back()];
        // Only arrays (and the values of VTK's information keys) hold text.
        if (el.name != "DataArray" && el.name != "Value" && !blank(b, e))
            fail(path_, "has text in <" + el.name + "> at byte " + std::to_string(b) + " (malformed VTK XML)");
        if (!el.hasText && el.children.empty()) {
            el.hasText = true;
            el.textBegin = b;
            el.textEnd = e;
        } else if (!blank(b, e)) {
            fail(path_, "has text after a nested element of <" + el.name + "> (malformed XML)");
        }
    }
    size_t name(size_t p, std::string& out) const {
        const size_t b = p;
        while (p < d_.size() && isNameChar(d_[p])) ++p;
        if (p == d_.size()) fail(path_, "is cut off inside an XML tag");
        if (p == b) fail(path_, "has a malformed XML tag at byte " + std::to_string(b));
        out.assign(d_, b, p - b);
        return p;
    }
    size_t skipSpace(size_t p) const {
        while (p < d_.size() && isSpace(d_[p])) ++p;
        return p;
    }
    size_t endTag(size_t lt) {
        std::string n;
        size_t p = skipSpace(name(lt + 2, n));
        if (p >= d_.size()) fail(path_, "is cut off inside a closing tag");
        if (d_[p] != '>') fail(path_, "has a malformed closing tag </" + n + " at byte " + std::to_string(lt));
        if (open_.empty()) fail(path_, "has </" + n + "> closing nothing (malformed XML)");
        const std::string& top = mk_.elements[open_.back()].name;
        if (top != n) fail(path_, "has </" + n + "> where </" + top + "> belongs (malformed XML)");
        open_.pop_back();
        rootClosed_ = open_.empty();
        return p + 1;
    }
    std::string entities(const std::string& v, size_t at) const {
        std::string out;
        for (size_t i = 0; i < v.size(); ++i) {
            if (v[i] != '&') {
                out += v[i];
                continue;
            }
            const size_t semi = v.find(';', i);
            const std::string e = semi == std::string::npos ? "" : v.substr(i + 1, semi - i - 1);
            if (e == "lt") out += '<';
            else if (e == "gt") out += '>';
            else if (e == "amp") out += '&';
            else if (e == "quot") out += '"';
            else if (e == "apos") out += '\'';
            else fail(path_, "has an XML entity hexrefine does not read in an attribute at byte " + std::to_string(at));
            i = semi;
        }
        return out;
    }
    size_t startTag(size_t lt) {
        if (rootClosed_) fail(path_, "has markup after its root element is closed");
        Element el;
        size_t p = name(lt + 1, el.name);
        bool empty = false;
        while (true) {
            const size_t q = skipSpace(p);
            if (q + 1 >= d_.size()) fail(path_, "is cut off inside the tag <" + el.name + ">");
            if (d_[q] == '>') {
                p = q + 1;
                break;
            }
            if (d_.compare(q, 2, "/>") == 0) {
                p = q + 2;
                empty = true;
                break;
            }
            if (q == p) fail(path_, "has a malformed tag <" + el.name + "> at byte " + std::to_string(lt));
            std::string key;
            auto cut = [&] { fail(path_, "is cut off inside the tag <" + el.name + ">"); };
            auto malformed = [&] { fail(path_, "has a malformed attribute '" + key + "' in <" + el.name + ">"); };
            size_t r = skipSpace(name(q, key));
            if (r >= d_.size()) cut();
            if (d_[r] != '=') malformed();
            r = skipSpace(r + 1);
            if (r >= d_.size()) cut();
            if (d_[r] != '"' && d_[r] != '\'') malformed();
            const size_t close = d_.find(d_[r], r + 1);
            if (close == std::string::npos) cut();
            const std::string raw = d_.substr(r + 1, close - r - 1);
            if (raw.find('<') != std::string::npos) malformed();
            if (el.attr(key)) fail(path_, "repeats the attribute '" + key + "' in <" + el.name + ">");
            el.attrs.emplace_back(key, entities(raw, r));
            p = close + 1;
        }
        const size_t index = mk_.elements.size();
        if (open_.empty() && index > 0) fail(path_, "has two root elements (malformed XML)");
        if (!open_.empty()) mk_.elements[open_.back()].children.push_back(index);
        const bool appended = el.name == "AppendedData" && !empty;
        mk_.elements.push_back(std::move(el));
        if (empty) {
            rootClosed_ = open_.empty();
            return p;
        }
        open_.push_back(index);
        if (appended) appendedData(p);
        return p;
    }
    // The raw or base64 block: '_' after the tag, the closing tags at the file's end.
    void appendedData(size_t p) {
        if (open_.size() != 2) fail(path_, "has <AppendedData> elsewhere than directly inside its root element");
        const Element& a = mk_.elements[open_.back()];
        mk_.appendedEncoding = a.attr("encoding") ? *a.attr("encoding") : "";
        p = skipSpace(p);
        if (p >= d_.size()) fail(path_, "is cut off at its appended data");
        if (d_[p] != '_') fail(path_, "has appended data that does not start with '_'");
        size_t e = d_.size();
        auto endsWith = [&](const std::string& tag) {
            while (e > p && isSpace(d_[e - 1])) --e;
            if (e < tag.size() + p + 1 || d_.compare(e - tag.size(), tag.size(), tag) != 0) return false;
            e -= tag.size();
            return true;
        };
        if (!endsWith("</" + mk_.elements[0].name + ">") || !endsWith("</AppendedData>"))
            fail(path_, "is cut off: it does not end with </AppendedData> and </" + mk_.elements[0].name + ">");
        mk_.appendedBegin = p + 1;
        mk_.appendedEnd = e;
        mk_.appended = true;
    }

    const std::string& d_;
    const std::string& path_;
    Markup mk_;
    std::vector<size_t> open_;
    bool rootClosed_ = false;
};

// --- array data

enum class Type { Int8, UInt8, Int16, UInt16, Int32, UInt32, Int64, UInt64, Float32, Float64, Unknown };

Type typeNamed(const std::string& t) {
    static const char* names[] = {"Int8",   "UInt8",  "Int16", "UInt16",  "Int32",
                                  "UInt32", "Int64", "UInt64", "Float32", "Float64"};
    for (int i = 0; i < 10; ++i)
        if (t == names[i]) return Type(i);
    return Type::Unknown;
}
size_t sizeOf(Type t) {
    static const size_t sizes[] = {1, 1, 2, 2, 4, 4, 8, 8, 4, 8, 0};
    return sizes[int(t)];
}
bool isReal(Type t) { return t == Type::Float32 || t == Type::Float64; }

template <typename T>
T load(const uint8_t* p, bool swap) {
    uint8_t b[sizeof(T)];
    for (size_t i = 0; i < sizeof(T); ++i) b[i] = p[swap ? sizeof(T) - 1 - i : i];
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
}

// `count` values of one type, in the file's byte order, or the host's for ascii.
struct Values {
    Type type = Type::Unknown;
    size_t count = 0;
    const uint8_t* p = nullptr;  // into the file, or into own
    std::vector<uint8_t> own;
    bool swap = false;

    double real(size_t i) const {
        const uint8_t* q = p + i * sizeOf(type);
        switch (type) {
            case Type::Int8: return load<int8_t>(q, swap);
            case Type::UInt8: return load<uint8_t>(q, swap);
            case Type::Int16: return load<int16_t>(q, swap);
            case Type::UInt16: return load<uint16_t>(q, swap);
            case Type::Int32: return load<int32_t>(q, swap);
            case Type::UInt32: return load<uint32_t>(q, swap);
            case Type::Int64: return double(load<int64_t>(q, swap));
            case Type::UInt64: return double(load<uint64_t>(q, swap));
            case Type::Float32: return load<float>(q, swap);
            default: return load<double>(q, swap);
        }
    }
    // The value as a whole number, or false when it is not one (or beyond int64).
    bool whole(size_t i, int64_t& out) const {
        const uint8_t* q = p + i * sizeOf(type);
        switch (type) {
            case Type::Int64: out = load<int64_t>(q, swap); return true;
            case Type::UInt64: {
                const uint64_t u = load<uint64_t>(q, swap);
                out = int64_t(u);
                return u <= uint64_t(INT64_MAX);
            }
            case Type::Float32:
            case Type::Float64: {
                const double v = real(i);
                if (!(std::abs(v) < 9e18) || v != std::floor(v)) return false;
                out = int64_t(v);
                return true;
            }
            default: out = int64_t(real(i)); return true;
        }
    }
};

struct Format {
    bool swap = false;  // big-endian data
    size_t header = 4;  // UInt32 or UInt64 block headers
    bool zlib = false;
};

// Bytes straight from the file.
class RawSource {
public:
    RawSource(const uint8_t* p, size_t n) : p_(p), n_(n) {}
    size_t left() const { return n_ - at_; }
    size_t used() const { return at_; }
    const uint8_t* take(size_t n, std::vector<uint8_t>&) {
        if (n > left()) return nullptr;
        at_ += n;
        return p_ + at_ - n;
    }

private:
    const uint8_t* p_;
    size_t n_, at_ = 0;
};

// Bytes decoded from base64 text, quantum by quantum: VTK encodes a block's header and
// its data separately, each padded, so '=' may come in the middle of the text.
class Base64Source {
public:
    Base64Source(const char* b, const char* e, const std::string& path) : b_(b), p_(b), e_(e), path_(path) {}
    size_t left() const { return size_t(e_ - p_) / 4 * 3 + (pending_.size() - used_); }
    size_t used() const { return size_t(p_ - b_); }  // characters
    const uint8_t* take(size_t n, std::vector<uint8_t>& out) {
        if (n > left()) return nullptr;
        out.resize(n);
        for (size_t i = 0; i < n; ++i) {
            if (used_ == pending_.size() && !quantum()) return nullptr;
            out[i] = pending_[used_++];
        }
        return out.data();
    }

private:
    static int value(char c) {
        if (c >= 'A' && c <= 'Z') return c - 'A';
        if (c >= 'a' && c <= 'z') return c - 'a' + 26;
        if (c >= '0' && c <= '9') return c - '0' + 52;
        if (c == '+') return 62;
        if (c == '/') return 63;
        return -1;
    }
    bool quantum() {
        char c[4];
        int n = 0;
        while (n < 4 && p_ < e_) {
            const char ch = *p_++;
            if (!isSpace(ch)) c[n++] = ch;
        }
        if (n < 4) return false;
        int v[4];
        for (int i = 0; i < 4; ++i) {
            v[i] = c[i] == '=' && i >= 2 ? 0 : value(c[i]);
            if (v[i] < 0) fail(path_, "has a character that is not base64 in its binary data");
        }
        if (c[2] == '=' && c[3] != '=') fail(path_, "has misplaced base64 padding in its binary data");
        const uint32_t w = uint32_t(v[0]) << 18 | uint32_t(v[1]) << 12 | uint32_t(v[2]) << 6 | uint32_t(v[3]);
        pending_.assign({uint8_t(w >> 16), uint8_t(w >> 8), uint8_t(w)});
        pending_.resize(c[2] == '=' ? 1 : (c[3] == '=' ? 2 : 3));
        used_ = 0;
        return true;
    }

    const char* b_;
    const char* p_;
    const char* e_;
    const std::string& path_;
    std::vector<uint8_t> pending_;
    size_t used_ = 0;
};

struct ArrayRef {
    const Element* e = nullptr;
    std::string name, what;  // `what` names it in messages
    Type type = Type::Unknown;
    std::string typeName, format;
    uint64_t components = 1, offset = 0;
};

// A count attribute: digits, with the spaces VTK pads its attributes with.
uint64_t countAttr(const Element& e, const std::string& key, bool required, const std::string& path) {
    const std::string* v = e.attr(key);
    if (!v) {
        if (required) fail(path, "<" + e.name + "> has no " + key + " attribute");
        return 0;
    }
    size_t b = 0, n = v->size();
    while (b < n && isSpace((*v)[b])) ++b;
    while (n > b && isSpace((*v)[n - 1])) --n;
    uint64_t x = 0;
    bool ok = n > b && n - b <= 18;
    for (size_t i = b; i < n && ok; ++i) {
        ok = (*v)[i] >= '0' && (*v)[i] <= '9';
        x = x * 10 + uint64_t((*v)[i] - '0');
    }
    if (!ok) fail(path, "attribute " + key + "=\"" + *v + "\" of <" + e.name + "> is not a count");
    return x;
}

class ArrayReader {
public:
    ArrayReader(const std::string& data, const Markup& mk, const Format& f, const std::string& path)
        : d_(data), mk_(mk), f_(f), path_(path) {}

    ArrayRef ref(const Element& e, const std::string& what) const {
        ArrayRef a;
        a.e = &e;
        a.name = e.attr("Name") ? *e.attr("Name") : "";
        a.what = what;
        a.typeName = e.attr("type") ? *e.attr("type") : "";
        a.type = typeNamed(a.typeName);
        a.format = e.attr("format") ? *e.attr("format") : "ascii";
        a.components = e.attr("NumberOfComponents") ? countAttr(e, "NumberOfComponents", true, path_) : 1;
        if (a.components < 1 || a.components > 1024)
            fail(path_, what + " has NumberOfComponents " + std::to_string(a.components));
        if (a.format == "appended") a.offset = countAttr(e, "offset", true, path_);
        return a;
    }

    // Exactly `count` values of array a, or an IoError naming what is wrong.
    Values read(const ArrayRef& a, uint64_t count) const {
        if (a.type == Type::Unknown)
            fail(path_, a.what + " has type '" + a.typeName + "'; hexrefine reads Int8 to Int64, UInt8 to UInt64, "
                                                              "Float32 and Float64");
        if (count > (uint64_t(1) << 56)) fail(path_, a.what + " is too long");
        if (a.format == "ascii") return ascii(a, count);
        if (a.format == "binary") {
            Base64Source s(d_.data() + a.e->textBegin, d_.data() + a.e->textEnd, path_);
            return binary(s, a, count);
        }
        if (a.format != "appended")
            fail(path_, a.what + " has format '" + a.format + "'; a .vtu array is ascii, binary or appended");
        if (!mk_.appended) fail(path_, a.what + " is appended, but the file has no <AppendedData>");
        const size_t len = mk_.appendedEnd - mk_.appendedBegin;
        if (a.offset > len) fail(path_, "is cut off (" + a.what + " starts beyond the appended data)");
        if (mk_.appendedEncoding == "raw") {
            RawSource s(reinterpret_cast<const uint8_t*>(d_.data()) + mk_.appendedBegin + a.offset, len - a.offset);
            Values v = binary(s, a, count);
            ends_[a.offset] = a.offset + s.used();
            return v;
        }
        if (mk_.appendedEncoding == "base64") {
            Base64Source s(d_.data() + mk_.appendedBegin + a.offset, d_.data() + mk_.appendedEnd, path_);
            Values v = binary(s, a, count);
            ends_[a.offset] = a.offset + s.used();
            return v;
        }
        fail(path_, "has appended data with encoding '" + mk_.appendedEncoding + "'; VTK writes raw or base64");
    }

    // After the appended array that starts last, when it was read: only whitespace (a
    // damaged or padded block would otherwise go unnoticed there).
    void checkTail() const {
        if (!mk_.appended) return;
        uint64_t last = 0;
        bool any = false;
        for (const Element& e : mk_.elements)
            if (e.name == "DataArray" && e.attr("format") && *e.attr("format") == "appended") {
                last = std::max(last, countAttr(e, "offset", true, path_));
                any = true;
            }
        const auto it = ends_.find(last);
        if (!any || it == ends_.end()) return;
        for (size_t i = mk_.appendedBegin + it->second; i < mk_.appendedEnd; ++i)
            if (!isSpace(d_[i])) fail(path_, "has bytes after its last appended array (a damaged file)");
    }

private:
    [[noreturn]] void cutOff(const ArrayRef& a) const { fail(path_, "is cut off (inside " + a.what + ")"); }

    uint64_t word(const uint8_t* p) const {
        return f_.header == 8 ? load<uint64_t>(p, f_.swap) : load<uint32_t>(p, f_.swap);
    }

    template <typename Source>
    Values binary(Source& s, const ArrayRef& a, uint64_t count) const {
        const size_t ts = sizeOf(a.type), hs = f_.header;
        const uint64_t want = count * ts;
        Values v;
        v.type = a.type;
        v.count = size_t(count);
        v.swap = f_.swap;
        std::vector<uint8_t> scratch;
        if (!f_.zlib) {
            const uint8_t* h = s.take(hs, scratch);
            if (!h) cutOff(a);
            const uint64_t n = word(h);
            if (n > s.left()) cutOff(a);
            if (n != want)
                fail(path_, a.what + " holds " + std::to_string(n) + " bytes, but " + std::to_string(count) + " " +
                                a.typeName + " values take " + std::to_string(want));
            v.p = s.take(size_t(n), v.own);
            if (!v.p) cutOff(a);
            return v;
        }
        // zlib: a header of block count, block size, last block size and each block's
        // compressed size, then the blocks.
        const uint8_t* h = s.take(3 * hs, scratch);
        if (!h) cutOff(a);
        const uint64_t blocks = word(h), bs = word(h + hs), last = word(h + 2 * hs);
        if (blocks > s.left() / hs) cutOff(a);
        h = s.take(size_t(blocks) * hs, scratch);
        if (!h) cutOff(a);
        std::vector<uint64_t> packed(static_cast<size_t>(blocks));
        for (size_t i = 0; i < packed.size(); ++i) packed[i] = word(h + i * hs);
        auto size = [&](size_t i) { return i + 1 < packed.size() || last == 0 ? bs : last; };
        const bool sane = blocks == 0 || (bs > 0 && last <= bs && blocks - 1 <= (uint64_t(1) << 62) / bs);
        const uint64_t total = !sane || blocks == 0 ? 0 : (blocks - 1) * bs + size(packed.size() - 1);
        if (!sane || total != want)
            fail(path_, a.what + " has a compressed size header for " + (sane ? std::to_string(total) : "?") +
                            " bytes, but " + std::to_string(count) + " " + a.typeName + " values take " +
                            std::to_string(want));
        uint64_t in = 0;
        for (size_t i = 0; i < packed.size(); ++i) {
            // zlib cannot expand data more than 1032-fold: a larger claim is damage.
            if (size(i) / 1032 > packed[i]) fail(path_, a.what + " has a damaged compression header");
            in += packed[i];
            if (in > s.left()) cutOff(a);
        }
        v.own.resize(size_t(want));
        size_t at = 0;
        for (size_t i = 0; i < packed.size(); ++i) {
            const uint8_t* c = s.take(size_t(packed[i]), scratch);
            if (!c) cutOff(a);
            uLongf len = uLongf(size(i));
            if (uncompress(v.own.data() + at, &len, c, uLong(packed[i])) != Z_OK || len != size(i))
                fail(path_, a.what + " has compressed data that does not decompress (damaged zlib data)");
            at += size_t(size(i));
        }
        v.p = v.own.data();
        return v;
    }

    Values ascii(const ArrayRef& a, uint64_t count) const {
        const char* p = d_.data() + a.e->textBegin;
        const char* e = d_.data() + a.e->textEnd;
        const size_t ts = sizeOf(a.type);
        // Every value takes a character and a separator: no allocation beyond the text.
        if (count > uint64_t(e - p) / 2 + 1)
            fail(path_, a.what + " holds fewer than the " + std::to_string(count) + " values it needs");
        Values v;
        v.type = a.type;
        v.count = size_t(count);
        v.own.resize(size_t(count) * ts);
        std::string token;
        for (size_t i = 0; i < count; ++i) {
            while (p < e && isSpace(*p)) ++p;
            if (p == e)
                fail(path_, a.what + " holds " + std::to_string(i) + " values, but needs " + std::to_string(count));
            const char* b = p;
            while (p < e && !isSpace(*p)) ++p;
            token.assign(b, p);
            if (!parseToken(token, a.type, v.own.data() + i * ts))
                fail(path_, a.what + " holds '" + token.substr(0, 40) + "', which is not a " + a.typeName + " value");
        }
        while (p < e && isSpace(*p)) ++p;
        if (p != e) fail(path_, a.what + " holds more than the " + std::to_string(count) + " values it should");
        v.p = v.own.data();
        return v;
    }

    static bool parseToken(const std::string& t, Type type, uint8_t* out) {
        char* end = nullptr;
        errno = 0;
        if (isReal(type)) {
            const double x = std::strtod(t.c_str(), &end);
            if (end != t.c_str() + t.size() || t.empty()) return false;
            if (type == Type::Float32) {
                const float f = float(x);
                std::memcpy(out, &f, 4);
            } else {
                std::memcpy(out, &x, 8);
            }
            return true;
        }
        if (type == Type::UInt64) {
            if (t.empty() || t[0] == '-') return false;
            const unsigned long long x = std::strtoull(t.c_str(), &end, 10);
            if (end != t.c_str() + t.size() || errno == ERANGE) return false;
            const uint64_t u = x;
            std::memcpy(out, &u, 8);
            return true;
        }
        const long long x = std::strtoll(t.c_str(), &end, 10);
        if (t.empty() || end != t.c_str() + t.size() || errno == ERANGE) return false;
        auto put = [&](auto lo, auto hi, auto sample) {
            using T = decltype(sample);
            if (x < (long long)lo || x > (long long)hi) return false;
            const T y = T(x);
            std::memcpy(out, &y, sizeof(T));
            return true;
        };
        switch (type) {
            case Type::Int8: return put(INT8_MIN, INT8_MAX, int8_t());
            case Type::UInt8: return put(0, UINT8_MAX, uint8_t());
            case Type::Int16: return put(INT16_MIN, INT16_MAX, int16_t());
            case Type::UInt16: return put(0, UINT16_MAX, uint16_t());
            case Type::Int32: return put(INT32_MIN, INT32_MAX, int32_t());
            case Type::UInt32: return put(0, (long long)UINT32_MAX, uint32_t());
            default: return put(INT64_MIN, INT64_MAX, int64_t());
        }
    }

    const std::string& d_;
    const Markup& mk_;
    const Format& f_;
    const std::string& path_;
    mutable std::map<uint64_t, size_t> ends_;  // appended arrays read: offset -> end
};

// --- the unstructured grid

std::vector<const Element*> childrenNamed(const Markup& mk, const Element& e, const std::string& name) {
    std::vector<const Element*> out;
    for (size_t c : e.children)
        if (mk.elements[c].name == name) out.push_back(&mk.elements[c]);
    return out;
}

std::string readWhole(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError("cannot open " + path + ": " + std::strerror(errno));
    std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (in.bad()) throw IoError("cannot read " + path);
    return data;
}

Format fileFormat(const Element& root, const std::string& path) {
    Format f;
    const std::string* order = root.attr("byte_order");
    if (order && *order == "BigEndian") f.swap = true;
    else if (order && *order != "LittleEndian") fail(path, "has byte_order '" + *order + "'");
    const std::string* header = root.attr("header_type");
    if (header && *header == "UInt64") f.header = 8;
    else if (header && *header != "UInt32") fail(path, "has header_type '" + *header + "'; VTK writes UInt32 or UInt64");
    if (const std::string* c = root.attr("compressor")) {
        if (*c == "vtkZLibDataCompressor") f.zlib = true;
        else if (!c->empty())
            fail(path, "is compressed with " + *c + "; hexrefine reads zlib-compressed (VTK's default) or "
                                                     "uncompressed files: write it with vtkZLibDataCompressor or none");
    }
    return f;
}

// The piece's arrays, by section and name.
struct PieceArrays {
    const Element* points = nullptr;
    const Element *connectivity = nullptr, *offsets = nullptr, *types = nullptr;
    std::map<std::string, const Element*> cellData, fieldData;
};

void collect(const Markup& mk, const Element& section, std::map<std::string, const Element*>& into,
             const std::string& kind, const std::string& path) {
    for (const Element* a : childrenNamed(mk, section, "DataArray")) {
        const std::string name = a->attr("Name") ? *a->attr("Name") : "";
        if (!into.emplace(name, a).second) fail(path, "has two " + kind + " arrays named '" + name + "'");
    }
}

PieceArrays pieceArrays(const Markup& mk, const Element& grid, const Element& piece, const std::string& path) {
    PieceArrays out;
    auto one = [&](const std::string& name) -> const Element* {
        const auto v = childrenNamed(mk, piece, name);
        if (v.size() > 1) fail(path, "has two <" + name + "> in its piece");
        return v.empty() ? nullptr : v[0];
    };
    const Element* points = one("Points");
    const Element* cells = one("Cells");
    if (!points || !cells) fail(path, "has no <Points> or no <Cells>: not an unstructured grid piece");
    const auto pa = childrenNamed(mk, *points, "DataArray");
    if (pa.size() != 1) fail(path, "has " + std::to_string(pa.size()) + " arrays in <Points>, not one");
    out.points = pa[0];
    std::map<std::string, const Element*> c;
    collect(mk, *cells, c, "cell", path);
    auto need = [&](const char* n) {
        auto it = c.find(n);
        if (it == c.end()) fail(path, "has no '" + std::string(n) + "' array in <Cells>");
        return it->second;
    };
    out.connectivity = need("connectivity");
    out.offsets = need("offsets");
    out.types = need("types");
    if (const Element* cd = one("CellData")) collect(mk, *cd, out.cellData, "cell data", path);
    for (const Element* owner : {&grid, &piece})
        for (const Element* fd : childrenNamed(mk, *owner, "FieldData")) collect(mk, *fd, out.fieldData, "field data", path);
    return out;
}

constexpr uint8_t kVtkVoxel = 11;
// VTK_VOXEL's corners in VTK_HEXAHEDRON order.
constexpr int kVoxelToHex[8] = {0, 1, 3, 2, 4, 5, 7, 6};

// Cell types, offsets and connectivity into hexes.
void readCells(const ArrayReader& r, const PieceArrays& pa, uint64_t points, uint64_t cells, HexMesh& m,
               const std::string& path) {
    std::vector<uint8_t> voxel;
    {
        const ArrayRef a = r.ref(*pa.types, "the cell types");
        const Values t = r.read(a, cells);
        voxel.assign(size_t(cells), 0);  // once the file is known to hold that many cells
        for (size_t i = 0; i < cells; ++i) {
            int64_t v;
            if (!t.whole(i, v)) fail(path, "cell " + std::to_string(i) + " has a cell type that is not a number");
            if (v == kVtkVoxel) voxel[i] = 1;
            else if (v != kVtkHexahedron)
                fail(path, "cell " + std::to_string(i) + " has VTK cell type " + std::to_string(v) +
                               "; hexrefine check reads hexahedra (type 12) and voxels (11) only");
        }
    }
    {
        // Hexahedra end at 8, 16, ...
        const ArrayRef a = r.ref(*pa.offsets, "the cell offsets");
        const Values o = r.read(a, cells);
        for (size_t i = 0; i < cells; ++i) {
            int64_t v;
            if (!o.whole(i, v) || uint64_t(v) != 8 * (uint64_t(i) + 1))
                fail(path, "offsets[" + std::to_string(i) + "] is " + (o.whole(i, v) ? std::to_string(v) : "not a number") +
                               ", not " + std::to_string(8 * (uint64_t(i) + 1)) +
                               ": hexahedra have 8 nodes each (damaged cell offsets)");
        }
    }
    const ArrayRef a = r.ref(*pa.connectivity, "the connectivity");
    if (isReal(a.type)) fail(path, "has connectivity of type " + a.typeName + "; node ids are integers");
    const Values c = r.read(a, 8 * cells);
    m.hexes.resize(size_t(cells));
    for (size_t h = 0; h < cells; ++h)
        for (int k = 0; k < 8; ++k) {
            int64_t id;
            const size_t at = 8 * h + size_t(voxel[h] ? kVoxelToHex[k] : k);
            if (!c.whole(at, id) || id < 0 || uint64_t(id) >= points)
                fail(path, "cell " + std::to_string(h) + " refers to point " +
                               (c.whole(at, id) ? std::to_string(id) : "?") + ", but the file has " +
                               std::to_string(points) + " points");
            m.hexes[h][size_t(k)] = uint32_t(id);
        }
}

// Numbers of a field data array: exactly NumberOfTuples x NumberOfComponents of them.
std::vector<double> fieldValues(const ArrayReader& r, const PieceArrays& pa, const char* name, size_t need,
                                bool wholeNumbers, const std::string& path) {
    const auto it = pa.fieldData.find(name);
    if (it == pa.fieldData.end())
        fail(path, "has hexrefine's field data but no " + std::string(name) + " (a damaged hexrefine file)");
    const ArrayRef a = r.ref(*it->second, std::string("field data ") + name);
    const uint64_t n = countAttr(*it->second, "NumberOfTuples", true, path) * a.components;
    if (need && n != need) fail(path, std::string(name) + " holds " + std::to_string(n) + " values, not " + std::to_string(need));
    if (n % 4 != 0 && !need) fail(path, std::string(name) + " holds a partial record");
    const Values v = r.read(a, n);
    std::vector<double> out(static_cast<size_t>(n));
    for (size_t i = 0; i < out.size(); ++i) {
        int64_t w;
        if (wholeNumbers && !v.whole(i, w)) fail(path, std::string(name) + " holds a value that is not a whole number");
        out[i] = wholeNumbers ? double(w) : v.real(i);
        if (!std::isfinite(out[i])) fail(path, std::string(name) + " holds a non-finite value");
    }
    return out;
}

// hexrefine's field data: any array of it makes a file hexrefine's, which then must
// have all of them (a damaged name must not turn it into a foreign file checked less).
constexpr const char* kGridFields[] = {"hexrefine_dims",         "hexrefine_origin",      "hexrefine_cell_size",
                                       "hexrefine_unit_shift",   "hexrefine_whole_domain", "hexrefine_split_cells"};
bool hexrefineFile(const PieceArrays& pa) {
    for (const auto& [name, e] : pa.fieldData)
        if (name.rfind("hexrefine_", 0) == 0) return true;
    return false;
}

// hexrefine's base grid and lattice, from the field data.
void readGrid(const ArrayReader& r, const PieceArrays& pa, VtuContents& out, const std::string& path) {
    HexMesh& m = out.mesh;
    for (const char* name : kGridFields)
        if (!pa.fieldData.count(name))
            fail(path, "has hexrefine's field data but no " + std::string(name) + " (a damaged hexrefine file)");
    const auto dims = fieldValues(r, pa, "hexrefine_dims", 3, true, path);
    const auto org = fieldValues(r, pa, "hexrefine_origin", 3, false, path);
    const auto cs = fieldValues(r, pa, "hexrefine_cell_size", 1, false, path);
    const auto sh = fieldValues(r, pa, "hexrefine_unit_shift", 1, true, path);
    // hexrefine's lattice: 20 spare bits and up to 12 levels (some room beyond); at most
    // 2^30 finest cells per axis.
    if (sh[0] < kSubBits || sh[0] > kSubBits + 16) fail(path, "hexrefine_unit_shift out of range");
    m.unitShift = int(sh[0]);
    for (size_t a = 0; a < 3; ++a) {
        if (dims[a] < 1 || dims[a] * std::ldexp(1.0, m.unitShift - kSubBits) > std::ldexp(1.0, 30))
            fail(path, "hexrefine_dims out of range");
        m.grid.dims[a] = int64_t(dims[a]);
        m.grid.origin[a] = org[a];
    }
    if (!(cs[0] > 0)) fail(path, "hexrefine_cell_size must be positive");
    m.grid.cellSize = cs[0];
    out.hexrefineGrid = true;
    const double w = fieldValues(r, pa, "hexrefine_whole_domain", 1, true, path)[0];
    if (w != 0 && w != 1) fail(path, "hexrefine_whole_domain is neither 0 nor 1");
    out.wholeDomain = w == 1;
    const auto tv = fieldValues(r, pa, "hexrefine_split_cells", 0, true, path);
    const int maxLevel = m.unitShift - kSubBits;
    for (size_t i = 0; i + 3 < tv.size(); i += 4) {
        const SplitCell c = {int32_t(std::clamp(tv[i], -1.0, 99.0)), 0, 0, 0};
        if (c[0] < 0 || c[0] >= maxLevel) fail(path, "recorded split cell has a bad level");
        SplitCell cell = c;
        for (size_t a = 0; a < 3; ++a) {
            const double v = tv[i + 1 + a];
            if (!(v >= 0 && v < double(m.grid.dims[a] << c[0]) && v < double(INT32_MAX)))
                fail(path, "recorded split cell outside the grid");
            cell[a + 1] = int32_t(v);
        }
        out.targets.push_back(cell);
    }
    out.hasTargets = true;
}

// Point coordinates into exact keys: on the recorded lattice, or on one of 2^32 units
// over the bounding box (then `tolerance` covers the coordinates' rounding).
void readPoints(const ArrayReader& r, const PieceArrays& pa, uint64_t points, VtuContents& out,
                const std::string& path) {
    const ArrayRef a = r.ref(*pa.points, "the points");
    if (a.components != 3) fail(path, "has points with " + std::to_string(a.components) + " components, not 3");
    const Values P = r.read(a, 3 * points);
    HexMesh& m = out.mesh;
    for (size_t i = 0; i < P.count; ++i)
        if (!std::isfinite(P.real(i))) fail(path, "point " + std::to_string(i / 3) + " has a non-finite coordinate");
    if (!out.hexrefineGrid) {
        double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL}, big = 0;
        for (size_t i = 0; i < P.count; ++i) {
            const double v = P.real(i);
            lo[i % 3] = std::min(lo[i % 3], v);
            hi[i % 3] = std::max(hi[i % 3], v);
            big = std::max(big, std::abs(v));
        }
        double ext = 0;
        for (int k = 0; k < 3; ++k) ext = std::max(ext, hi[k] - lo[k]);
        if (!(ext < 1e300)) fail(path, "has points too far apart to measure in double precision");
        int e = 0;
        std::frexp(ext > 0 ? ext : 1.0, &e);  // ext < 2^e
        m.grid.cellSize = std::ldexp(1.0, e);
        m.grid.dims = {1, 1, 1};
        m.unitShift = kForeignShift;
        const double unit = std::ldexp(1.0, e - kForeignShift);
        for (int k = 0; k < 3; ++k) {
            m.grid.origin[size_t(k)] = std::floor(lo[k] / unit) * unit;
            if (!std::isfinite(m.grid.origin[size_t(k)]))
                fail(path, "has coordinates too large for how close its points are (beyond double precision)");
        }
        const double eps = a.type == Type::Float32 ? std::ldexp(1.0, -23) : a.type == Type::Float64 ? std::ldexp(1.0, -52) : 0;
        out.tolerance = std::min(2 + 16 * eps * big * std::ldexp(1.0, kForeignShift) / m.grid.cellSize,
                                 std::ldexp(1.0, kForeignShift));
    }
    const double inv = std::ldexp(1.0, m.unitShift) / m.grid.cellSize;
    // On hexrefine's lattice a point must be exactly where the writer puts its key.
    const double scale = m.grid.cellSize / double(int64_t(1) << m.unitShift);
    m.nodes.resize(size_t(points));
    for (size_t n = 0; n < points; ++n) {
        bool exact = true;
        for (int k = 0; k < 3; ++k) {
            const double p = P.real(3 * n + size_t(k));
            const double u = (p - m.grid.origin[size_t(k)]) * inv;
            const double q = std::nearbyint(u);
            if (!(std::abs(q) <= std::ldexp(1.0, 56)))
                fail(path, "point " + std::to_string(n) + " lies far outside the recorded grid");
            out.maxSnapError = std::max(out.maxSnapError, std::abs(u - q) * std::ldexp(1.0, -m.unitShift));
            m.nodes[n][k] = int64_t(q);
            const double at = m.grid.origin[size_t(k)] + q * scale;
            exact = exact && (a.type == Type::Float32 ? float(at) == float(p) : at == p);
        }
        out.offLattice += out.hexrefineGrid && !exact;
    }
}

// The cell fields hexrefine writes: level and template (whole numbers 0-255) and the
// scaled Jacobian. A hexrefine file must have all three.
void readCellFields(const ArrayReader& r, const PieceArrays& pa, uint64_t cells, VtuContents& out,
                    const std::string& path) {
    HexMesh& m = out.mesh;
    m.level.assign(size_t(cells), 0);
    m.origin.assign(size_t(cells), HexOrigin::Base);
    auto array = [&](const char* name) -> const Element* {
        const auto it = pa.cellData.find(name);
        if (it != pa.cellData.end()) return it->second;
        if (out.hexrefineGrid) fail(path, "has no cell data '" + std::string(name) + "' (a damaged hexrefine file)");
        return nullptr;
    };
    auto read = [&](const Element& e, const char* name) {
        const ArrayRef a = r.ref(e, std::string("cell data '") + name + "'");
        if (a.components != 1) fail(path, "cell data '" + std::string(name) + "' has more than one component");
        return r.read(a, cells);
    };
    const Element* level = array("level");
    const Element* tmpl = array("template");
    if (level && tmpl) {
        const Values L = read(*level, "level"), T = read(*tmpl, "template");
        for (size_t i = 0; i < cells; ++i) {
            int64_t l, t;
            if (!L.whole(i, l) || l < 0 || l > 255 || !T.whole(i, t) || t < 0 || t > 255)
                fail(path, "cell " + std::to_string(i) + " has a level or template that is not a whole number 0-255");
            m.level[i] = uint8_t(l);
            m.origin[i] = HexOrigin(uint8_t(t));
        }
        out.hasLevels = true;
    }
    if (const Element* sj = array("scaled_jacobian")) {
        const Values v = read(*sj, "scaled_jacobian");
        out.scaledJacobian.resize(size_t(cells));
        for (size_t i = 0; i < cells; ++i) out.scaledJacobian[i] = float(v.real(i));
    }
}

}  // namespace

VtuContents readVtu(const std::string& path) {
    const std::string data = readWhole(path);
    if (data.find("<VTKFile") == std::string::npos)
        throw IoError(path + " is not a VTK XML unstructured grid (.vtu) file");
    const Markup mk = MarkupParser(data, path).parse();
    const Element& root = mk.elements[0];
    if (root.name != "VTKFile") fail(path, "is not a VTK XML file (its root element is <" + root.name + ">)");
    const std::string type = root.attr("type") ? *root.attr("type") : "";
    if (type != "UnstructuredGrid")
        fail(path, "is a VTK XML file of type '" + type + "', not an unstructured grid (.vtu)");
    const Format format = fileFormat(root, path);
    const auto grids = childrenNamed(mk, root, "UnstructuredGrid");
    if (grids.size() != 1) fail(path, "has " + std::to_string(grids.size()) + " <UnstructuredGrid> elements, not one");
    const auto pieces = childrenNamed(mk, *grids[0], "Piece");
    if (pieces.size() != 1)
        fail(path, "holds " + std::to_string(pieces.size()) +
                       " pieces; hexrefine check reads one (merge them first, e.g. with VTK's vtkAppendFilter)");
    const Element& piece = *pieces[0];
    const uint64_t points = countAttr(piece, "NumberOfPoints", true, path);
    const uint64_t cells = countAttr(piece, "NumberOfCells", true, path);
    if (cells == 0) fail(path, "holds no cells: nothing to check");
    if (points >= UINT32_MAX || cells >= UINT32_MAX)
        fail(path, "has " + std::to_string(points) + " points and " + std::to_string(cells) +
                       " cells; hexrefine check reads fewer than 2^32 of each");

    const PieceArrays pa = pieceArrays(mk, *grids[0], piece, path);
    const ArrayReader reader(data, mk, format, path);
    VtuContents out;
    readCells(reader, pa, points, cells, out.mesh, path);
    if (hexrefineFile(pa)) readGrid(reader, pa, out, path);
    readPoints(reader, pa, points, out, path);
    readCellFields(reader, pa, cells, out, path);
    reader.checkTail();
    return out;
}

}  // namespace hexrefine::io
