#include "dist/fe_piece.h"

#include <tbb/parallel_sort.h>

#include <functional>

#include <algorithm>
#include <map>
#include <string>

#include "core/errors.h"
#include "core/hex_topology.h"
#include "dist/cut_faces.h"

namespace hexrefine::dist {

namespace {

// Collective: every rank's records (key, W counts), keys distinct over all ranks. Returns,
// per record of this rank, the sums of the counts of every record with a smaller key
// (W values each), and sets `totals` to the sums over all records. Rank 0 does the merge.
std::vector<int64_t> orderedScan(const Partition& part, const std::vector<int64_t>& keys,
                                 const std::vector<int64_t>& counts, size_t W, std::vector<int64_t>& totals) {
    struct Entry {
        int64_t key;
        int rank;
        size_t index;
    };
    auto scan = [W](std::vector<Entry>& entries, const std::vector<const int64_t*>& countsOf,
                    std::vector<std::vector<int64_t>>& starts, std::vector<int64_t>& sum) {
        std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.key < b.key; });
        sum.assign(W, 0);
        for (const Entry& e : entries)
            for (size_t w = 0; w < W; ++w) {
                starts[size_t(e.rank)][e.index * W + w] = sum[w];
                sum[w] += countsOf[size_t(e.rank)][e.index * W + w];
            }
    };
    const size_t n = keys.size();
    if (!part.distributed()) {
        std::vector<Entry> entries;
        for (size_t i = 0; i < n; ++i) entries.push_back({keys[i], 0, i});
        std::vector<std::vector<int64_t>> starts(1, std::vector<int64_t>(n * W));
        scan(entries, {counts.data()}, starts, totals);
        return starts[0];
    }
    Comm& comm = *part.comm;
    Bytes b;
    for (size_t i = 0; i < n; ++i) {
        put(b, keys[i]);
        for (size_t w = 0; w < W; ++w) put(b, counts[i * W + w]);
    }
    const std::vector<Bytes> all = comm.gather(std::move(b), 0);
    std::vector<std::pair<int, Bytes>> replies;
    totals.assign(W, 0);
    if (comm.rank() == 0) {
        std::vector<Entry> entries;
        std::vector<std::vector<int64_t>> countsOf(all.size()), starts(all.size());
        for (size_t r = 0; r < all.size(); ++r) {
            Reader rd(all[r]);
            for (size_t i = 0; !rd.done(); ++i) {
                entries.push_back({rd.get<int64_t>(), int(r), i});
                for (size_t w = 0; w < W; ++w) countsOf[r].push_back(rd.get<int64_t>());
            }
            starts[r].resize(countsOf[r].size());
        }
        std::vector<const int64_t*> ptrs;
        for (const auto& c : countsOf) ptrs.push_back(c.data());
        scan(entries, ptrs, starts, totals);
        for (size_t r = 0; r < all.size(); ++r) {
            Bytes rb;
            for (int64_t s : starts[r]) put(rb, s);
            replies.emplace_back(int(r), std::move(rb));
        }
    }
    const Bytes reply = comm.exchange(replies, {0})[0];
    Reader rd(reply);
    std::vector<int64_t> out(n * W);
    for (int64_t& s : out) s = rd.get<int64_t>();
    comm.sum(totals);  // only rank 0's are non-zero
    return out;
}

// With `own` (the piece itself), the model takes the piece's mesh arrays over: nothing
// below the model's build reads them.
FePiece build(const Partition& part, const MeshPiece& piece, MeshPiece* own, const std::vector<int64_t>& foreign,
              const std::vector<uint8_t>& inside, Keep keep, BlockMode mode, bool maps) {
    const HexMesh& mesh = piece.mesh;
    const size_t nh = mesh.hexCount(), nn = mesh.nodes.size();
    const int me = part.rank, u = mesh.unitShift;
    Comm* comm = part.distributed() ? part.comm : nullptr;
    if (keep != Keep::All && inside.size() != nh)
        throw InputError(std::string("--keep ") + keepName(keep) + " needs a level set to tell inside from outside");
    if (mode == BlockMode::Region && inside.size() != nh)
        throw InputError("--blocks region needs a level set to tell inside from outside");
    // The pointer by value, for the pass over the hexes below.
    const uint8_t* const insideAt = inside.data();
    auto isKept = [keep, insideAt](size_t h) { return keep == Keep::All || (keep == Keep::Inside) == (insideAt[h] != 0); };
    const std::vector<int> peers = piecePeers(part);
    auto exchange = [&](std::map<int, Bytes>& out, const char* what) {
        return comm ? exchangeWithPeers(*comm, peers, out, what) : std::vector<Bytes>{};
    };

    // --- the whole model's blocks, and where each run of hexes starts in them -----------
    int64_t maxLevel = 0;
    for (uint8_t L : mesh.level) maxLevel = std::max<int64_t>(maxLevel, L);
    if (comm) maxLevel = comm->max(maxLevel);
    const size_t nBlocks = mode == BlockMode::Level ? size_t(maxLevel) + 1 : 2;
    auto blockOf = [&](size_t h) { return mode == BlockMode::Level ? size_t(mesh.level[h]) : (inside[h] ? 0 : 1); };
    // A hex's id in the whole model is its block's start plus the kept hexes of its block
    // before it: per run of consecutive original ids, the kept hexes of each block, and an
    // ordered scan of the runs gives each run's first id per block and the blocks' sizes.
    std::vector<int64_t> runKeys, runCounts;
    std::vector<size_t> runStart;  // the piece hex each run starts at
    {
        // Each run's tallies are kept in a local array, added to runCounts when it ends:
        // incremented in memory, each hex's count waits on the previous hex's store.
        std::vector<int64_t> tally(nBlocks, 0);
        auto flush = [&] {
            runCounts.insert(runCounts.end(), tally.begin(), tally.end());
            std::fill(tally.begin(), tally.end(), 0);
        };
        const int64_t* const ids = piece.hexIds.data();
        for (size_t h = 0; h < nh; ++h) {
            if (h == 0 || ids[h] != ids[h - 1] + 1) {
                if (h > 0) flush();
                runKeys.push_back(ids[h]);
                runStart.push_back(h);
            }
            if (isKept(h)) ++tally[blockOf(h)];
        }
        if (nh > 0) flush();
    }
    std::vector<int64_t> blockTotals;
    std::vector<int64_t> runNext = orderedScan(part, runKeys, runCounts, nBlocks, blockTotals);  // per run and block
    release(&runCounts);
    int64_t keptTotal = 0;
    for (int64_t c : blockTotals) keptTotal += c;
    if (keptTotal == 0) {
        // Every rank reaches this together, after the same reduction: a failure alike on
        // all, which rank 0 reports alone, not one rank's that the others wait on.
        if (comm) comm->inLockstep = false;
        throw InputError(std::string("--keep ") + keepName(keep) + " keeps no hex: the object is not in the grid "
                         "(check --origin/--dims, or the level set's sign)");
    }

    // --- 1. faces on the cut (dist/cut_faces.h) ------------------------------------------
    // Per piece node: another rank's, or used by another rank's hexes.
    const BigVector<uint8_t> sharing = nodeSharing(part, piece, foreign);
    // One pass over the hexes: the nodes of this rank's kept hexes (the model's nodes,
    // which the model takes from here: ctx.used), and (when the cut's faces are matched)
    // the hexes with a shared corner 0 or 6, whose faces may lie on the cut.
    BigVector<uint8_t> usedHere(nn, 0);
    std::vector<uint32_t> nearCut;
    // With every hex kept no face across the cut bounds the kept region, and without
    // communication maps the faces across are not listed: none are matched.
    const bool matchCut = maps || keep != Keep::All;
    {
        // Through local pointers and a copy of the hex: a byte stored may alias anything,
        // so the vectors' pointers and the hex would be loaded again after each one.
        uint8_t* const used = usedHere.data();
        const std::array<uint32_t, 8>* const hexes = mesh.hexes.data();
        const uint8_t* const shared = sharing.data();
        for (size_t h = 0; h < nh; ++h) {
            const std::array<uint32_t, 8> c = hexes[h];
            if (isKept(h))
                for (uint32_t n : c) used[n] = 1;
            if (matchCut && mayFaceTheCut(c, shared)) nearCut.push_back(uint32_t(h));
        }
    }
    const std::vector<CutFace> cut =
        matchCut ? matchCutFaces(part, piece, sharing, [&](size_t h) { return isKept(h); }, &nearCut) : std::vector<CutFace>{};
    release(&nearCut);
    FePieceContext ctx;
    ctx.blocks.resize(nBlocks);
    for (size_t b = 0; b < nBlocks; ++b) ctx.blocks[b] = blockTotals[b] > 0;
    std::vector<const CutFace*> keptAcross;  // kept faces whose partner is kept: the element map
    for (const CutFace& c : cut) {
        if (c.across < 0)
            throw InternalError("the mesh is not conformal at rank " + std::to_string(me) + "'s cut: a face of hex " +
                                std::to_string(piece.hexIds[c.hex]) + " has no partner on any rank");
        if (!isKept(c.hex)) continue;
        if (!c.keptThere) ctx.cutSurface.push_back({c.hex, c.face});
        else if (maps) keptAcross.push_back(&c);
    }
    std::sort(ctx.cutSurface.begin(), ctx.cutSurface.end());
    auto isForeign = [&](size_t pn) { return (sharing[pn] & kForeignNode) != 0; };
    // The keys of the owned nodes that no kept hex here uses, which the model drops but
    // another rank's kept hexes may use: those that another rank uses at all (few: near
    // the cut, or orphans, which rank 0 owns wherever they are). Freed once the owned
    // nodes have their keys.
    std::vector<uint32_t> unusedOwned;  // piece nodes, ascending
    std::vector<Key> unusedKeys;
    for (size_t pn = 0; pn < nn; ++pn)
        if (!usedHere[pn] && sharing[pn] == kUsedElsewhere) {
            unusedOwned.push_back(uint32_t(pn));
            unusedKeys.push_back(mesh.nodes[pn]);
        }

    ctx.used = &usedHere;
    FePiece out;
    FeModel& m = out.model;
    if (own) m = buildFeModelPiece(std::move(own->mesh), std::move(own->scaledJacobian), inside, keep, mode, ctx);
    else m = buildFeModelPiece(mesh, piece.scaledJacobian, inside, keep, mode, ctx);
    FeShare& sh = out.share;
    sh.rank = me;
    sh.ranks = int(part.boxes.size());
    const size_t mn = m.mesh.nodes.size(), mh = m.mesh.hexCount();
    // Model hex i is piece hex i (sameHexes) or piece hex hexOrder[i]. A block's model hexes
    // follow the piece's order, so their runs come in order too: the hex ids in one pass.
    const bool sameHexes = ctx.sameHexes;
    if (sameHexes && mh != nh) throw InternalError("a rank's model drops hexes but keeps their order");
    {
        std::vector<int64_t> blockBegin(nBlocks, 0);
        for (size_t b = 1; b < nBlocks; ++b) blockBegin[b] = blockBegin[b - 1] + blockTotals[b - 1];
        sh.hexIds.resize(mh);  // written in full: the blocks cover the model
        uint64_t covered = 0;
        for (const ElementBlock& eb : m.blocks) {
            const size_t b = size_t(eb.id - 1);
            // The run's next id in a register: a block meets each run once, in order.
            size_t run = 0;
            int64_t next = runNext.empty() ? 0 : runNext[b];
            int64_t* const ids = sh.hexIds.data();
            for (uint64_t i = eb.begin; i < eb.begin + eb.count; ++i) {
                const size_t h = sameHexes ? size_t(i) : size_t(ctx.hexOrder[i]);
                if (run + 1 < runStart.size() && runStart[run + 1] <= h) {
                    while (run + 1 < runStart.size() && runStart[run + 1] <= h) ++run;
                    next = runNext[run * nBlocks + b];
                }
                ids[i] = blockBegin[b] + next++;
            }
            covered += eb.count;
        }
        if (covered != mh) throw InternalError("a rank's model blocks do not cover its hexes");
    }
    release(&runNext);
    sh.globalHexes = keptTotal;
    for (const ElementBlock& b : m.blocks) sh.blockCounts.push_back(blockTotals[size_t(b.id - 1)]);

    // --- 2. kept nodes to their owners, with their node-set bits --------------------------
    BigVector<uint8_t> bits(mn, 0);  // per model node
    for (size_t k = 0; k < m.nodeSets.size() && k < 8; ++k)
        for (uint32_t n : m.nodeSets[k].nodes) bits[n] |= uint8_t(1u << k);
    const size_t nSets = m.nodeSets.size();
    if (nSets > 8) throw InternalError("more node sets than a byte of bits");
    // Owned piece nodes: the other ranks that keep them (sorted (node, rank) pairs: few),
    // and their bits over all ranks.
    BigVector<uint8_t> allBits(nn, 0);
    std::vector<std::pair<uint32_t, int32_t>> remote;
    sh.nodeOwner.assign(mn, me);
    std::map<int, std::vector<uint32_t>> asked;  // owner -> model nodes asked, in order
    {
        std::map<int, Bytes> req;
        for (size_t i = 0; i < mn; ++i) {
            const uint32_t pn = ctx.nodeOrder[i];
            if (!isForeign(pn)) {
                allBits[pn] |= bits[i];
                continue;
            }
            const int o = ownerOfNode(part, m.mesh.nodes[i], u, piece.nodeIds[pn], piece.orphanBase);
            if (o == me) throw InternalError("a node this rank owns is listed as another rank's");
            sh.nodeOwner[i] = o;
            asked[o].push_back(uint32_t(i));
            put(req[o], piece.nodeIds[pn]);
            put(req[o], bits[i]);
        }
        if (!asked.empty() && !comm) throw InternalError("a one-rank piece uses another rank's nodes");
        const std::vector<Bytes> in = exchange(req, "the kept nodes to their owners");
        std::vector<std::vector<uint32_t>> requests(peers.size());  // piece nodes asked by each peer
        for (size_t i = 0; i < in.size(); ++i) {
            Reader rd(in[i]);
            while (!rd.done()) {
                const int64_t g = rd.get<int64_t>();
                const uint8_t b = rd.get<uint8_t>();
                auto it = std::lower_bound(piece.nodeIds.begin(), piece.nodeIds.end(), g);
                if (it == piece.nodeIds.end() || *it != g || isForeign(size_t(it - piece.nodeIds.begin())))
                    throw InternalError("rank " + std::to_string(peers[i]) + " takes rank " + std::to_string(me) +
                                        " for the owner of node " + std::to_string(g) + ", which it does not own");
                const size_t pn = size_t(it - piece.nodeIds.begin());
                remote.push_back({uint32_t(pn), peers[i]});
                allBits[pn] |= b;
                requests[i].push_back(uint32_t(pn));
            }
        }
        std::sort(remote.begin(), remote.end());
        // The asked nodes by piece node, with their places in the replies (peer by peer,
        // in the order asked), so that the numbering below hands each its id.
        std::vector<std::pair<uint32_t, uint32_t>> askedHere;
        std::vector<size_t> firstSlot(peers.size() + 1, 0);
        for (size_t i = 0; i < peers.size(); ++i) {
            firstSlot[i + 1] = firstSlot[i] + requests[i].size();
            for (size_t k = 0; k < requests[i].size(); ++k) askedHere.push_back({requests[i][k], uint32_t(firstSlot[i] + k)});
        }
        std::sort(askedHere.begin(), askedHere.end());
        std::vector<int64_t> askedId(askedHere.size(), -1);
        // Every rank that keeps owned node pn, ascending.
        auto usersOf = [&](uint32_t pn) {
            std::vector<int32_t> us;
            auto it = std::lower_bound(remote.begin(), remote.end(), std::make_pair(pn, INT32_MIN));
            for (; it != remote.end() && it->first == pn; ++it) us.push_back(it->second);
            if (usedHere[pn]) us.insert(std::lower_bound(us.begin(), us.end(), me), me);
            return us;
        };
        BigVector<uint8_t> keptSomewhere(usedHere.begin(), usedHere.end());  // here or by a rank that asked
        for (const auto& [pn, r] : remote) keptSomewhere[pn] = 1;
        auto keptAnywhere = [&](uint32_t pn) { return keptSomewhere[pn] != 0; };

        // Owned nodes some rank keeps, numbered by runs of consecutive original ids.
        std::vector<int64_t> keys, counts;
        std::vector<size_t> runOwned;  // the owned nodes of each run, kept or not
        {
            int64_t last = -2;
            for (size_t pn = 0; pn < nn; ++pn) {
                if (isForeign(pn)) continue;
                if (piece.nodeIds[pn] != last + 1) {
                    keys.push_back(piece.nodeIds[pn]);
                    counts.push_back(0);
                    runOwned.push_back(0);
                }
                last = piece.nodeIds[pn];
                ++runOwned.back();
                if (keptAnywhere(uint32_t(pn))) ++counts.back();
            }
        }
        std::vector<int64_t> totals;
        std::vector<int64_t> next = orderedScan(part, keys, counts, 1, totals);  // per run
        sh.globalNodes = totals[0];
        // Each owned node some rank keeps: its id (in the model's ids here, in the replies
        // to the ranks that asked) and its entry in the owned list, in one walk. A node's
        // key is the model's (model nodes ascend with piece nodes) or, where no kept hex
        // here uses it, one of the keys kept aside.
        sh.nodeIds.resize(mn);  // the other ranks' nodes: from their replies
        size_t owns = 0;
        for (int64_t c : counts) owns += size_t(c);
        sh.owned.ids.resize(owns);  // written in full below (the scan counted them)
        sh.owned.at.resize(owns);
        sh.owned.setBits.resize(owns);
        int64_t* const ownedId = sh.owned.ids.data();
        uint32_t* const ownedAt = sh.owned.at.data();
        uint8_t* const ownedBits = sh.owned.setBits.data();
        size_t o = 0, mi = 0, ui = 0, aq = 0;
        // The run's next id and owned nodes left, kept out of memory.
        int64_t nextId = next.empty() ? 0 : next[0];
        size_t left = runOwned.empty() ? 0 : runOwned[0];
        for (size_t pn = 0, run = 0; pn < nn; ++pn) {
            if (isForeign(pn)) continue;
            if (left == 0) {
                if (++run == runOwned.size()) throw InternalError("more owned nodes than their runs hold");
                nextId = next[run];
                left = runOwned[run];
            }
            --left;
            if (!keptAnywhere(uint32_t(pn))) continue;
            if (o == owns) throw InternalError("more owned nodes kept than the scan counted");
            const int64_t id = nextId++;
            ownedId[o] = id;
            ownedBits[o] = allBits[pn];
            for (; aq < askedHere.size() && askedHere[aq].first == pn; ++aq) askedId[askedHere[aq].second] = id;
            if (usedHere[pn]) {
                while (mi < mn && ctx.nodeOrder[mi] < pn) ++mi;
                if (mi == mn || ctx.nodeOrder[mi] != pn) throw InternalError("a kept node is not in the model");
                ownedAt[o++] = uint32_t(mi);
                sh.nodeIds[mi] = id;
            } else {
                while (ui < unusedOwned.size() && unusedOwned[ui] < pn) ++ui;
                if (ui == unusedOwned.size() || unusedOwned[ui] != pn) throw InternalError("an owned node's key is lost");
                ownedAt[o++] = uint32_t(mn + sh.owned.extraKeys.size());
                sh.owned.extraKeys.push_back(unusedKeys[ui]);
            }
        }
        if (o != owns) throw InternalError("fewer owned nodes kept than the scan counted");
        if (aq != askedHere.size()) throw InternalError("a node another rank asked for is not numbered");
        release(&unusedOwned);
        release(&unusedKeys);
        // Node sets' sizes in the whole model: counted by the owners.
        std::vector<int64_t> setCounts(nSets, 0);
        for (size_t pn = 0; pn < nn; ++pn)
            if (allBits[pn] && !isForeign(pn))  // most nodes are in no set
                for (size_t k = 0; k < nSets; ++k) setCounts[k] += (allBits[pn] >> k) & 1;
        std::vector<int64_t> sideCounts;
        for (const SideSet& s : m.sideSets) sideCounts.push_back(int64_t(s.sides.size()));
        if (comm) {
            comm->sum(setCounts);
            comm->sum(sideCounts);
        }
        sh.nodeSetCounts = setCounts;
        sh.sideSetCounts = sideCounts;

        // --- 3. the owners' replies: each asked node's id and the ranks that keep it ------
        std::map<int, Bytes> rep;
        for (size_t i = 0; i < peers.size(); ++i) {
            Bytes& b = rep[peers[i]];
            for (size_t k = 0; k < requests[i].size(); ++k) {
                const std::vector<int32_t> us = usersOf(requests[i][k]);
                put(b, askedId[firstSlot[i] + k]);
                put(b, uint32_t(us.size()));
                for (int32_t r : us) put(b, r);
            }
        }
        const std::vector<Bytes> back = exchange(rep, "the owners' replies");
        // Node communication maps: every other rank that keeps the node.
        sh.borderNode.assign(mn, 0);
        std::map<int, std::vector<uint32_t>> shared;
        auto share = [&](uint32_t mnode, int32_t r) {
            if (r == me) return;
            shared[r].push_back(mnode);
            sh.borderNode[mnode] = 1;
        };
        // The other ranks that keep each owned model node (`remote`, few): model nodes
        // ascend with piece nodes, so each is found by a search.
        for (const auto& [pn, r] : remote) {
            if (!usedHere[pn]) continue;  // no kept hex here uses it: not in the model
            const uint32_t* order = ctx.nodeOrder.data();
            share(uint32_t(std::lower_bound(order, order + mn, pn) - order), r);
        }
        for (size_t i = 0; i < peers.size(); ++i) {
            Reader rd(back[i]);
            for (uint32_t mnode : asked[peers[i]]) {
                sh.nodeIds[mnode] = rd.get<int64_t>();
                const uint32_t count = rd.get<uint32_t>();
                for (uint32_t k = 0; k < count; ++k) share(mnode, rd.get<int32_t>());
            }
            if (!rd.done()) throw InternalError("rank " + std::to_string(peers[i]) + " answered more nodes than asked");
        }
        for (auto& [r, nodes] : shared) {
            std::sort(nodes.begin(), nodes.end());
            sh.nodeMaps.push_back({r, std::move(nodes)});
        }
    }

    // Element communication maps, in model numbering.
    {
        BigVector<uint32_t> modelOf(sameHexes ? 0 : nh, UINT32_MAX);
        if (!sameHexes)
            for (size_t i = 0; i < mh; ++i) modelOf[ctx.hexOrder[i]] = uint32_t(i);
        std::map<int, std::vector<std::pair<uint32_t, uint8_t>>> faces;
        for (const CutFace* c : keptAcross) faces[c->across].push_back({sameHexes ? c->hex : modelOf[c->hex], c->face});
        for (auto& [r, f] : faces) {
            std::sort(f.begin(), f.end());
            sh.faceMaps.push_back({r, std::move(f)});
        }
    }
    return out;
}

}  // namespace

FePiece buildFePiece(const Partition& part, const MeshPiece& piece, const std::vector<int64_t>& foreign,
                     const std::vector<uint8_t>& inside, Keep keep, BlockMode blocks, bool maps) {
    return build(part, piece, nullptr, foreign, inside, keep, blocks, maps);
}

FePiece buildFePiece(const Partition& part, MeshPiece&& piece, const std::vector<int64_t>& foreign,
                     const std::vector<uint8_t>& inside, Keep keep, BlockMode blocks, bool maps) {
    return build(part, piece, &piece, foreign, inside, keep, blocks, maps);  // the model frees the piece's mesh
}

NonManifoldAll nonManifoldEdges(const Partition& part, const FePiece& p) {
    const FeModel& m = p.model;
    const FeShare& sh = p.share;
    const SideSet* boundary = nullptr;
    for (const SideSet& s : m.sideSets)
        if (s.name == "boundary") boundary = &s;
    // The model's nodes keep the whole model's order (their ids ascend), so an edge is a
    // pair of model nodes, lower first, in 64 bits that sort in the whole model's order.
    if (!std::is_sorted(sh.nodeIds.begin(), sh.nodeIds.end()))
        throw InternalError("a rank's model nodes are not in the whole model's order");
    auto local = [](uint32_t a, uint32_t b) { return uint64_t(a) << 32 | b; };
    // Each boundary face's four edges go to the owner of the lower node, which so sees every
    // copy. Nearly all are this rank's own; the few sent to another go by their ids, with
    // their keys for the warning's position.
    struct Sent {
        int64_t a, b;
        Key ka, kb;
    };
    std::vector<uint64_t> mine;
    std::map<int, std::vector<Sent>> theirs;
    if (boundary) {
        mine.reserve(boundary->sides.size() * 4);
        for (const auto& [h, f] : boundary->sides)
            for (int k = 0; k < 4; ++k) {
                uint32_t la = m.mesh.hexes[h][size_t(kFace[f][k])], lb = m.mesh.hexes[h][size_t(kFace[f][(k + 1) % 4])];
                if (la > lb) std::swap(la, lb);
                if (sh.nodeOwner[la] == part.rank) mine.push_back(local(la, lb));
                else theirs[sh.nodeOwner[la]].push_back({sh.nodeIds[la], sh.nodeIds[lb], m.mesh.nodes[la], m.mesh.nodes[lb]});
            }
    }
    // An edge sent here joins this rank's own where both its nodes are in the model here;
    // the others no boundary face here has, and are counted apart.
    std::vector<Sent> apart;
    if (part.distributed()) {
        std::map<int, Bytes> out;
        for (const auto& [r, edges] : theirs)
            for (const Sent& e : edges) put(out[r], e);
        theirs.clear();
        auto modelNode = [&](int64_t id) {
            auto it = std::lower_bound(sh.nodeIds.begin(), sh.nodeIds.end(), id);
            return it != sh.nodeIds.end() && *it == id ? int64_t(it - sh.nodeIds.begin()) : int64_t(-1);
        };
        for (const Bytes& b : exchangeWithPeers(*part.comm, piecePeers(part), out, "the boundary edges to their owners")) {
            Reader rd(b);
            while (!rd.done()) {
                const Sent e = rd.get<Sent>();
                const int64_t la = modelNode(e.a), lb = modelNode(e.b);
                if (la >= 0 && lb >= 0) mine.push_back(local(uint32_t(la), uint32_t(lb)));
                else apart.push_back(e);
            }
        }
    } else if (!theirs.empty()) {
        throw InternalError("a one-rank piece has edges another rank owns");
    }
    tbb::parallel_sort(mine.begin(), mine.end());
    std::sort(apart.begin(), apart.end(), [](const Sent& x, const Sent& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });
    // A manifold edge is seen twice, one where kept hexes touch along it only four times;
    // the first in the whole model's order is the first of either sorted list's.
    NonManifoldAll out;
    auto consider = [&](int64_t a, int64_t b, const Key& ka, const Key& kb) {
        if (out.count++ && std::make_pair(a, b) >= std::make_pair(out.where[0], out.where[1])) return;
        out.where[0] = a;
        out.where[1] = b;
        out.at[0] = m.mesh.positionOf(ka);
        out.at[1] = m.mesh.positionOf(kb);
    };
    for (size_t i = 0; i < mine.size();) {
        size_t j = i;
        while (j < mine.size() && mine[j] == mine[i]) ++j;
        if (j - i > 2) {
            const uint32_t la = uint32_t(mine[i] >> 32), lb = uint32_t(mine[i]);
            consider(sh.nodeIds[la], sh.nodeIds[lb], m.mesh.nodes[la], m.mesh.nodes[lb]);
        }
        i = j;
    }
    for (size_t i = 0; i < apart.size();) {
        size_t j = i;
        while (j < apart.size() && apart[j].a == apart[i].a && apart[j].b == apart[i].b) ++j;
        if (j - i > 2) consider(apart[i].a, apart[i].b, apart[i].ka, apart[i].kb);
        i = j;
    }
    if (!part.distributed()) return out;
    Bytes b;
    put(b, out);
    const std::vector<Bytes> all = part.comm->gather(std::move(b), 0);
    NonManifoldAll total;
    for (const Bytes& x : all) {  // rank 0 only
        Reader rd(x);
        const NonManifoldAll r = rd.get<NonManifoldAll>();
        total.count += r.count;
        if (r.count && (total.where[0] < 0 || std::make_pair(r.where[0], r.where[1]) <
                                                  std::make_pair(total.where[0], total.where[1]))) {
            total.where[0] = r.where[0];
            total.where[1] = r.where[1];
            total.at[0] = r.at[0];
            total.at[1] = r.at[1];
        }
    }
    return total;
}

}  // namespace hexrefine::dist
