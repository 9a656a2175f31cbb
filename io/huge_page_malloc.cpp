#include "io/huge_page_malloc.h"

#include <unistd.h>
#if defined(__GLIBC__)
#include <gnu/libc-version.h>
#include <malloc.h>
#endif

#include <algorithm>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include "core/sanitizer.h"

namespace hexrefine::io {

namespace {

constexpr const char* kTunable = "glibc.malloc.hugetlb";
bool execFailed = false;

// The value GLIBC_TUNABLES gives glibc.malloc.hugetlb ("name=value:name=value..."), or
// empty with `found` false.
std::string tunableValue(bool& found) {
    found = false;
    const char* env = std::getenv("GLIBC_TUNABLES");
    if (!env) return "";
    const std::string s = env, key = std::string(kTunable) + "=";
    for (size_t at = 0; at <= s.size();) {
        const size_t end = std::min(s.find(':', at), s.size());
        if (s.compare(at, key.size(), key) == 0) {
            found = true;
            return s.substr(at + key.size(), end - at - key.size());
        }
        at = end + 1;
    }
    return "";
}

// The checks below go unused in a sanitizer build or with another libc (obstacle()).
// Whether the environment variable says 0.
[[maybe_unused]] bool turnedOff(const char* name) {
    const char* v = std::getenv(name);
    return v && std::string(v) == "0";
}

[[maybe_unused]] bool kernelHasHugePages() {
    std::ifstream f("/sys/kernel/mm/transparent_hugepage/enabled");
    std::string mode;
    std::getline(f, mode);
    return mode.find("[always]") != std::string::npos || mode.find("[madvise]") != std::string::npos;
}

[[maybe_unused]] bool underValgrind() {
    const char* p = std::getenv("LD_PRELOAD");
    return p && std::string(p).find("vgpreload") != std::string::npos;
}

// Why malloc keeps its default pages here; empty when a restart would give it huge ones.
std::string obstacle() {
#if HEXREFINE_SANITIZER_ALLOCATOR
    return "a sanitizer's allocator replaces malloc";
#elif !defined(__GLIBC__)
    return "not glibc";
#else
    int major = 0, minor = 0;
    if (std::sscanf(gnu_get_libc_version(), "%d.%d", &major, &minor) != 2 || major < 2 || (major == 2 && minor < 35))
        return std::string("glibc ") + gnu_get_libc_version() + " has no " + kTunable;
    if (turnedOff("HEXREFINE_HUGE_PAGES")) return "HEXREFINE_HUGE_PAGES=0";
    if (!kernelHasHugePages()) return "the kernel's transparent huge pages are off";
    if (underValgrind()) return "under valgrind";
    if (execFailed) return "the restart with GLIBC_TUNABLES failed";
    return "";
#endif
}

}  // namespace

void restartWithHugePageMalloc(char** argv) {
    bool set = false;
    tunableValue(set);
    if (set || !obstacle().empty()) return;
    const char* old = std::getenv("GLIBC_TUNABLES");
    const std::string before = old ? old : "";
    const std::string now = (old && *old ? before + ":" : std::string()) + kTunable + "=1";
    setenv("GLIBC_TUNABLES", now.c_str(), 1);
    execv("/proc/self/exe", argv);
    // Still here: go on as before, with malloc's default pages.
    execFailed = true;
    if (old) setenv("GLIBC_TUNABLES", before.c_str(), 1);
    else unsetenv("GLIBC_TUNABLES");
}

void keepFreedMemory() {
#if defined(__GLIBC__) && !HEXREFINE_SANITIZER_ALLOCATOR
    if (turnedOff("HEXREFINE_KEEP_FREED")) return;
    mallopt(M_MMAP_THRESHOLD, 32 << 20);  // glibc's largest: bigger blocks are still mapped
    mallopt(M_TRIM_THRESHOLD, INT_MAX);
#endif
}

std::string hugePageMallocState() {
    bool set = false;
    const std::string v = tunableValue(set);
    if (set) {
        const std::string given = std::string("GLIBC_TUNABLES ") + kTunable + "=" + v;
        if (v == "1") return "malloc: transparent huge pages (" + given + ")";
        if (v == "2") return "malloc: hugetlbfs pages (" + given + ")";
        return "malloc: default pages (" + given + ")";
    }
    const std::string why = obstacle();
    return "malloc: default pages (" + (why.empty() ? std::string("not restarted") : why) + ")";
}

}  // namespace hexrefine::io
