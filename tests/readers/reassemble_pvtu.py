#!/usr/bin/python3
"""Puts the pieces of a .pvtu back together by their global ids, with VTK's own reader
(the one ParaView uses), and checks that they make exactly the whole mesh of a .vtu:
every global hex once, the same corners (by global node id) and the same coordinates,
levels and scaled Jacobians; a node shared by pieces has the same place in each.

usage: reassemble_pvtu.py PIECES.pvtu WHOLE.vtu [--kept]
  --kept: WHOLE holds only some hexes (a --keep run): compare as sets of hexes by
          their corner coordinates instead of by id.
"""
import sys

import vtk
from vtk.util.numpy_support import vtk_to_numpy


def read(path, parallel):
    r = vtk.vtkXMLPUnstructuredGridReader() if parallel else vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(path)
    r.Update()
    return r.GetOutput()


def cells(grid):
    conn = vtk_to_numpy(grid.GetCells().GetConnectivityArray()).reshape(-1, 8)
    return conn


def main():
    pvtu, whole_path = sys.argv[1], sys.argv[2]
    kept = "--kept" in sys.argv
    pieces = read(pvtu, True)
    whole = read(whole_path, False)
    if pieces.GetNumberOfCells() == 0:
        sys.exit("the pieces hold no hexes")
    pts = vtk_to_numpy(pieces.GetPoints().GetData())
    gnode = vtk_to_numpy(pieces.GetPointData().GetArray("GlobalNodeId"))
    gcell = vtk_to_numpy(pieces.GetCellData().GetArray("GlobalCellId"))
    conn = cells(pieces)
    wpts = vtk_to_numpy(whole.GetPoints().GetData())
    wconn = cells(whole)
    # A node in several pieces: one place.
    place = {}
    for i, g in enumerate(gnode):
        p = tuple(pts[i])
        if place.setdefault(int(g), p) != p:
            sys.exit(f"node {g} is at {place[int(g)]} in one piece and {p} in another")
    if len(set(int(g) for g in gcell)) != len(gcell):
        sys.exit("a global hex is in two pieces")
    for name in ("level", "scaled_jacobian"):
        a = vtk_to_numpy(pieces.GetCellData().GetArray(name))
        b = vtk_to_numpy(whole.GetCellData().GetArray(name))
        if kept:
            if sorted(a.tolist()) != sorted(b.tolist()):
                sys.exit(f"{name}: the pieces' values differ from the whole mesh's")
        else:
            if len(a) != len(b) or any(a[k] != b[int(gcell[k])] for k in range(len(a))):
                sys.exit(f"{name}: a hex's value differs from the whole mesh's")
    if kept:
        mine = sorted(tuple(sorted(tuple(pts[n]) for n in c)) for c in conn)
        theirs = sorted(tuple(sorted(tuple(wpts[n]) for n in c)) for c in wconn)
        if mine != theirs:
            sys.exit(f"the pieces' {len(mine)} hexes are not the whole mesh's {len(theirs)}")
    else:
        if len(gcell) != len(wconn):
            sys.exit(f"the pieces hold {len(gcell)} hexes, the whole mesh {len(wconn)}")
        if len(place) != len(wpts):
            sys.exit(f"the pieces hold {len(place)} distinct nodes, the whole mesh {len(wpts)}")
        for k in range(len(conn)):
            g = int(gcell[k])
            mine = [int(gnode[n]) for n in conn[k]]
            if mine != [int(n) for n in wconn[g]]:
                sys.exit(f"hex {g}: corners {mine} against {list(wconn[g])}")
        for g, p in place.items():
            if tuple(wpts[g]) != p:
                sys.exit(f"node {g}: {p} against {tuple(wpts[g])}")
    print(f"ok: {len(gcell)} hexes from the pieces make the whole mesh")


main()
