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

}  // namespace hexrefine::io
