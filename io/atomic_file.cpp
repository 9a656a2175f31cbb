#include "io/atomic_file.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>

namespace hexrefine::io {

namespace {

std::string directoryOf(const std::string& p) {
    const auto s = p.find_last_of('/');
    return s == std::string::npos ? std::string(".") : (s == 0 ? std::string("/") : p.substr(0, s));
}

std::string baseOf(const std::string& p) {
    const auto s = p.find_last_of('/');
    return s == std::string::npos ? p : p.substr(s + 1);
}

}  // namespace

AtomicFile::AtomicFile(const std::string& destination) : dest_(destination) {
    if (dest_.empty()) throw IoError("empty output path");
    temp_ = directoryOf(dest_) + "/." + baseOf(dest_) + ".tmp" + std::to_string(getpid());
}

AtomicFile::~AtomicFile() {
    if (!done_) std::remove(temp_.c_str());
}

void AtomicFile::commit() {
    if (std::rename(temp_.c_str(), dest_.c_str()) != 0)
        throw IoError("cannot move the finished file into place at " + dest_ + ": " + std::strerror(errno));
    done_ = true;
}

void checkWritable(const std::string& path) {
    AtomicFile probe(path);
    std::ofstream f(probe.tempPath(), std::ios::binary);
    if (!f)
        throw IoError("cannot write " + path + ": " + std::strerror(errno) +
                      " (check that the directory exists and is writable)");
}

}  // namespace hexrefine::io
