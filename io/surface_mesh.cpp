#include "io/paths.h"
#include "io/surface_mesh.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <unordered_map>

#include "io/atomic_file.h"

namespace hexrefine::io {

namespace {



std::string readAll(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    if (!f) throw IoError("cannot open " + path + ": " + std::strerror(errno));
    return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

// Whitespace-separated tokens with line tracking, for the ascii formats.
class Tokens {
public:
    Tokens(const std::string& d, size_t at = 0) : d_(d), p_(at) {}
    bool next(std::string& t) {
        while (p_ < d_.size() && std::isspace(uint8_t(d_[p_]))) ++p_;
        if (p_ >= d_.size()) return false;
        const size_t b = p_;
        while (p_ < d_.size() && !std::isspace(uint8_t(d_[p_]))) ++p_;
        t.assign(d_, b, p_ - b);
        return true;
    }
    size_t pos() const { return p_; }

private:
    const std::string& d_;
    size_t p_;
};

float toFloat(const std::string& s, const std::string& path) {
    char* e = nullptr;
    const float v = std::strtof(s.c_str(), &e);
    if (e == s.c_str() || *e || !std::isfinite(v)) throw IoError(path + ": '" + s + "' is not a finite coordinate");
    return v;
}

// An index; OBJ's "v/vt/vn" form is allowed where `objForm`.
int64_t toInt(const std::string& s, const std::string& path, bool objForm = true) {
    char* e = nullptr;
    errno = 0;
    const long long v = std::strtoll(s.c_str(), &e, 10);
    if (e == s.c_str() || errno == ERANGE || (*e && !(objForm && *e == '/')))
        throw IoError(path + ": '" + s + "' is not an index");
    return v;
}

void addPolygon(TriangleMesh& m, const std::vector<int64_t>& idx, const std::string& path) {
    for (int64_t i : idx)
        if (i < 0 || i >= int64_t(m.points.size()))
            throw IoError(path + ": a face refers to vertex " + std::to_string(i + 1) + " of " +
                          std::to_string(m.points.size()) + " (is the file cut off?)");
    for (size_t k = 1; k + 1 < idx.size(); ++k)
        m.triangles.push_back({uint32_t(idx[0]), uint32_t(idx[k]), uint32_t(idx[k + 1])});
}

TriangleMesh weld(const std::vector<std::array<float, 3>>& corners, const std::string& path) {
    TriangleMesh m;
    std::map<std::array<float, 3>, uint32_t> ids;
    for (size_t t = 0; t + 2 < corners.size(); t += 3) {
        std::array<uint32_t, 3> tri;
        for (int k = 0; k < 3; ++k) {
            auto it = ids.emplace(corners[t + size_t(k)], uint32_t(m.points.size())).first;
            if (it->second == m.points.size()) m.points.push_back(corners[t + size_t(k)]);
            tri[size_t(k)] = it->second;
        }
        m.triangles.push_back(tri);
    }
    (void)path;
    return m;
}

TriangleMesh readStl(const std::string& path) {
    const std::string d = readAll(path);
    // Binary if the size matches the triangle count (some binary files start "solid").
    if (d.size() >= 84) {
        uint32_t n;
        std::memcpy(&n, d.data() + 80, 4);
        const bool sizeMatches = d.size() == 84 + size_t(n) * 50;
        const bool looksAscii = d.compare(0, 5, "solid") == 0 && d.find("facet") != std::string::npos;
        if (sizeMatches || !looksAscii) {
            if (d.size() < 84 + size_t(n) * 50)
                throw IoError(path + " is cut off: its header announces " + std::to_string(n) + " triangles but only " +
                              std::to_string((d.size() - 84) / 50) + " are there");
            std::vector<std::array<float, 3>> corners;
            corners.reserve(size_t(n) * 3);
            for (uint32_t t = 0; t < n; ++t)
                for (int k = 0; k < 3; ++k) {
                    std::array<float, 3> p;
                    std::memcpy(p.data(), d.data() + 84 + size_t(t) * 50 + 12 + size_t(k) * 12, 12);
                    for (float v : p)
                        if (!std::isfinite(v)) throw IoError(path + ": triangle " + std::to_string(t) + " has a non-finite vertex");
                    corners.push_back(p);
                }
            return weld(corners, path);
        }
    }
    if (d.compare(0, 5, "solid") != 0) throw IoError(path + " is neither a binary nor an ascii STL file");
    Tokens tk(d);
    std::string t;
    std::vector<std::array<float, 3>> corners;
    int inLoop = -1;
    bool ended = false;
    while (tk.next(t)) {
        if (t == "vertex") {
            std::string x, y, z;
            if (!tk.next(x) || !tk.next(y) || !tk.next(z)) throw IoError(path + " is cut off inside a vertex");
            corners.push_back({toFloat(x, path), toFloat(y, path), toFloat(z, path)});
            if (inLoop >= 0) ++inLoop;
        } else if (t == "loop") {
            inLoop = 0;
        } else if (t == "endloop") {
            if (inLoop != 3) throw IoError(path + ": a facet with " + std::to_string(inLoop) + " vertices (need 3)");
            inLoop = -1;
        } else if (t == "endsolid") {
            ended = true;
        }
    }
    if (inLoop >= 0 || !ended) throw IoError(path + " is cut off (no endsolid)");
    return weld(corners, path);
}

TriangleMesh readObj(const std::string& path) {
    const std::string d = readAll(path);
    TriangleMesh m;
    std::istringstream in(d);
    std::string line;
    size_t lineNo = 0;
    while (std::getline(in, line)) {
        ++lineNo;
        std::istringstream ls(line);
        std::string tag;
        if (!(ls >> tag)) continue;
        if (tag == "v") {
            std::string x, y, z;
            if (!(ls >> x >> y >> z)) throw IoError(path + ":" + std::to_string(lineNo) + ": a vertex needs x y z (is the file cut off?)");
            m.points.push_back({toFloat(x, path), toFloat(y, path), toFloat(z, path)});
        } else if (tag == "f") {
            std::vector<int64_t> idx;
            std::string v;
            while (ls >> v) {
                int64_t i = toInt(v, path);
                i = i < 0 ? int64_t(m.points.size()) + i : i - 1;
                idx.push_back(i);
            }
            if (idx.size() < 3)
                throw IoError(path + ":" + std::to_string(lineNo) + ": a face needs 3 or more vertices (is the file cut off?)");
            addPolygon(m, idx, path);
        }
    }
    return m;
}

// OFF: "OFF", then "V F E", V vertex lines and F face lines "k i1 .. ik [colour]";
// '#' comments. Line-based, so per-face colours and per-vertex extras are skipped.
TriangleMesh readOff(const std::string& path) {
    const std::string d = readAll(path);
    std::istringstream in(d);
    std::string line;
    auto nextLine = [&](std::vector<std::string>& tok) {
        while (std::getline(in, line)) {
            const auto h = line.find('#');
            if (h != std::string::npos) line.resize(h);
            std::istringstream ls(line);
            tok.clear();
            std::string t;
            while (ls >> t) tok.push_back(t);
            if (!tok.empty()) return true;
        }
        return false;
    };
    std::vector<std::string> tok;
    if (!nextLine(tok) || tok[0].find("OFF") == std::string::npos)
        throw IoError(path + " is not an OFF file (no OFF header)");
    if (tok[0] != "OFF")
        throw IoError(path + ": OFF variant '" + tok[0] + "' is not supported (plain OFF only)");
    tok.erase(tok.begin());  // the counts may follow on the same line
    if (tok.empty() && !nextLine(tok)) throw IoError(path + " is cut off in its header");
    if (tok.size() < 2) throw IoError(path + ": the OFF header needs vertex and face counts");
    const int64_t V = toInt(tok[0], path, false), Fc = toInt(tok[1], path, false);
    if (V < 0 || Fc < 0) throw IoError(path + ": negative counts in the OFF header");
    if (V > int64_t(d.size()) || Fc > int64_t(d.size()))
        throw IoError(path + " is cut off: its header announces more vertices or faces than the file can hold");
    TriangleMesh m;
    for (int64_t i = 0; i < V; ++i) {
        if (!nextLine(tok) || tok.size() < 3)
            throw IoError(path + " is cut off: " + std::to_string(i) + " of " + std::to_string(V) + " vertices");
        m.points.push_back({toFloat(tok[0], path), toFloat(tok[1], path), toFloat(tok[2], path)});
    }
    for (int64_t f = 0; f < Fc; ++f) {
        if (!nextLine(tok)) throw IoError(path + " is cut off: " + std::to_string(f) + " of " + std::to_string(Fc) + " faces");
        const int64_t k = toInt(tok[0], path, false);
        if (k < 0 || k + 1 > int64_t(tok.size())) throw IoError(path + " is cut off inside face " + std::to_string(f));
        std::vector<int64_t> idx;
        for (int64_t i = 1; i <= k; ++i) idx.push_back(toInt(tok[size_t(i)], path, false));
        if (k >= 3) addPolygon(m, idx, path);
    }
    return m;
}

// PLY: vertex x y z (float/double) and face vertex_indices lists; ascii or binary.
TriangleMesh readPly(const std::string& path) {
    const std::string d = readAll(path);
    if (d.compare(0, 3, "ply") != 0) throw IoError(path + " is not a PLY file");
    const size_t endHeader = d.find("end_header");
    if (endHeader == std::string::npos) throw IoError(path + " is cut off in its header");
    size_t body = d.find('\n', endHeader);
    if (body == std::string::npos) throw IoError(path + " is cut off after its header");
    ++body;
    std::istringstream hs(d.substr(0, endHeader));
    std::string line, format;
    struct Prop {
        std::string name, type, countType;
        bool list = false;
    };
    struct Element {
        std::string name;
        int64_t count = 0;
        std::vector<Prop> props;
    };
    std::vector<Element> elems;
    while (std::getline(hs, line)) {
        std::istringstream ls(line);
        std::string w;
        ls >> w;
        if (w == "format") ls >> format;
        else if (w == "element") {
            Element e;
            if (!(ls >> e.name >> e.count) || e.count < 0)
                throw IoError(path + ": bad PLY element line '" + line + "'");
            elems.push_back(e);
        } else if (w == "property" && !elems.empty()) {
            Prop p;
            ls >> p.type;
            if (p.type == "list") {
                p.list = true;
                ls >> p.countType >> p.type;
            }
            ls >> p.name;
            elems.back().props.push_back(p);
        }
    }
    auto size = [](const std::string& t) -> size_t {
        if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
        if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
        if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
        if (t == "double" || t == "float64") return 8;
        return 0;
    };
    const bool ascii = format == "ascii", big = format == "binary_big_endian";
    if (!ascii && format != "binary_little_endian" && !big) throw IoError(path + ": unknown PLY format '" + format + "'");
    size_t p = body;
    Tokens tk(d, body);
    // No element may announce more than the rest of the file can hold.
    for (const Element& e : elems) {
        if (e.count > 0 && e.props.empty())
            throw IoError(path + ": PLY element '" + e.name + "' has a count but no properties");
        size_t least = 0;
        for (const Prop& pr : e.props) least += ascii ? 2 : std::max<size_t>(1, size(pr.list ? pr.countType : pr.type));
        if (least && uint64_t(e.count) > (d.size() - body) / least)
            throw IoError(path + " is cut off: element '" + e.name + "' announces " + std::to_string(e.count) +
                          " entries, more than the file holds");
    }
    auto readValue = [&](const std::string& type) -> double {
        if (ascii) {
            std::string t;
            if (!tk.next(t)) throw IoError(path + " is cut off");
            char* end = nullptr;
            const double v = std::strtod(t.c_str(), &end);
            if (end == t.c_str() || *end) throw IoError(path + ": '" + t + "' is not a number");
            return v;
        }
        const size_t n = size(type);
        if (!n) throw IoError(path + ": unsupported PLY type '" + type + "'");
        if (p + n > d.size()) throw IoError(path + " is cut off");
        uint8_t b[8];
        std::memcpy(b, d.data() + p, n);
        if (big) std::reverse(b, b + n);
        p += n;
        if (type == "float" || type == "float32") { float v; std::memcpy(&v, b, 4); return v; }
        if (type == "double" || type == "float64") { double v; std::memcpy(&v, b, 8); return v; }
        if (n == 1) return type[0] == 'u' ? double(b[0]) : double(int8_t(b[0]));
        if (n == 2) { uint16_t v; std::memcpy(&v, b, 2); return type[0] == 'u' ? double(v) : double(int16_t(v)); }
        uint32_t v;
        std::memcpy(&v, b, 4);
        return type[0] == 'u' ? double(v) : double(int32_t(v));
    };
    TriangleMesh m;
    for (const Element& e : elems) {
        for (int64_t i = 0; i < e.count; ++i) {
            std::array<float, 3> xyz{0, 0, 0};
            std::vector<int64_t> idx;
            for (const Prop& pr : e.props) {
                if (pr.list) {
                    const double kd = readValue(pr.countType);
                    if (!(kd >= 0 && kd <= 1e6) || kd != std::floor(kd))
                        throw IoError(path + ": a PLY list of " + std::to_string(kd) + " entries");
                    const int64_t k = int64_t(kd);
                    std::vector<int64_t> vals;
                    for (int64_t j = 0; j < k; ++j) {
                        const double x = readValue(pr.type);
                        if (!(std::abs(x) < 4e18)) throw IoError(path + ": a PLY index out of range");
                        vals.push_back(int64_t(x));
                    }
                    if (e.name == "face" && (pr.name == "vertex_indices" || pr.name == "vertex_index")) idx = vals;
                } else {
                    const double v = readValue(pr.type);
                    if (e.name == "vertex") {
                        if (pr.name == "x") xyz[0] = float(v);
                        if (pr.name == "y") xyz[1] = float(v);
                        if (pr.name == "z") xyz[2] = float(v);
                    }
                }
            }
            if (e.name == "vertex") {
                for (float v : xyz)
                    if (!std::isfinite(v)) throw IoError(path + ": vertex " + std::to_string(i) + " is not finite");
                m.points.push_back(xyz);
            }
            if (e.name == "face" && idx.size() >= 3) addPolygon(m, idx, path);
        }
    }
    return m;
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
    return m;
}

}  // namespace hexrefine::io
