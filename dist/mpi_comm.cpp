#include "dist/mpi_comm.h"

#include <mpi.h>

#include <chrono>
#include <cstdlib>
#include <string>
#include <thread>

#include "core/errors.h"

namespace hexrefine::dist {

namespace {

constexpr int kSizeTag = 71, kDataTag = 72;
constexpr size_t kChunk = size_t(1) << 30;

void check(int rc, const char* what) {
    if (rc != MPI_SUCCESS) throw InternalError(std::string("MPI: ") + what + " failed");
}

class MpiComm final : public Comm {
public:
    explicit MpiComm(MPI_Comm c) : c_(c) {
        MPI_Comm_rank(c_, &rank_);
        MPI_Comm_size(c_, &size_);
    }
    int rank() const override { return rank_; }
    int size() const override { return size_; }

    std::vector<Bytes> exchange(const std::vector<std::pair<int, Bytes>>& sends, const std::vector<int>& from) override {
        std::vector<Bytes> got;
        exchangeInto(sends, from, got);
        return got;
    }
    void exchangeInto(const std::vector<std::pair<int, Bytes>>& sends, const std::vector<int>& from,
                      std::vector<Bytes>& got) override {
        std::vector<MPI_Request> reqs;
        std::vector<uint64_t> sizes(sends.size());
        const Bytes* self = nullptr;
        reqs.reserve(sends.size() * 2);
        for (size_t k = 0; k < sends.size(); ++k) {
            const auto& [to, b] = sends[k];
            if (to == rank_) {
                self = &b;
                continue;
            }
            sizes[k] = b.size();
            bytesSent += int64_t(b.size());
            reqs.emplace_back();
            check(MPI_Isend(&sizes[k], 1, MPI_UINT64_T, to, kSizeTag, c_, &reqs.back()), "send");
            for (size_t at = 0; at < b.size(); at += kChunk) {
                reqs.emplace_back();
                check(MPI_Isend(b.data() + at, int(std::min(kChunk, b.size() - at)), MPI_BYTE, to, kDataTag, c_,
                                &reqs.back()),
                      "send");
            }
        }
        got.resize(from.size());
        for (size_t k = 0; k < from.size(); ++k) {
            if (from[k] == rank_) {
                if (!self) throw InternalError("exchange: a rank expected a message from itself");
                got[k] = *self;
                continue;
            }
            uint64_t n = 0;
            check(MPI_Recv(&n, 1, MPI_UINT64_T, from[k], kSizeTag, c_, MPI_STATUS_IGNORE), "receive");
            sizeKept(got[k], size_t(n), true);  // one per sender: let go past twice n
            for (size_t at = 0; at < n; at += kChunk)
                check(MPI_Recv(got[k].data() + at, int(std::min<size_t>(kChunk, n - at)), MPI_BYTE, from[k], kDataTag,
                               c_, MPI_STATUS_IGNORE),
                      "receive");
            bytesReceived += int64_t(n);
        }
        if (!reqs.empty()) check(MPI_Waitall(int(reqs.size()), reqs.data(), MPI_STATUSES_IGNORE), "send");
    }
    void sum(std::vector<int64_t>& v) override {
        check(MPI_Allreduce(MPI_IN_PLACE, v.data(), int(v.size()), MPI_INT64_T, MPI_SUM, c_), "sum");
    }
    void max(std::vector<int64_t>& v) override {
        check(MPI_Allreduce(MPI_IN_PLACE, v.data(), int(v.size()), MPI_INT64_T, MPI_MAX, c_), "max");
    }

private:
    MPI_Comm c_;
    int rank_ = 0, size_ = 1;
};

}  // namespace

struct MpiSession::Impl {
    std::unique_ptr<MpiComm> world;
};

bool MpiSession::launched() {
    for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
        if (std::getenv(v)) return true;
    return false;
}

MpiSession::MpiSession(int* argc, char*** argv) : impl_(std::make_unique<Impl>()) {
    int provided = 0;
    check(MPI_Init_thread(argc, argv, MPI_THREAD_SERIALIZED, &provided), "init");
    // Errors come back as codes (and become exceptions) rather than killing the job.
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    impl_->world = std::make_unique<MpiComm>(MPI_COMM_WORLD);
}

MpiSession::~MpiSession() { MPI_Finalize(); }

Comm& MpiSession::world() { return *impl_->world; }

void MpiSession::abort(int status) {
    // The failing rank's message is on its way through mpirun's forwarding of stderr: let
    // it arrive before the abort ends the job (a failure path only).
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    MPI_Abort(MPI_COMM_WORLD, status);
    std::_Exit(status);
}

}  // namespace hexrefine::dist
