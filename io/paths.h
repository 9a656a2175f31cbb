// paths.h: file-name helpers shared by the readers, the writers and the CLI.
#pragma once

#include <cctype>
#include <string>

namespace hexrefine::io {

// The extension of a path's file name, lower-cased, with the dot ("" if none).
inline std::string extensionOf(const std::string& path) {
    const auto slash = path.find_last_of('/');
    const auto dot = path.find_last_of('.');
    if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
    std::string e = path.substr(dot);
    for (char& c : e) c = char(std::tolower(static_cast<unsigned char>(c)));
    return e;
}

// The pieces of a .pvtu output written by P ranks: "dir/m.pvtu" has "m_0.vtu" ... (rank
// zero-padded to the width of P - 1, so that they sort), next to it; names relative to
// the .pvtu's folder.
inline std::string pieceName(const std::string& pvtu, int rank, int P) {
    const auto slash = pvtu.find_last_of('/');
    const std::string file = slash == std::string::npos ? pvtu : pvtu.substr(slash + 1);
    const auto dot = file.find_last_of('.');
    std::string r = std::to_string(rank);
    const size_t width = std::to_string(P - 1).size();
    if (r.size() < width) r.insert(0, width - r.size(), '0');
    return file.substr(0, dot) + "_" + r + ".vtu";
}
// A rank's file of a per-rank Exodus set, as SEACAS names them: FILE.P.r, r zero-padded
// to the width of P (mesh.exo.4.0 ... mesh.exo.4.3; mesh.exo.12.00 ... mesh.exo.12.11).
inline std::string rankFileName(const std::string& path, int rank, int P) {
    std::string r = std::to_string(rank);
    const size_t width = std::to_string(P).size();
    if (r.size() < width) r.insert(0, width - r.size(), '0');
    return path + "." + std::to_string(P) + "." + r;
}
inline std::string folderOf(const std::string& path) {
    const auto slash = path.find_last_of('/');
    return slash == std::string::npos ? "" : path.substr(0, slash + 1);
}

}  // namespace hexrefine::io
