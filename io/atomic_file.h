// atomic_file.h: outputs appear whole or not at all.
//
// Writers write to a temporary file next to the destination and rename it into place
// only when everything succeeded, so a failed or interrupted run never leaves a
// half-written mesh behind. The destructor removes the temporary if commit() was not
// reached. A CommitGroup moves several finished files into place together: if one
// rename fails, the ones already moved are undone and earlier files restored.
#pragma once

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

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
    friend class CommitGroup;
    std::string dest_, temp_;
    bool done_ = false;
    size_t slot_;  // in the list removeTemporariesNow() reads
};

// All-or-nothing commit of several files (the meshes, images and report of one run).
class CommitGroup {
public:
    AtomicFile& add(const std::string& destination);
    // Moves every file into place, or none: existing destinations are kept aside until
    // all renames succeeded and put back if one failed. Throws IoError on failure.
    void commitAll();
    size_t size() const { return files_.size(); }

private:
    std::vector<std::unique_ptr<AtomicFile>> files_;
};

// Removes the temporary file of every AtomicFile not yet committed: async-signal-safe
// (unlink only; no lock, no allocation).
void removeTemporariesNow() noexcept;

// For a program (the CLI calls it; a library leaves signals to its host): on SIGINT,
// SIGTERM, SIGHUP or SIGQUIT, remove the temporaries, then die of the signal as if it were
// unhandled. A signal during a commit waits until the files are in place. Signals the
// process was started ignoring (nohup) stay ignored.
void removeTemporariesOnStopSignals();

// Fails early, with a clear message, if `path` cannot be created (missing directory,
// no permission, a directory of that name); leaves nothing behind.
void checkWritable(const std::string& path);

// The file a path names, independent of spelling: the real path of its directory and
// its base name ("out/../m.vtu" and "./m.vtu" give the same). For duplicate checks.
std::string canonicalDestination(const std::string& path);

struct IoError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

}  // namespace hexrefine::io
