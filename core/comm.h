// comm.h: what the engine asks of the other ranks, and nothing more.
//
// The refinement is written once, for a rank that holds a box of the grid (core/partition.h).
// It talks to the other ranks through this interface only: point-to-point byte messages
// in rounds that every rank enters together, and reductions of 64-bit integers. dist/
// implements it over MPI (dist/mpi_comm.h) and over threads of one process for tests
// (dist/thread_comm.h); a plain run has no Comm at all and skips every exchange.
// Collective: every rank calls the same functions in the same order.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/big_vector.h"
#include "core/errors.h"

namespace hexrefine {

// A message: large ones (the joined files' windows) come in huge pages and are not
// zero-filled before they are written over (core/big_vector.h).
using Bytes = BigVector<char>;

// Sizes a buffer kept from message to message for n bytes. It grows anew rather than by
// reallocating, which would copy what it held; with `letGo`, it is also let go once past
// twice n, so that one kept per sender does not stay at that sender's largest message.
inline void sizeKept(Bytes& b, size_t n, bool letGo) {
    if (n > b.capacity() || (letGo && b.capacity() > 2 * n)) Bytes().swap(b);
    b.resize(n);
}

class Comm {
public:
    virtual ~Comm() = default;
    virtual int rank() const = 0;
    virtual int size() const = 0;
    // Sends each (rank, bytes) of `sends` and returns, in the order of `from`, what each
    // of those ranks sent to this one. A rank in `from` must send exactly one message to
    // this rank in the same round (possibly empty); self-sends are allowed.
    virtual std::vector<Bytes> exchange(const std::vector<std::pair<int, Bytes>>& sends, const std::vector<int>& from) = 0;
    // The same, received into `got` (one per rank of `from`), whose buffers keep their
    // memory: a caller that keeps `got` from one round to the next takes no new pages
    // for its messages.
    virtual void exchangeInto(const std::vector<std::pair<int, Bytes>>& sends, const std::vector<int>& from,
                              std::vector<Bytes>& got) {
        got = exchange(sends, from);
    }
    // Element-wise over all ranks, the same result on every rank.
    virtual void sum(std::vector<int64_t>& values) = 0;
    virtual void max(std::vector<int64_t>& values) = 0;
    // Bytes sent and received through exchange() so far, for the report.
    int64_t bytesSent = 0, bytesReceived = 0;
    // True while the ranks run a stage in lockstep: a failure on one rank there leaves the
    // others waiting for it, so whoever catches it must end every rank (MPI_Abort).
    // Outside it, every rank runs the same checks on the same data and fails alike.
    bool inLockstep = false;

    int64_t sum(int64_t v) {
        std::vector<int64_t> x{v};
        sum(x);
        return x[0];
    }
    int64_t max(int64_t v) {
        std::vector<int64_t> x{v};
        max(x);
        return x[0];
    }
    // Rank `root` receives every rank's bytes (in rank order); the others get nothing.
    // The root keeps its own bytes rather than sending them to itself (a copy: the
    // joined files' windows are megabytes each).
    std::vector<Bytes> gather(Bytes mine, int root) {
        if (rank() != root) {
            exchange({{root, std::move(mine)}}, {});
            return {};
        }
        std::vector<int> from;
        for (int r = 0; r < size(); ++r)
            if (r != root) from.push_back(r);
        std::vector<Bytes> got = exchange({}, from);
        got.insert(got.begin() + root, std::move(mine));
        return got;
    }
    // A gather that keeps memory for the next one: `mine` is sent and left to the caller,
    // and the root receives the other ranks' bytes (in rank order, without its own) into
    // `got`, reusing its buffers.
    void gatherInto(Bytes& mine, int root, std::vector<Bytes>& got) {
        if (rank() != root) {
            std::vector<std::pair<int, Bytes>> sends;
            sends.emplace_back(root, std::move(mine));
            exchange(sends, {});
            mine = std::move(sends[0].second);
            return;
        }
        std::vector<int> from;
        for (int r = 0; r < size(); ++r)
            if (r != root) from.push_back(r);
        exchangeInto({}, from, got);
    }
    // Every rank gets `root`'s bytes.
    Bytes broadcast(Bytes bytes, int root) {
        std::vector<std::pair<int, Bytes>> sends;
        if (rank() == root)
            for (int r = 0; r < size(); ++r) sends.emplace_back(r, bytes);
        return exchange(sends, {root})[0];
    }
};

// Appending and reading plain values in messages (same machine type on every rank).
template <typename T>
void put(Bytes& b, const T& v) {
    const char* p = reinterpret_cast<const char*>(&v);
    b.insert(b.end(), p, p + sizeof(T));
}

class Reader {
public:
    explicit Reader(const Bytes& b) : b_(b) {}
    template <typename T>
    T get() {
        const char* p = view(sizeof(T));
        T v;
        std::copy(p, p + sizeof(T), reinterpret_cast<char*>(&v));
        return v;
    }
    Bytes bytes(size_t n) {
        const char* p = view(n);
        return Bytes(p, p + n);
    }
    // The next n bytes where they lie in the message (valid while it lives): no copy.
    const char* view(size_t n) {
        if (at_ + n > b_.size())
            throw InternalError("a message from another rank ends early (" + std::to_string(b_.size()) + " bytes)");
        const char* p = b_.data() + at_;
        at_ += n;
        return p;
    }
    bool done() const { return at_ >= b_.size(); }

private:
    const Bytes& b_;
    size_t at_ = 0;
};

}  // namespace hexrefine
