#include "dist/thread_comm.h"

#include <condition_variable>
#include <deque>
#include <exception>
#include <mutex>
#include <string>
#include <thread>

#include "core/errors.h"

namespace hexrefine::dist {

namespace {

struct World {
    explicit World(int P) : P(P), cv(size_t(P)), box(size_t(P) * size_t(P)), contrib(size_t(P)) {}
    int P;
    std::mutex m;
    // One per rank: a message wakes only its receiver (one shared variable woke all P
    // ranks for every message, which made runs of many small rounds slow).
    std::vector<std::condition_variable> cv;
    std::vector<std::deque<Bytes>> box;  // [from * P + to]
    bool failed = false;
    // Reductions: every rank leaves its values, the last one combines them.
    std::vector<std::vector<int64_t>> contrib;
    std::vector<int64_t> result;
    int arrived = 0;
    uint64_t generation = 0;

    template <typename Pred>
    void wait(std::unique_lock<std::mutex>& lk, int rank, Pred done) {
        cv[size_t(rank)].wait(lk, [&] { return failed || done(); });
        if (failed) throw InternalError("another rank failed");
    }
    void wakeAll() {
        for (auto& c : cv) c.notify_all();
    }
};

class ThreadComm final : public Comm {
public:
    ThreadComm(World& w, int r) : w_(w), r_(r) {}
    int rank() const override { return r_; }
    int size() const override { return w_.P; }

    std::vector<Bytes> exchange(const std::vector<std::pair<int, Bytes>>& sends, const std::vector<int>& from) override {
        std::unique_lock<std::mutex> lk(w_.m);
        for (const auto& [to, b] : sends) {
            w_.box[size_t(r_) * size_t(w_.P) + size_t(to)].push_back(b);
            if (to != r_) bytesSent += int64_t(b.size());
            w_.cv[size_t(to)].notify_all();
        }
        std::vector<Bytes> got;
        for (int f : from) {
            auto& q = w_.box[size_t(f) * size_t(w_.P) + size_t(r_)];
            w_.wait(lk, r_, [&] { return !q.empty(); });
            got.push_back(std::move(q.front()));
            q.pop_front();
            if (f != r_) bytesReceived += int64_t(got.back().size());
        }
        return got;
    }
    void sum(std::vector<int64_t>& v) override { reduce(v, false); }
    void max(std::vector<int64_t>& v) override { reduce(v, true); }

private:
    void reduce(std::vector<int64_t>& v, bool isMax) {
        std::unique_lock<std::mutex> lk(w_.m);
        const uint64_t gen = w_.generation;
        w_.contrib[size_t(r_)] = v;
        if (++w_.arrived == w_.P) {
            std::vector<int64_t> out = w_.contrib[0];
            for (int r = 1; r < w_.P; ++r)  // fixed order
                for (size_t i = 0; i < out.size(); ++i)
                    out[i] = isMax ? std::max(out[i], w_.contrib[size_t(r)][i]) : out[i] + w_.contrib[size_t(r)][i];
            w_.result = out;
            w_.arrived = 0;
            ++w_.generation;
            w_.wakeAll();
        } else {
            w_.wait(lk, r_, [&] { return w_.generation != gen; });
        }
        v = w_.result;
    }
    World& w_;
    int r_;
};

}  // namespace

void runRanks(int P, const std::function<void(Comm&)>& rankMain) {
    World w(P);
    std::vector<std::exception_ptr> errors(static_cast<size_t>(P));
    std::vector<std::thread> ts;
    for (int r = 0; r < P; ++r)
        ts.emplace_back([&, r] {
            ThreadComm c(w, r);
            try {
                rankMain(c);
            } catch (...) {
                errors[size_t(r)] = std::current_exception();
                std::lock_guard<std::mutex> lk(w.m);
                w.failed = true;
                w.wakeAll();
            }
        });
    for (auto& t : ts) t.join();
    // The first rank's own failure, not the "another rank failed" it caused elsewhere.
    for (auto& e : errors)
        if (e) {
            try {
                std::rethrow_exception(e);
            } catch (const InternalError& ie) {
                if (std::string(ie.what()) == "another rank failed") continue;
                throw;
            }
        }
    for (auto& e : errors)
        if (e) std::rethrow_exception(e);
}

}  // namespace hexrefine::dist
