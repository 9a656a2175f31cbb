#!/usr/bin/python3
"""Puts a per-rank Exodus set (FILE.P.r, Nemesis I) back together by its global ids and
checks that it makes exactly the joined file of a plain run. Two independent readers:
VTK's Exodus reader (the one ParaView uses) for the mesh, the id maps, the blocks and the
element variables; netCDF's ncdump for the side sets, node sets and the Nemesis maps.

Checked: every global element once, in the same block, with the same corners (by global
node id), level and scaled Jacobian; every node at the same place; the side and node
sets' union equal to the joined file's; the whole model's sizes in every file; each pair
of ranks' node communication maps naming the same global nodes, which are exactly the
nodes both files hold; element maps in pairs; internal + border = the file's nodes.

usage: reassemble_exodus.py FILE P JOINED.exo
"""
import re
import subprocess
import sys

import vtk
from vtk.util.numpy_support import vtk_to_numpy


def read_vtk(path):
    r = vtk.vtkExodusIIReader()
    r.SetFileName(path)
    r.UpdateInformation()
    r.SetGenerateGlobalNodeIdArray(1)
    r.SetGenerateGlobalElementIdArray(1)
    r.SetGenerateObjectIdCellArray(1)
    for name in ("level", "scaled_jacobian"):
        r.SetElementResultArrayStatus(name, 1)
    r.Update()
    out = r.GetOutput()
    elems, nodes = {}, {}
    it = out.NewIterator()
    it.InitTraversal()
    while not it.IsDoneWithTraversal():
        g = it.GetCurrentDataObject()
        if g.GetNumberOfCells():
            pts = vtk_to_numpy(g.GetPoints().GetData())
            gn = vtk_to_numpy(g.GetPointData().GetArray("GlobalNodeId"))
            ge = vtk_to_numpy(g.GetCellData().GetArray("GlobalElementId"))
            blk = vtk_to_numpy(g.GetCellData().GetArray("ObjectId"))
            lev = vtk_to_numpy(g.GetCellData().GetArray("level"))
            sj = vtk_to_numpy(g.GetCellData().GetArray("scaled_jacobian"))
            conn = vtk_to_numpy(g.GetCells().GetConnectivityArray()).reshape(-1, 8)
            for i, p in enumerate(pts):
                q = tuple(p)
                if nodes.setdefault(int(gn[i]), q) != q:
                    sys.exit(f"{path}: node {gn[i]} at two places")
            for k in range(len(ge)):
                e = int(ge[k])
                if e in elems:
                    sys.exit(f"{path}: element {e} twice")
                elems[e] = (int(blk[k]), tuple(int(gn[n]) for n in conn[k]), float(lev[k]), float(sj[k]))
        it.GoToNextItem()
    return elems, nodes


def ncvars(path, names):
    """The named integer variables of a netCDF file, through ncdump (absent ones: [])."""
    header = subprocess.run(["ncdump", "-h", path], capture_output=True, text=True, check=True).stdout
    present = [n for n in names if re.search(r"\b" + re.escape(n) + r"\(", header)]
    out = {n: [] for n in names}
    dims = dict((m.group(1), int(m.group(2))) for m in re.finditer(r"\b(\w+) = (\d+) ;", header))
    out["_dims"] = dims
    if not present:
        return out
    text = subprocess.run(["ncdump", "-v", ",".join(present), path], capture_output=True, text=True, check=True).stdout
    data = text.split("data:", 1)[1]
    for m in re.finditer(r"\b(\w+) =([^;]*);", data):
        if m.group(1) in present:
            out[m.group(1)] = [int(x) for x in m.group(2).replace("\n", " ").split(",") if x.strip() not in ("", "_")]
    return out


def sets(path, count_ss, count_ns, elem_map, node_map):
    names = ["ss_prop1", "ns_prop1"]
    names += [f"elem_ss{i}" for i in range(1, count_ss + 1)] + [f"side_ss{i}" for i in range(1, count_ss + 1)]
    names += [f"node_ns{i}" for i in range(1, count_ns + 1)]
    v = ncvars(path, names)
    ss, ns = {}, {}
    for i in range(1, count_ss + 1):
        sid = v["ss_prop1"][i - 1]
        ss[sid] = {(elem_map[e - 1], s) for e, s in zip(v[f"elem_ss{i}"], v[f"side_ss{i}"])}
    for i in range(1, count_ns + 1):
        nid = v["ns_prop1"][i - 1]
        ns[nid] = {node_map[n - 1] for n in v[f"node_ns{i}"]}
    return ss, ns


def main():
    base, P, joined = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    width = len(str(P))
    files = [f"{base}.{P}.{str(r).zfill(width)}" for r in range(P)]
    welems, wnodes = read_vtk(joined)
    wdims = ncvars(joined, [])["_dims"]
    n_ss, n_ns = wdims.get("num_side_sets", 0), wdims.get("num_node_sets", 0)
    wss, wns = sets(joined, n_ss, n_ns, list(range(1, len(welems) + 1)), list(range(1, len(wnodes) + 1)))
    elems, nodes = {}, {}
    ss = {k: set() for k in wss}
    ns = {k: set() for k in wns}
    held, cmaps, emaps = [], [], []
    for r, f in enumerate(files):
        e, n = read_vtk(f)
        for k, x in e.items():
            if k in elems:
                sys.exit(f"element {k} in two files")
            elems[k] = x
        for k, p in n.items():
            if nodes.setdefault(k, p) != p:
                sys.exit(f"node {k} at two places in two files")
        v = ncvars(f, ["node_num_map", "elem_num_map", "node_mapi", "node_mapb", "n_comm_ids", "n_comm_data_idx",
                       "n_comm_nids", "n_comm_proc", "e_comm_ids", "e_comm_data_idx", "e_comm_eids", "e_comm_sids",
                       "e_comm_proc", "num_nodes_global", "num_elems_global"])
        d = v["_dims"]
        if d.get("num_nodes_global") != len(wnodes) or d.get("num_elems_global") != len(welems):
            sys.exit(f"{f}: the whole model's sizes are {d.get('num_nodes_global')} nodes and "
                     f"{d.get('num_elems_global')} elements, not {len(wnodes)} and {len(welems)}")
        if d.get("num_processors") != P:
            sys.exit(f"{f}: {d.get('num_processors')} processors, not {P}")
        nmap, emap = v["node_num_map"], v["elem_num_map"]
        if len(v["node_mapi"]) + len(v["node_mapb"]) != len(nmap):
            sys.exit(f"{f}: internal and border nodes do not add up to the file's nodes")
        held.append(set(nmap))
        cm = {}
        start = 0
        for cid, end in zip(v["n_comm_ids"], v["n_comm_data_idx"]):
            ids = v["n_comm_nids"][start:end]
            procs = set(v["n_comm_proc"][start:end])
            if procs != {cid}:
                sys.exit(f"{f}: node map {cid} names processors {procs}")
            cm[cid] = {nmap[i - 1] for i in ids}
            start = end
        cmaps.append(cm)
        em = {}
        start = 0
        for cid, end in zip(v["e_comm_ids"], v["e_comm_data_idx"]):
            em[cid] = len(v["e_comm_eids"][start:end])
            start = end
        emaps.append(em)
        fs, fn = sets(f, n_ss, n_ns, emap, nmap)
        for k in ss:
            ss[k] |= fs.get(k, set())
        for k in ns:
            ns[k] |= fn.get(k, set())
    if elems != welems:
        missing = set(welems) - set(elems)
        differ = [k for k in welems if k in elems and elems[k] != welems[k]]
        sys.exit(f"the files' elements are not the joined file's: {len(missing)} missing, {len(differ)} differ"
                 + (f" (element {differ[0]}: {elems[differ[0]]} against {welems[differ[0]]})" if differ else ""))
    if nodes != wnodes:
        sys.exit("the files' nodes are not the joined file's")
    for k in wss:
        if ss[k] != wss[k]:
            sys.exit(f"side set {k}: {len(ss[k])} sides from the files, {len(wss[k])} in the joined file")
    for k in wns:
        if ns[k] != wns[k]:
            sys.exit(f"node set {k}: {len(ns[k])} nodes from the files, {len(wns[k])} in the joined file")
    shared = 0
    for r in range(P):
        for s in range(P):
            if r == s:
                continue
            both = held[r] & held[s]
            if cmaps[r].get(s, set()) != both:
                sys.exit(f"rank {r}'s node map to {s} holds {len(cmaps[r].get(s, set()))} nodes; they share {len(both)}")
            if emaps[r].get(s, 0) != emaps[s].get(r, 0):
                sys.exit(f"element maps of ranks {r} and {s} differ in length")
            shared += len(both)
    print(f"ok: {len(elems)} elements from {P} files make the joined mesh; {shared} node map entries")


main()
