#include "io/surface_mesh.h"

#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <sstream>
#include <string>

#include "io/atomic_file.h"
#include "io/paths.h"

namespace hexrefine::io {

namespace {

// A count read as a double, for messages: a huge one stays a number (3.2e+65), never
// converted to an integer it does not fit in.
std::string wholeNumber(double v) {
    if (std::abs(v) < 1e15) return std::to_string(int64_t(v));
    std::ostringstream o;
    o.precision(6);
    o << v;
    return o.str();
}

// The whole file. Only a regular file: a directory named x.obj would otherwise read as
// empty or fail deep in the stream library, and a FIFO could block forever.
std::string readAll(const std::string& path) {
    struct stat st;
    if (stat(path.c_str(), &st) != 0) throw IoError("cannot open " + path + ": " + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) throw IoError(path + " is a directory, not a surface mesh file");
    if (!S_ISREG(st.st_mode)) throw IoError(path + " is not a regular file; give a surface mesh file");
    FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) throw IoError("cannot open " + path + ": " + std::strerror(errno));
    std::string d(size_t(st.st_size), '\0');
    const size_t got = std::fread(d.data(), 1, d.size(), f);
    const int err = std::ferror(f) ? errno : 0;
    std::fclose(f);
    if (err) throw IoError("cannot read " + path + ": " + std::strerror(err));
    d.resize(got);
    return d;
}

// Where the text starts: after a UTF-8 byte-order mark, which Windows editors write.
size_t textStart(const std::string& d) { return d.compare(0, 3, "\xEF\xBB\xBF") == 0 ? 3 : 0; }

size_t lineAt(const std::string& d, size_t pos) {
    return 1 + size_t(std::count(d.begin(), d.begin() + long(std::min(pos, d.size())), '\n'));
}

bool isSpace(char c) { return std::isspace(uint8_t(c)) != 0; }

bool equalsNoCase(const std::string& a, const char* b) {
    const size_t n = std::strlen(b);
    if (a.size() != n) return false;
    for (size_t i = 0; i < n; ++i)
        if (std::tolower(uint8_t(a[i])) != b[i]) return false;
    return true;
}

// Whitespace-separated tokens, for ascii STL and PLY bodies.
class Tokens {
public:
    Tokens(const std::string& d, size_t at) : d_(d), p_(at) {}
    bool next(std::string& t) {
        while (p_ < d_.size() && isSpace(d_[p_])) ++p_;
        if (p_ >= d_.size()) return false;
        const size_t b = p_;
        while (p_ < d_.size() && !isSpace(d_[p_])) ++p_;
        t.assign(d_, b, p_ - b);
        return true;
    }
    size_t line() const { return lineAt(d_, p_); }

private:
    const std::string& d_;
    size_t p_;
};

// The non-blank lines of a line-based format (OBJ, OFF), split at whitespace, with
// '#' starting a comment.
class Lines {
public:
    Lines(const std::string& d, size_t at) : d_(d), p_(at) {}
    bool next(std::vector<std::string>& tok) {
        tok.clear();
        while (tok.empty() && p_ < d_.size()) {
            size_t end = d_.find('\n', p_);
            if (end == std::string::npos) end = d_.size();
            ++line_;
            const size_t stop = size_t(std::find(d_.begin() + long(p_), d_.begin() + long(end), '#') - d_.begin());
            for (size_t i = p_; i < stop;) {
                while (i < stop && isSpace(d_[i])) ++i;
                const size_t b = i;
                while (i < stop && !isSpace(d_[i])) ++i;
                if (i > b) tok.emplace_back(d_, b, i - b);
            }
            p_ = end + 1;
        }
        return !tok.empty();
    }
    size_t line() const { return line_; }

private:
    const std::string& d_;
    size_t p_;
    size_t line_ = 0;
};

// `where` makes the message's location only when there is an error (a line number
// costs a scan of the file).
template <typename Where>
double toCoordinate(const std::string& s, Where&& where) {
    char* e = nullptr;
    const double v = std::strtod(s.c_str(), &e);
    if (e == s.c_str() || *e || !std::isfinite(v)) throw IoError(where() + ": '" + s + "' is not a finite coordinate");
    return v;
}

// A point, refused beyond kMaxCoordinate (what the checks can square and cube safely).
template <typename Where>
std::array<double, 3> checkedPoint(double x, double y, double z, Where&& where) {
    for (double v : {x, y, z})
        if (!(std::abs(v) <= kMaxCoordinate)) {
            char b[64];
            std::snprintf(b, sizeof b, "%.6g", v);
            throw IoError(where() + ": coordinate " + b + " is not finite or beyond +-1e15; scale the model to fewer units");
        }
    return {x, y, z};
}

// A whole decimal number, all of `s` (or, for OBJ's "v/vt/vn", up to the first '/').
bool parseWhole(const std::string& s, int64_t& v, bool slashTail = false) {
    char* e = nullptr;
    errno = 0;
    const long long x = std::strtoll(s.c_str(), &e, 10);
    if (e == s.c_str() || errno == ERANGE || (*e && !(slashTail && *e == '/'))) return false;
    v = x;
    return true;
}

void addFan(TriangleMesh& m, const std::vector<int64_t>& idx) {
    for (size_t k = 1; k + 1 < idx.size(); ++k)
        m.triangles.push_back({uint32_t(idx[0]), uint32_t(idx[k]), uint32_t(idx[k + 1])});
}

// Vertex ids are 32-bit; no file this size is plausible, but nothing may wrap.
void addPoint(TriangleMesh& m, const std::array<double, 3>& p, const std::string& path) {
    if (m.points.size() >= UINT32_MAX) throw IoError(path + " has more than 2^32 vertices");
    m.points.push_back(p);
}

TriangleMesh weld(const std::vector<std::array<double, 3>>& corners, const std::string& path) {
    TriangleMesh m;
    std::map<std::array<double, 3>, uint32_t> ids;
    for (size_t t = 0; t + 2 < corners.size(); t += 3) {
        std::array<uint32_t, 3> tri;
        for (int k = 0; k < 3; ++k) {
            auto it = ids.emplace(corners[t + size_t(k)], uint32_t(m.points.size())).first;
            if (it->second == m.points.size()) addPoint(m, corners[t + size_t(k)], path);
            tri[size_t(k)] = it->second;
        }
        m.triangles.push_back(tri);
    }
    return m;
}

// --- STL --------------------------------------------------------------------------------

// Ascii STL starts with "solid" (any case; some writers use upper case, some add a
// byte-order mark) and has facets or an endsolid.
bool startsWithSolid(const std::string& d) {
    size_t p = textStart(d);
    while (p < d.size() && isSpace(d[p])) ++p;
    return d.size() - p >= 5 && equalsNoCase(d.substr(p, 5), "solid");
}
bool looksLikeAsciiStl(const std::string& d) {
    if (!startsWithSolid(d)) return false;
    std::string lower(d, 0, std::min(d.size(), size_t(1) << 20));  // the first MB tells
    for (char& c : lower) c = char(std::tolower(uint8_t(c)));
    return lower.find("facet") != std::string::npos || lower.find("endsolid") != std::string::npos;
}

TriangleMesh readBinaryStl(const std::string& d, uint32_t n, const std::string& path) {
    std::vector<std::array<double, 3>> corners;
    corners.reserve(size_t(n) * 3);
    for (uint32_t t = 0; t < n; ++t)
        for (int k = 0; k < 3; ++k) {
            float p[3];
            std::memcpy(p, d.data() + 84 + size_t(t) * 50 + 12 + size_t(k) * 12, 12);
            corners.push_back(checkedPoint(p[0], p[1], p[2], [&] { return path + ": triangle " + std::to_string(t); }));
        }
    return weld(corners, path);
}

TriangleMesh readAsciiStl(const std::string& d, const std::string& path) {
    Tokens tk(d, textStart(d));
    std::string t;
    std::vector<std::array<double, 3>> corners;
    int inLoop = -1;  // vertices of the open loop, -1 outside one
    bool ended = false;
    auto where = [&] { return path + ":" + std::to_string(tk.line()); };
    while (tk.next(t)) {
        if (equalsNoCase(t, "vertex")) {
            std::string x, y, z;
            if (!tk.next(x) || !tk.next(y) || !tk.next(z)) throw IoError(path + " is cut off inside a vertex");
            if (inLoop < 0) throw IoError(where() + ": a vertex outside any 'outer loop'");
            corners.push_back(checkedPoint(toCoordinate(x, where), toCoordinate(y, where), toCoordinate(z, where), where));
            ++inLoop;
        } else if (equalsNoCase(t, "loop")) {
            if (inLoop >= 0) throw IoError(where() + ": a loop inside a loop (is an 'endloop' missing?)");
            inLoop = 0;
            ended = false;  // files may hold several solids
        } else if (equalsNoCase(t, "endloop")) {
            if (inLoop != 3) throw IoError(where() + ": a facet with " + std::to_string(std::max(inLoop, 0)) + " vertices (need 3)");
            inLoop = -1;
        } else if (equalsNoCase(t, "endsolid")) {
            ended = true;
        }
    }
    if (inLoop >= 0 || !ended) throw IoError(path + " is cut off (no endsolid)");
    return weld(corners, path);
}

TriangleMesh readStl(const std::string& path) {
    const std::string d = readAll(path);
    // Binary when the size matches the header's triangle count (some binary files start
    // "solid" too), or when it does not look like ascii.
    uint32_t n = 0;
    if (d.size() >= 84) std::memcpy(&n, d.data() + 80, 4);
    const uint64_t binarySize = 84 + uint64_t(n) * 50;
    if (d.size() >= 84 && d.size() == binarySize) return readBinaryStl(d, n, path);
    if (looksLikeAsciiStl(d)) return readAsciiStl(d, path);
    if (d.size() >= 84 && d.size() > binarySize) return readBinaryStl(d, n, path);  // bytes after the triangles
    if (startsWithSolid(d)) return readAsciiStl(d, path);  // a cut-off ascii file says so
    if (d.size() < 84)
        throw IoError(path + " is not an STL file: it is neither ascii (which starts with 'solid') nor binary (" +
                      std::to_string(d.size()) + " bytes, shorter than the 84-byte header)");
    if (binarySize > 2 * uint64_t(d.size()) + 1000)  // not a plausible cut: not STL at all
        throw IoError(path + " is not an STL file: it does not start with 'solid' (ascii), and read as binary its "
                      "header announces " + std::to_string(n) + " triangles (" + std::to_string(binarySize) +
                      " bytes) in a file of " + std::to_string(d.size()) + " bytes");
    throw IoError(path + " is cut off: its header announces " + std::to_string(n) + " triangles but only " +
                  std::to_string((d.size() - 84) / 50) + " are there");
}

// --- OBJ --------------------------------------------------------------------------------

TriangleMesh readObj(const std::string& path) {
    const std::string d = readAll(path);
    TriangleMesh m;
    Lines lines(d, textStart(d));
    std::vector<std::string> tok;
    std::vector<int64_t> idx;
    while (lines.next(tok)) {
        auto at = [&] { return path + ":" + std::to_string(lines.line()); };
        if (tok[0] == "v") {
            if (tok.size() < 4) throw IoError(at() + ": a vertex needs x y z (is the file cut off?)");
            addPoint(m, checkedPoint(toCoordinate(tok[1], at), toCoordinate(tok[2], at), toCoordinate(tok[3], at), at), path);
        } else if (tok[0] == "f") {
            const std::string where = at();
            idx.clear();
            const int64_t nv = int64_t(m.points.size());
            for (size_t k = 1; k < tok.size(); ++k) {
                int64_t i = 0;
                if (!parseWhole(tok[k], i, true)) throw IoError(where + ": '" + tok[k] + "' is not a vertex index");
                if (i == 0)
                    throw IoError(where + ": vertex index 0: OBJ indices start at 1 (negative ones count back from "
                                          "the last vertex)");
                if (i > nv || i < -nv)
                    throw IoError(where + ": a face refers to vertex " + tok[k] + " but only " + std::to_string(nv) +
                                  " are defined before it (is the file cut off?)");
                idx.push_back(i < 0 ? nv + i : i - 1);
            }
            if (idx.size() < 3) throw IoError(where + ": a face needs 3 or more vertices (is the file cut off?)");
            addFan(m, idx);
        }
    }
    return m;
}

// --- OFF --------------------------------------------------------------------------------

// OFF: "OFF", then "V F E", V vertex lines and F face lines "k i1 .. ik [colour]";
// '#' comments. Line-based, so per-face colours and per-vertex extras are skipped.
TriangleMesh readOff(const std::string& path) {
    const std::string d = readAll(path);
    Lines lines(d, textStart(d));
    std::vector<std::string> tok;
    auto where = [&] { return path + ":" + std::to_string(lines.line()); };
    if (!lines.next(tok) || tok[0].find("OFF") == std::string::npos)
        throw IoError(path + " is not an OFF file (no OFF header)");
    if (tok[0] != "OFF") throw IoError(path + ": OFF variant '" + tok[0] + "' is not supported (plain OFF only)");
    tok.erase(tok.begin());  // the counts may follow on the same line
    if (tok.empty() && !lines.next(tok)) throw IoError(path + " is cut off in its header");
    if (tok.size() < 2) throw IoError(where() + ": the OFF header needs vertex and face counts");
    int64_t V = 0, Fc = 0;
    if (!parseWhole(tok[0], V) || V < 0)
        throw IoError(where() + ": the OFF vertex count '" + tok[0] + "' is not a whole number");
    if (!parseWhole(tok[1], Fc) || Fc < 0)
        throw IoError(where() + ": the OFF face count '" + tok[1] + "' is not a whole number");
    if (V > int64_t(d.size()) || Fc > int64_t(d.size()))
        throw IoError(path + " is cut off: its header announces more vertices or faces than the file can hold");
    TriangleMesh m;
    for (int64_t i = 0; i < V; ++i) {
        if (!lines.next(tok) || tok.size() < 3)
            throw IoError(path + " is cut off: " + std::to_string(i) + " of " + std::to_string(V) + " vertices");
        addPoint(m, checkedPoint(toCoordinate(tok[0], where), toCoordinate(tok[1], where), toCoordinate(tok[2], where), where),
                 path);
    }
    std::vector<int64_t> idx;
    for (int64_t f = 0; f < Fc; ++f) {
        if (!lines.next(tok)) throw IoError(path + " is cut off: " + std::to_string(f) + " of " + std::to_string(Fc) + " faces");
        int64_t k = 0;
        if (!parseWhole(tok[0], k) || k < 0)
            throw IoError(where() + ": face " + std::to_string(f) + "'s vertex count '" + tok[0] + "' is not a whole number");
        if (k + 1 > int64_t(tok.size()))
            throw IoError(where() + ": face " + std::to_string(f) + " lists fewer than its " + std::to_string(k) +
                          " vertices (is the file cut off?)");
        idx.clear();
        for (int64_t i = 1; i <= k; ++i) {
            int64_t v = 0;
            if (!parseWhole(tok[size_t(i)], v))
                throw IoError(where() + ": face " + std::to_string(f) + "'s vertex '" + tok[size_t(i)] + "' is not a whole number");
            if (v < 0 || v >= V)
                throw IoError(where() + ": face " + std::to_string(f) + " refers to vertex " + std::to_string(v) + " of " +
                              std::to_string(V) + " (OFF indices start at 0)");
            idx.push_back(v);
        }
        if (k >= 3) addFan(m, idx);
    }
    return m;
}

// --- PLY --------------------------------------------------------------------------------

struct PlyProperty {
    std::string name, type, countType;
    bool list = false;
};
struct PlyElement {
    std::string name;
    int64_t count = 0;
    std::vector<PlyProperty> props;
    int find(const char* n) const {  // a scalar property's position, or -1
        for (size_t i = 0; i < props.size(); ++i)
            if (!props[i].list && props[i].name == n) return int(i);
        return -1;
    }
};
struct PlyHeader {
    std::string format;
    std::vector<PlyElement> elements;
    size_t body = 0;  // first byte after the end_header line
};

size_t plyTypeSize(const std::string& t) {
    if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
    if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
    if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
    if (t == "double" || t == "float64") return 8;
    return 0;
}
bool plyIntegerType(const std::string& t) { return plyTypeSize(t) && t.find("float") == std::string::npos && t != "double"; }

// The header, line by line: only a line that is exactly "end_header" ends it (a comment
// may contain the words).
PlyHeader readPlyHeader(const std::string& d, const std::string& path) {
    PlyHeader h;
    size_t p = textStart(d), lineNo = 0;
    for (;;) {
        const size_t end = d.find('\n', p);
        if (end == std::string::npos) throw IoError(path + " is cut off in its header (no end_header line)");
        std::vector<std::string> w;
        for (size_t i = p; i < end;) {
            while (i < end && isSpace(d[i])) ++i;
            const size_t b = i;
            while (i < end && !isSpace(d[i])) ++i;
            if (i > b) w.emplace_back(d, b, i - b);
        }
        const std::string line = d.substr(p, end - p);
        const std::string where = path + ":" + std::to_string(++lineNo);
        p = end + 1;
        if (lineNo == 1) {
            if (w.size() != 1 || w[0] != "ply") throw IoError(path + " is not a PLY file (its first line is not 'ply')");
            continue;
        }
        if (w.empty() || w[0] == "comment" || w[0] == "obj_info") continue;
        if (w[0] == "end_header" && w.size() == 1) break;
        if (w[0] == "format") {
            if (w.size() < 2) throw IoError(where + ": a PLY format line needs the format");
            h.format = w[1];
        } else if (w[0] == "element") {
            PlyElement e;
            if (w.size() != 3 || !parseWhole(w[2], e.count) || e.count < 0)
                throw IoError(where + ": bad PLY element line '" + line + "' (want: element NAME COUNT)");
            e.name = w[1];
            h.elements.push_back(e);
        } else if (w[0] == "property") {
            if (h.elements.empty()) throw IoError(where + ": a PLY property before any element");
            PlyProperty pr;
            if (w.size() == 5 && w[1] == "list") {
                pr.list = true;
                pr.countType = w[2], pr.type = w[3], pr.name = w[4];
                if (!plyIntegerType(pr.countType))
                    throw IoError(where + ": a PLY list's count type '" + pr.countType + "' is not an integer type");
            } else if (w.size() == 3) {
                pr.type = w[1], pr.name = w[2];
            } else {
                throw IoError(where + ": bad PLY property line '" + line + "'");
            }
            if (!plyTypeSize(pr.type)) throw IoError(where + ": unknown PLY type '" + pr.type + "'");
            h.elements.back().props.push_back(pr);
        }
    }
    h.body = p;
    if (h.format.empty()) throw IoError(path + ": the PLY header has no format line");
    if (h.format != "ascii" && h.format != "binary_little_endian" && h.format != "binary_big_endian")
        throw IoError(path + ": unknown PLY format '" + h.format + "'");
    return h;
}

// Reads a PLY body's values in order, ascii or binary.
class PlyValues {
public:
    PlyValues(const std::string& d, const PlyHeader& h, const std::string& path)
        : d_(d), path_(path), ascii_(h.format == "ascii"), big_(h.format == "binary_big_endian"), p_(h.body), tk_(d, h.body) {}

    double next(const std::string& type) {
        if (ascii_) {
            if (!tk_.next(t_)) throw IoError(path_ + " is cut off");
            char* end = nullptr;
            const double v = std::strtod(t_.c_str(), &end);
            if (end == t_.c_str() || *end) throw IoError(path_ + ":" + std::to_string(tk_.line()) + ": '" + t_ + "' is not a number");
            return v;
        }
        const size_t n = plyTypeSize(type);
        if (p_ + n > d_.size()) throw IoError(path_ + " is cut off");
        uint8_t b[8];
        std::memcpy(b, d_.data() + p_, n);
        if (big_) std::reverse(b, b + n);
        p_ += n;
        if (type == "float" || type == "float32") { float v; std::memcpy(&v, b, 4); return v; }
        if (type == "double" || type == "float64") { double v; std::memcpy(&v, b, 8); return v; }
        const bool u = type[0] == 'u';
        if (n == 1) return u ? double(b[0]) : double(int8_t(b[0]));
        if (n == 2) { uint16_t v; std::memcpy(&v, b, 2); return u ? double(v) : double(int16_t(v)); }
        uint32_t v;
        std::memcpy(&v, b, 4);
        return u ? double(v) : double(int32_t(v));
    }
    // The most values of `type` the rest of the file can hold (a bound for list lengths).
    uint64_t room(const std::string& type) const {
        const size_t left = d_.size() - std::min(d_.size(), ascii_ ? size_t(0) : p_);
        return ascii_ ? d_.size() / 2 + 1 : left / plyTypeSize(type);
    }

private:
    const std::string& d_;
    const std::string& path_;
    bool ascii_, big_;
    size_t p_;
    Tokens tk_;
    std::string t_;
};

// PLY: vertex x y z (any numeric type) and face vertex_indices lists; ascii or binary;
// other elements and properties are read past.
TriangleMesh readPly(const std::string& path) {
    const std::string d = readAll(path);
    const PlyHeader h = readPlyHeader(d, path);
    const bool ascii = h.format == "ascii";
    // No element may announce more than the rest of the file can hold.
    for (const PlyElement& e : h.elements) {
        if (e.count > 0 && e.props.empty())
            throw IoError(path + ": PLY element '" + e.name + "' has a count but no properties");
        size_t least = 0;
        for (const PlyProperty& pr : e.props) least += ascii ? 2 : plyTypeSize(pr.list ? pr.countType : pr.type);
        if (least && uint64_t(e.count) > (d.size() - h.body + 1) / least)
            throw IoError(path + " is cut off: element '" + e.name + "' announces " + std::to_string(e.count) +
                          " entries, more than the file holds");
    }
    PlyValues in(d, h, path);
    TriangleMesh m;
    std::vector<int64_t> faces;  // per face: its vertex count, then the indices (checked at the end)
    for (const PlyElement& e : h.elements) {
        const bool isVertex = e.name == "vertex", isFace = e.name == "face";
        const int ix = e.find("x"), iy = e.find("y"), iz = e.find("z");
        if (isVertex && (ix < 0 || iy < 0 || iz < 0))
            throw IoError(path + ": the PLY vertex element has no x, y and z properties, so there are no positions");
        int indices = -1;
        for (size_t i = 0; i < e.props.size(); ++i)
            if (e.props[i].list && (e.props[i].name == "vertex_indices" || e.props[i].name == "vertex_index")) indices = int(i);
        if (isFace && indices < 0 && e.count > 0)
            throw IoError(path + ": the PLY face element has no vertex_indices list, so there are no faces");
        for (int64_t i = 0; i < e.count; ++i) {
            double xyz[3] = {0, 0, 0};
            for (size_t k = 0; k < e.props.size(); ++k) {
                const PlyProperty& pr = e.props[k];
                if (!pr.list) {
                    const double v = in.next(pr.type);
                    if (int(k) == ix) xyz[0] = v;
                    if (int(k) == iy) xyz[1] = v;
                    if (int(k) == iz) xyz[2] = v;
                    continue;
                }
                const double kd = in.next(pr.countType);
                if (kd != std::floor(kd))
                    throw IoError(path + ": " + e.name + " " + std::to_string(i) + " has a list of " + std::to_string(kd) +
                                  " entries, not a whole number");
                if (!(kd >= 0) || double(in.room(pr.type)) < kd)
                    throw IoError(path + " is cut off: " + e.name + " " + std::to_string(i) + " has a list of " +
                                  wholeNumber(kd) + " entries");
                const bool keep = isFace && int(k) == indices;
                if (keep) faces.push_back(int64_t(kd));
                for (int64_t j = 0; j < int64_t(kd); ++j) {
                    const double x = in.next(pr.type);
                    if (!keep) continue;
                    if (!(x >= 0 && x < 4294967296.0) || x != std::floor(x))
                        throw IoError(path + ": face " + std::to_string(i) + " has vertex index " + std::to_string(x) +
                                      ", not a whole number from 0");
                    faces.push_back(int64_t(x));
                }
            }
            if (isVertex)
                addPoint(m, checkedPoint(xyz[0], xyz[1], xyz[2], [&] { return path + ": vertex " + std::to_string(i); }), path);
        }
    }
    std::vector<int64_t> idx;
    for (size_t p = 0, f = 0; p < faces.size(); p += size_t(faces[p]) + 1, ++f) {
        idx.assign(faces.begin() + long(p) + 1, faces.begin() + long(p) + 1 + long(faces[p]));
        for (int64_t v : idx)
            if (v >= int64_t(m.points.size()))
                throw IoError(path + ": face " + std::to_string(f) + " refers to vertex " + std::to_string(v) + " of " +
                              std::to_string(m.points.size()) + " (PLY indices start at 0)");
        addFan(m, idx);
    }
    return m;
}

// A triangle's area is zero exactly when its edge vectors' cross product is.
bool hasArea(const TriangleMesh& m, const std::array<uint32_t, 3>& t) {
    const auto& a = m.points[t[0]];
    const auto& b = m.points[t[1]];
    const auto& c = m.points[t[2]];
    const double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    return u[1] * v[2] - u[2] * v[1] != 0 || u[2] * v[0] - u[0] * v[2] != 0 || u[0] * v[1] - u[1] * v[0] != 0;
}

// Every corner on the plane of triangle t (exactly: orientation determinants of zero,
// as an axis-aligned flat part gives; a solid's farthest corner is far from zero).
bool flatAlong(const TriangleMesh& m, const std::array<uint32_t, 3>& t) {
    const auto& a = m.points[t[0]];
    const auto& b = m.points[t[1]];
    const auto& c = m.points[t[2]];
    const double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    const double n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    for (const auto& tri : m.triangles)
        for (uint32_t i : tri) {
            const auto& p = m.points[i];
            if (n[0] * (p[0] - a[0]) + n[1] * (p[1] - a[1]) + n[2] * (p[2] - a[2]) != 0) return false;
        }
    return true;
}

}  // namespace

bool isSurfaceMeshPath(const std::string& path) {
    const std::string e = extensionOf(path);
    return e == ".stl" || e == ".obj" || e == ".off" || e == ".ply";
}

TriangleMesh readSurfaceMesh(const std::string& path) {
    const std::string e = extensionOf(path);
    TriangleMesh m;
    if (e == ".stl") m = readStl(path);
    else if (e == ".obj") m = readObj(path);
    else if (e == ".off") m = readOff(path);
    else if (e == ".ply") m = readPly(path);
    else throw IoError(path + ": unknown surface mesh type (use .stl, .obj, .off or .ply)");
    if (m.triangles.empty()) throw IoError(path + " holds no triangles");
    const auto area = std::find_if(m.triangles.begin(), m.triangles.end(), [&](const auto& t) { return hasArea(m, t); });
    if (area == m.triangles.end())
        throw IoError(path + ": all " + std::to_string(m.triangles.size()) +
                      " triangles have zero area (their corners coincide or lie on one line): there is no surface");
    if (flatAlong(m, *area))
        throw IoError(path + ": all its vertices lie in one plane, so the surface encloses no volume");
    return m;
}

}  // namespace hexrefine::io
