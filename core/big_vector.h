// big_vector.h: vectors for the mesh's big arrays.
//
// A mesh is a few large arrays written once, in parallel. Two things matter for speed
// there: not zero-filling memory that is about to be overwritten (resize default-
// initialises instead), and not taking a page fault per 4 KiB (large blocks ask the
// kernel for transparent huge pages). Otherwise a plain std::vector.
#pragma once

#include <sys/mman.h>

#include <cstddef>
#include <cstdlib>
#include <new>
#include <type_traits>
#include <vector>

namespace hexrefine {

// Opt-in: BigVector<T>::resize may leave T's member initialisers unrun. Only for plain
// data (trivially copyable and destructible) whose big arrays are always written in full.
template <typename T>
struct LeaveUnset : std::false_type {};

template <typename T>
struct BigAllocator {
    using value_type = T;
    BigAllocator() = default;
    template <typename U>
    BigAllocator(const BigAllocator<U>&) {}

    static constexpr size_t kHuge = size_t(2) << 20;

    T* allocate(size_t n) {
        const size_t bytes = n * sizeof(T);
        if (bytes < kHuge) {
            void* p = std::malloc(bytes ? bytes : 1);
            if (!p) throw std::bad_alloc();
            return static_cast<T*>(p);
        }
        const size_t rounded = (bytes + kHuge - 1) / kHuge * kHuge;
        void* p = std::aligned_alloc(kHuge, rounded);
        if (!p) throw std::bad_alloc();
        madvise(p, rounded, MADV_HUGEPAGE);
        return static_cast<T*>(p);
    }
    void deallocate(T* p, size_t) { std::free(p); }

    // resize() leaves new elements unset: no zero fill of memory about to be
    // overwritten. Types with nothing to initialise are untouched anyway; plain data
    // with member initialisers (Key) opts in through LeaveUnset, so its pages are first
    // touched by the parallel loop that writes them, on every core, not in resize.
    // Every big array is written in full right after it is sized.
    template <typename U>
    void construct(U* p) noexcept {
        if constexpr (!LeaveUnset<U>::value) ::new (static_cast<void*>(p)) U;
    }
    template <typename U, typename... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }

    template <typename U>
    friend bool operator==(const BigAllocator&, const BigAllocator<U>&) { return true; }
    template <typename U>
    friend bool operator!=(const BigAllocator&, const BigAllocator<U>&) { return false; }
};

template <typename T>
using BigVector = std::vector<T, BigAllocator<T>>;

// Frees a vector's memory now. clear() keeps it, and so does `v = {}`: that assigns an
// empty initializer list, which keeps the buffer.
template <typename V>
void release(V* v) {
    if (v) V().swap(*v);
}

}  // namespace hexrefine
