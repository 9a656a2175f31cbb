#include "io/atomic_file.h"

#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstdlib>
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

// Unique within the process (two AtomicFiles for one path never share a temporary)
// and across processes (the pid).
std::string uniqueSuffix(const char* what) {
    static std::atomic<uint64_t> counter{0};
    return std::string(".") + what + std::to_string(getpid()) + "-" + std::to_string(counter.fetch_add(1));
}

// The temporaries of live AtomicFiles, for removeTemporariesNow() in a signal handler:
// fixed slots, claimed and released with atomics, so the handler needs no lock and no
// allocation. A process holding more at once (it never does) leaves the rest unlisted.
constexpr size_t kSlots = 256;
std::atomic<const char*> liveTemporaries[kSlots];

size_t listTemporary(const char* path) {
    for (size_t i = 0; i < kSlots; ++i) {
        const char* expected = nullptr;
        if (liveTemporaries[i].compare_exchange_strong(expected, path)) return i;
    }
    return kSlots;
}

void unlistTemporary(size_t slot) {
    if (slot < kSlots) liveTemporaries[slot].store(nullptr);
}

// A stop signal that arrives while files are being moved into place waits for the move
// to end (on whichever thread it lands), so a destination is never left half-replaced
// nor a backup behind. The handler records the signal before it looks at the count and
// a commit lowers the count before it looks at the signal: one of them always acts.
std::atomic<int> commitsRunning{0};
std::atomic<int> deferredSignal{0};

class CommitInProgress {
public:
    CommitInProgress() { commitsRunning.fetch_add(1); }
    ~CommitInProgress() {
        if (commitsRunning.fetch_sub(1) == 1)
            if (const int sig = deferredSignal.exchange(0)) ::raise(sig);
    }
};

void onStopSignal(int sig) {
    deferredSignal.store(sig);
    if (commitsRunning.load() > 0) return;
    removeTemporariesNow();
    ::signal(sig, SIG_DFL);
    ::raise(sig);
}

bool exists(const std::string& p) {
    struct stat st;
    return ::lstat(p.c_str(), &st) == 0;
}

bool isDirectory(const std::string& p) {
    struct stat st;
    return ::stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

}  // namespace

AtomicFile::AtomicFile(const std::string& destination) : dest_(destination) {
    if (dest_.empty()) throw IoError("empty output path");
    temp_ = directoryOf(dest_) + "/." + baseOf(dest_) + uniqueSuffix("tmp");
    slot_ = listTemporary(temp_.c_str());
}

AtomicFile::~AtomicFile() {
    if (!done_) std::remove(temp_.c_str());
    unlistTemporary(slot_);
}

void AtomicFile::commit() {
    CommitInProgress moving;
    if (std::rename(temp_.c_str(), dest_.c_str()) != 0)
        throw IoError("cannot move the finished file into place at " + dest_ + ": " + std::strerror(errno));
    done_ = true;
    unlistTemporary(slot_);
}

void removeTemporariesNow() noexcept {
    for (auto& slot : liveTemporaries)
        if (const char* p = slot.load()) ::unlink(p);
}

void removeTemporariesOnStopSignals() {
    for (int sig : {SIGINT, SIGTERM, SIGHUP, SIGQUIT}) {
        struct sigaction now;
        if (::sigaction(sig, nullptr, &now) == 0 && now.sa_handler == SIG_IGN) continue;  // nohup, a background job
        ::signal(sig, onStopSignal);
    }
}

AtomicFile& CommitGroup::add(const std::string& destination) {
    files_.push_back(std::make_unique<AtomicFile>(destination));
    return *files_.back();
}

void CommitGroup::commitAll() {
    CommitInProgress moving;
    struct Step {
        AtomicFile* file;
        std::string backup;  // where the earlier destination waits; empty if there was none
        bool placed = false;
    };
    std::vector<Step> steps;
    for (auto& f : files_) steps.push_back({f.get(), "", false});
    auto rollback = [&] {
        for (auto it = steps.rbegin(); it != steps.rend(); ++it) {
            if (it->placed) std::rename(it->file->dest_.c_str(), it->file->temp_.c_str());  // temp removed by ~AtomicFile
            if (!it->backup.empty()) std::rename(it->backup.c_str(), it->file->dest_.c_str());
        }
    };
    for (Step& st : steps) {
        const std::string& d = st.file->dest_;
        if (isDirectory(d)) {
            rollback();
            throw IoError("cannot write " + d + ": it is a directory; no output was changed");
        }
        if (exists(d)) {
            st.backup = directoryOf(d) + "/." + baseOf(d) + uniqueSuffix("old");
            if (std::rename(d.c_str(), st.backup.c_str()) != 0) {
                const std::string why = std::strerror(errno);
                st.backup.clear();
                rollback();
                throw IoError("cannot replace " + d + ": " + why + "; no output was changed");
            }
        }
        if (std::rename(st.file->temp_.c_str(), d.c_str()) != 0) {
            const std::string why = std::strerror(errno);
            rollback();
            throw IoError("cannot move the finished file into place at " + d + ": " + why + "; no output was changed");
        }
        st.placed = true;
    }
    for (Step& st : steps) {
        st.file->done_ = true;
        unlistTemporary(st.file->slot_);
        if (!st.backup.empty()) std::remove(st.backup.c_str());
    }
}

void checkWritable(const std::string& path) {
    if (isDirectory(path))
        throw IoError("cannot write " + path + ": it is a directory; give a file name such as " +
                      (path.empty() || path.back() == '/' ? path : path + "/") + "mesh.exo");
    AtomicFile probe(path);
    std::ofstream f(probe.tempPath(), std::ios::binary);
    if (!f)
        throw IoError("cannot write " + path + ": " + std::strerror(errno) +
                      " (check that the directory exists and is writable)");
}

std::string canonicalDestination(const std::string& path) {
    char buf[PATH_MAX];
    const std::string dir = directoryOf(path);
    const char* real = ::realpath(dir.c_str(), buf);
    return (real ? std::string(real) : dir) + "/" + baseOf(path);
}

}  // namespace hexrefine::io
