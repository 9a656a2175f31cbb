#!/usr/bin/python3
"""Reads hexrefine's outputs with tools that are not hexrefine's and compares what they
find with what hexrefine says it wrote (its --report JSON):

  .vtu and .exo  VTK's readers (python3-vtk9); the .exo's QA records by ncdump (netcdf-bin)
  .msh           gmsh (python3-gmsh)
  .inp           meshio (python3-meshio)
  .vdb           vdb_print (libopenvdb-tools)
  .exr           exrheader (openexr)

usage: check_outputs.py HEXREFINE SOURCE_DIR WORK_DIR
"""
import json
import os
import subprocess
import sys

failures = []

HEX_FACES = [(0, 4, 7, 3), (1, 2, 6, 5), (0, 1, 5, 4), (3, 7, 6, 2), (0, 3, 2, 1), (4, 5, 6, 7)]  # VTK order
# Abaqus C3D8 face labels S1..S6 (1-based node positions of the element).
ABAQUS_FACES = {1: (1, 2, 3, 4), 2: (5, 8, 7, 6), 3: (1, 5, 6, 2), 4: (2, 6, 7, 3), 5: (3, 7, 8, 4), 6: (4, 8, 5, 1)}


def face_counts(hexes):
    """How many hexes use each face (as a sorted node tuple)."""
    counts = {}
    for h in hexes:
        for f in HEX_FACES:
            k = tuple(sorted(h[i] for i in f))
            counts[k] = counts.get(k, 0) + 1
    return counts


def check(cond, what):
    print(("ok    " if cond else "FAIL  ") + what)
    if not cond:
        failures.append(what)


def main():
    hexrefine, src, work = sys.argv[1], sys.argv[2], sys.argv[3]
    os.makedirs(work, exist_ok=True)
    # The stair-stepped solid (cut surface, level blocks), then the whole box (six
    # domain faces, inside/outside blocks).
    for keep, blocks in (("inside", "level"), ("all", "region")):
        print("--- --keep %s --blocks %s" % (keep, blocks))
        run(hexrefine, src, os.path.join(work, keep), keep, blocks)
    if failures:
        print("%d checks failed" % len(failures))
        sys.exit(1)
    print("all checks passed")


def run(hexrefine, src, work, keep, blockMode):
    os.makedirs(work, exist_ok=True)
    out = {e: os.path.join(work, "bunny." + e) for e in ("exo", "vtu", "msh", "inp", "vdb", "exr")}
    report = os.path.join(work, "bunny.json")
    cmd = [hexrefine, "refine", os.path.join(src, "examples/data/bunny.obj"), "--levels", "2", "--cells", "16",
           "--keep", keep, "--blocks", blockMode, "--report", report, "-q"]
    for p in out.values():
        cmd += ["-o", p]
    subprocess.run(cmd, check=True)
    rep = json.load(open(report))
    hexes, nodes = rep["kept_hexes"], rep["kept_nodes"]
    blocks, sides, nsets = rep["blocks"], rep["side_sets"], rep["node_sets"]
    print("report: %d hexes, %d nodes, blocks %s" % (hexes, nodes, blocks))

    import vtk

    # --- .vtu -------------------------------------------------------------------------
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(out["vtu"])
    r.Update()
    g = r.GetOutput()
    check(g.GetNumberOfCells() == hexes, "vtu: %d cells" % g.GetNumberOfCells())
    check(g.GetNumberOfPoints() == nodes, "vtu: %d points" % g.GetNumberOfPoints())
    types = set(g.GetCellType(i) for i in range(g.GetNumberOfCells()))
    check(types == {vtk.VTK_HEXAHEDRON}, "vtu: all cells are VTK_HEXAHEDRON")
    for name in ("level", "template", "scaled_jacobian"):
        check(g.GetCellData().GetArray(name) is not None, "vtu: cell data '%s'" % name)
    # VTK's own quality filter (Verdict inside VTK) on the written geometry: its minimum is
    # the report's, and its value for every cell is the scaled_jacobian hexrefine stored.
    q = vtk.vtkMeshQuality()
    q.SetInputData(g)
    q.SetHexQualityMeasureToScaledJacobian()
    q.Update()
    quality = q.GetOutput().GetCellData().GetArray("Quality")
    vq = quality.GetRange()
    check(abs(vq[0] - rep["scaled_jacobian"]["min"]) < 1e-5, "vtk.vtkMeshQuality: min scaled Jacobian %.4f" % vq[0])
    stored = g.GetCellData().GetArray("scaled_jacobian")
    worst = max(abs(quality.GetValue(i) - stored.GetValue(i)) for i in range(g.GetNumberOfCells()))
    check(worst < 1e-5, "vtk.vtkMeshQuality: every cell's scaled Jacobian is the stored one (largest difference %.2g)" % worst)

    # --- .exo -------------------------------------------------------------------------
    e = vtk.vtkExodusIIReader()
    e.SetFileName(out["exo"])
    e.UpdateInformation()
    for t in (e.ELEM_BLOCK, e.NODE_SET, e.SIDE_SET):
        for i in range(e.GetNumberOfObjects(t)):
            e.SetObjectStatus(t, i, 1)
    for i in range(e.GetNumberOfElementResultArrays()):
        e.SetElementResultArrayStatus(e.GetElementResultArrayName(i), 1)
    e.Update()
    names = lambda t: [e.GetObjectName(t, i).split(" ")[0] for i in range(e.GetNumberOfObjects(t))]
    check(names(e.ELEM_BLOCK) == list(blocks.keys()), "exo: blocks %s" % names(e.ELEM_BLOCK))
    check(names(e.NODE_SET) == list(nsets.keys()), "exo: node sets %s" % names(e.NODE_SET))
    check(names(e.SIDE_SET) == list(sides.keys()), "exo: side sets %s" % names(e.SIDE_SET))
    evars = [e.GetElementResultArrayName(i) for i in range(e.GetNumberOfElementResultArrays())]
    check(set(evars) >= {"level", "scaled_jacobian"}, "exo: element variables %s" % evars)
    mb = e.GetOutput()
    counts = {}
    it = mb.NewIterator()
    it.InitTraversal()
    while not it.IsDoneWithTraversal():
        name = it.GetCurrentMetaData().Get(vtk.vtkCompositeDataSet.NAME()).split(" ")[0]
        d = it.GetCurrentDataObject()
        counts.setdefault(name, []).append((d.GetNumberOfCells(), d.GetNumberOfPoints()))
        it.GoToNextItem()
    for b, n in blocks.items():
        check(counts.get(b, [(None,)])[0][0] == n, "exo: block %s has %s elements" % (b, counts.get(b)))
    for s, n in sides.items():
        if n:
            got = [c for c in counts.get(s, []) if c[0] == n]
            check(len(got) > 0, "exo: side set %s has %d sides (%s)" % (s, n, counts.get(s)))
    for s, n in nsets.items():
        if n:  # a node set reads as n points with a vertex cell each (its side set shares the name)
            got = [c for c in counts.get(s, []) if c == (n, n)]
            check(len(got) > 0, "exo: node set %s has %d nodes (%s)" % (s, n, counts.get(s)))
    total = sum(n for n in blocks.values())
    check(total == hexes, "exo: %d elements in all" % total)
    qa = subprocess.run(["ncdump", "-v", "qa_records", out["exo"]], capture_output=True, text=True, check=True).stdout
    qa = qa[qa.find("qa_records ="):]
    check('"hexrefine"' in qa and '"0.1.0"' in qa, "exo: QA record names hexrefine 0.1.0 (ncdump)")
    # Side sets as VTK reads them (each side a quad of global node ids) must be faces
    # used by exactly one hex: checks the Exodus side numbering end to end.
    e2 = vtk.vtkExodusIIReader()
    e2.SetFileName(out["exo"])
    e2.UpdateInformation()
    for i in range(e2.GetNumberOfObjects(e2.ELEM_BLOCK)):
        e2.SetObjectStatus(e2.ELEM_BLOCK, i, 1)
    for i in range(e2.GetNumberOfObjects(e2.SIDE_SET)):
        e2.SetObjectStatus(e2.SIDE_SET, i, 1)
    e2.GenerateGlobalNodeIdArrayOn()
    e2.Update()
    hexlist, quads = [], []
    it = e2.GetOutput().NewIterator()
    it.InitTraversal()
    while not it.IsDoneWithTraversal():
        d = it.GetCurrentDataObject()
        gid = d.GetPointData().GetArray("GlobalNodeId")
        name = it.GetCurrentMetaData().Get(vtk.vtkCompositeDataSet.NAME()).split(" ")[0]
        for c in range(d.GetNumberOfCells()):
            cell = d.GetCell(c)
            ids = [int(gid.GetValue(cell.GetPointId(k))) for k in range(cell.GetNumberOfPoints())]
            if cell.GetNumberOfPoints() == 8:
                hexlist.append(ids)
            elif name == "boundary":
                quads.append(tuple(sorted(ids)))
        it.GoToNextItem()
    fc = face_counts(hexlist)
    bad = sum(1 for q in quads if fc.get(q) != 1)
    check(len(quads) == sides["boundary"] and bad == 0,
          "exo: all %d boundary sides are faces of exactly one hex (%d are not)" % (len(quads), bad))

    # --- .msh -------------------------------------------------------------------------
    import gmsh

    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.open(out["msh"])
    groups = {(d, gmsh.model.getPhysicalName(d, t)): t for d, t in gmsh.model.getPhysicalGroups()}
    check(set(n for d, n in groups if d == 3) == set(blocks), "msh: volume physical groups %s" % sorted(n for d, n in groups if d == 3))
    check(set(n for d, n in groups if d == 2) == set(k for k, v in sides.items() if v),
          "msh: surface physical groups %s" % sorted(n for d, n in groups if d == 2))
    for (d, name), tag in groups.items():
        ents = gmsh.model.getEntitiesForPhysicalGroup(d, tag)
        n = sum(len(t) for ent in ents for t in gmsh.model.mesh.getElements(d, ent)[1])
        want = blocks[name] if d == 3 else sides[name]
        check(n == want, "msh: group %s has %d elements" % (name, n))
    ntags, _, _ = gmsh.model.mesh.getNodes()
    check(len(ntags) == nodes, "msh: %d nodes" % len(ntags))
    types, _, hexnodes = gmsh.model.mesh.getElements(3)
    check(list(types) == [5], "msh: volume elements are 8-node hexahedra (type 5)")
    flat = [int(x) for x in hexnodes[0]]
    fc = face_counts([flat[i:i + 8] for i in range(0, len(flat), 8)])
    tag = groups.get((2, "boundary"))
    if tag is not None:
        qs = []
        for ent in gmsh.model.getEntitiesForPhysicalGroup(2, tag):
            _, _, qn = gmsh.model.mesh.getElements(2, ent)
            f = [int(x) for x in qn[0]]
            qs += [tuple(sorted(f[i:i + 4])) for i in range(0, len(f), 4)]
        bad = sum(1 for q in qs if fc.get(q) != 1)
        check(bad == 0, "msh: all %d boundary quads are faces of exactly one hex" % len(qs))
    # An element belongs to one entity: no quad may be written twice.
    every = []
    for _, ent in gmsh.model.getEntities(2):
        _, _, qn = gmsh.model.mesh.getElements(2, ent)
        f = [int(x) for x in qn[0]] if len(qn) else []
        every += [tuple(sorted(f[i:i + 4])) for i in range(0, len(f), 4)]
    check(len(every) == len(set(every)), "msh: %d quads, %d of them written twice" % (len(every), len(every) - len(set(every))))
    gmsh.finalize()
    # gmsh's own coherence check (duplicate nodes and elements, isolated nodes).
    chk = subprocess.run(["gmsh", "-check", out["msh"]], capture_output=True, text=True, timeout=300)
    errs = [l for l in (chk.stdout + chk.stderr).splitlines() if l.startswith(("Error", "Warning"))]
    check(chk.returncode == 0 and not errs, "gmsh -check: %s" % ("; ".join(errs[-3:]) or "clean"))

    # --- .inp -------------------------------------------------------------------------
    import meshio

    m = meshio.read(out["inp"])
    nhex = sum(len(c.data) for c in m.cells if c.type == "hexahedron")
    check(nhex == hexes, "inp: %d hexahedra" % nhex)
    check(len(m.points) == nodes, "inp: %d nodes" % len(m.points))
    for b, n in blocks.items():
        got = sum(len(x) for x in m.cell_sets.get(b, []) if x is not None)
        check(got == n, "inp: element set %s has %d elements" % (b, got))
    for s, n in nsets.items():
        if n:
            got = len(m.point_sets.get(s, []))
            check(got == n, "inp: node set %s has %d nodes" % (s, got))
    # Element surfaces: element sets boundary_S<k> with Abaqus face label k must name
    # faces used by exactly one hex (checks the face numbering).
    allhex = [list(map(int, row)) for c in m.cells if c.type == "hexahedron" for row in c.data]
    fc = face_counts(allhex)
    nfaces = bad = 0
    for label, local in ABAQUS_FACES.items():
        name = "boundary_S%d" % label
        if name not in m.cell_sets:
            continue
        offset = 0
        for block, c in zip(m.cell_sets[name], m.cells):
            if block is not None and c.type == "hexahedron":
                for e in block:
                    h = c.data[e]
                    q = tuple(sorted(int(h[i - 1]) for i in local))
                    nfaces += 1
                    bad += fc.get(q) != 1
    check(nfaces == sides["boundary"] and bad == 0,
          "inp: all %d boundary element faces (S1..S6) are faces of exactly one hex (%d are not)" % (nfaces, bad))

    # --- .vdb and .exr ----------------------------------------------------------------
    v = subprocess.run(["vdb_print", out["vdb"]], capture_output=True, text=True, check=True).stdout
    types = {l.split()[0]: l.split()[1] for l in v.splitlines() if len(l.split()) > 1}
    want = {"target_level": "int32", "target_L0": "bool", "split_L0": "bool", "split_L1": "bool",
            "marks_L0_X": "bool", "marks_L1_Z": "bool", "min_scaled_jacobian": "float"}
    for grid, t in want.items():
        check(types.get(grid) == t, "vdb_print lists %s as %s (%s)" % (grid, t, types.get(grid)))
    # Per grid: vdb_print -l's statistics.
    stats, name = {}, None
    for l in subprocess.run(["vdb_print", "-l", out["vdb"]], capture_output=True, text=True, check=True).stdout.splitlines():
        l = l.strip()
        if l.startswith("Name:"):
            name = l.split(":", 1)[1].strip()
        elif ":" in l and name:
            stats.setdefault(name, {})[l.split(":", 1)[0]] = l.split(":", 1)[1].strip()
    top = stats.get("target_level", {}).get("Max value")
    check(top == "2", "vdb: the highest target level is the 2 asked for (%s)" % top)
    lo = float(stats.get("min_scaled_jacobian", {}).get("Min value", "nan"))
    # Per base cell over the refined mesh: its minimum is the mesh's, which with --keep
    # all is the report's (float precision); a kept part can only be better.
    if keep == "all":
        check(abs(lo - rep["scaled_jacobian"]["min"]) < 1e-5, "vdb: min_scaled_jacobian's minimum %.6f" % lo)
    else:
        check(lo <= rep["scaled_jacobian"]["min"] + 1e-6, "vdb: min_scaled_jacobian's minimum %.6f" % lo)
    x = subprocess.run(["exrheader", out["exr"]], capture_output=True, text=True, check=True).stdout
    for ch in ("level", "template", "quality", "R", "G", "B"):
        check(("    " + ch + ",") in x, "exrheader lists channel %s" % ch)
    if keep == "all":
        for face in ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax"):
            check(sides[face] > 0, "the %s domain face has a side set (%d sides)" % (face, sides[face]))


if __name__ == "__main__":
    main()
