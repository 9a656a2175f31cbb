// output_file.h: a buffered binary output file that reports every failure.
//
// The writers stream large arrays; a 4 MiB buffer keeps the write calls big, and every
// short write or failed close (a full disk) becomes an IoError naming the file.
#pragma once

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include "io/atomic_file.h"

namespace hexrefine::io {

class OutputFile {
public:
    explicit OutputFile(const std::string& path) : path_(path) {
        f_ = std::fopen(path.c_str(), "wb");
        if (!f_) throw IoError("cannot write " + path + ": " + std::strerror(errno));
        std::setvbuf(f_, nullptr, _IOFBF, size_t(1) << 22);
    }
    ~OutputFile() {
        if (f_) std::fclose(f_);
    }
    OutputFile(const OutputFile&) = delete;
    OutputFile& operator=(const OutputFile&) = delete;

    void write(const void* p, size_t n) {
        if (n && std::fwrite(p, 1, n, f_) != n) throw IoError("write failed for " + path_ + ": " + std::strerror(errno));
    }
    void text(const std::string& s) { write(s.data(), s.size()); }
    template <typename T>
    void value(T v) {
        write(&v, sizeof v);
    }
    void close() {
        const int rc = std::fclose(f_);
        f_ = nullptr;
        if (rc != 0) throw IoError("write failed for " + path_ + ": " + std::strerror(errno));
    }

private:
    std::string path_;
    FILE* f_ = nullptr;
};

}  // namespace hexrefine::io
