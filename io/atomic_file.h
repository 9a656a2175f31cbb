// atomic_file.h: outputs appear whole or not at all.
//
// Writers write to a temporary file next to the destination and rename it into place
// only when everything succeeded, so a failed or interrupted run never leaves a
// half-written mesh behind. The destructor removes the temporary if commit() was not
// reached.
#pragma once

#include <stdexcept>
#include <string>

namespace hexrefine::io {

class AtomicFile {
public:
    explicit AtomicFile(const std::string& destination);
    ~AtomicFile();
    AtomicFile(const AtomicFile&) = delete;
    AtomicFile& operator=(const AtomicFile&) = delete;

    const std::string& tempPath() const { return temp_; }
    const std::string& destination() const { return dest_; }
    void commit();  // rename into place; throws IoError on failure

private:
    std::string dest_, temp_;
    bool done_ = false;
};

// Fails early, with a clear message, if `path` cannot be created (missing directory,
// no permission); leaves nothing behind.
void checkWritable(const std::string& path);

struct IoError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

}  // namespace hexrefine::io
