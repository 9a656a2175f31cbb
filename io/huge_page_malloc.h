// huge_page_malloc.h: glibc's malloc in transparent huge pages, for the command line.
//
// A mesh is built in large arrays, each touched once. With 4 KiB pages every 4 KiB of
// them costs a page fault (on the VM this project is measured on, 8 us each: 2 s per
// GiB); 2 MiB pages take 512 times fewer. The mesh's own big arrays ask for huge pages
// (core/big_vector.h), but OpenVDB's trees, HDF5's chunk buffers and every smaller
// vector come from malloc, and glibc's malloc asks for them only when the environment
// says GLIBC_TUNABLES=glibc.malloc.hugetlb=1 (glibc 2.35 and later), which it reads once,
// as the process starts. So the tool starts itself again, once, with that set: measured
// on the 96^3 shell case (median of 5, the README's table), 1.30 s to 0.94 s at 2 threads
// and 2.03 s to 1.62 s at 1, for the ~60 ms of loading the binary twice. Peak memory is
// about the same.
//
// Not done when the user's GLIBC_TUNABLES already says glibc.malloc.hugetlb (theirs is
// kept), when HEXREFINE_HUGE_PAGES=0, when the kernel's transparent huge pages are off,
// under valgrind (the new process would leave it), in a sanitizer build (its allocator
// replaces malloc), or with any other libc.
#pragma once

#include <string>

namespace hexrefine::io {

// First thing in main, before MPI or threads start: does not return when it starts the
// process again; returns when there is nothing to do or the exec failed (the run then
// goes on with malloc's default pages).
void restartWithHugePageMalloc(char** argv);

// For a rank of a distributed run, before it allocates: blocks under 32 MB come from
// the heap and stay there when freed, for the next ones (glibc maps a block past its
// adaptive threshold anew each time and unmaps it on free, so each reuse faults its
// pages in again). A rank builds and frees many such arrays (per-node ids, owners and
// maps of its FE piece, the joined write's windows). Measured on the 96^3 shell at
// 2 ranks x 1 thread with a joined .exo (warm, 4 runs each): 0.99 s to 0.92 s, rank
// peaks 450 and 430 MB to 456 and 455. A plain run gains nothing measurable and peaks
// 7% higher, so it keeps glibc's defaults. HEXREFINE_KEEP_FREED=0 turns it off.
void keepFreedMemory();

// One line for --version: whether this process's malloc uses huge pages, and why not.
std::string hugePageMallocState();

}  // namespace hexrefine::io
