#!/usr/bin/python3
"""Summarises bench_mpi.sh's reports: median wall time per stage for each case and
ranks x threads, peak memory and bytes sent per rank, and the weak-scaling counts."""
import glob
import json
import os
import re
import statistics
import sys

out = sys.argv[1]


def load(name):
    with open(os.path.join(out, name + ".json")) as f:
        return json.load(f)


for case in ("shell", "bunny"):
    print(f"\n{case}: median of 3 runs, wall seconds")
    rows = {}
    for cfg in ("1x1", "1x2", "2x1"):
        reps = [load(f"{case}_{cfg}_{r}") for r in (1, 2, 3)]
        stages = {}
        for rep in reps:
            for k, v in rep["seconds"].items():
                k = re.sub(r"^write .*?(\.[a-z.]+)$", r"write \1", k)  # one row for every run's file
                stages.setdefault(k, []).append(v if isinstance(v, (int, float)) else v["wall"])
        rows[cfg] = {k: statistics.median(v) for k, v in stages.items()}
        rows[cfg]["_ranks"] = reps[0].get("ranks", [])
        rows[cfg]["_hexes"] = reps[0]["hexes"]
    names = [k for k in rows["1x1"] if not k.startswith("_")]
    for k in sorted(set(n for r in rows.values() for n in r if not n.startswith("_")), key=lambda n: (n == "total", n)):
        print(f"  {k:32s}" + "".join(f"{rows[c].get(k, 0):9.3f}" for c in rows) + "   (1x1 1x2 2x1)")
    rounds = sum(l["fixup_rounds"] for l in load(f"{case}_2x1_1")["levels"])
    print(f"  fix-up rounds (one mark exchange each): {rounds}")
    t12, t21 = rows["1x2"]["total"], rows["2x1"]["total"]
    print(f"  hexes {rows['1x1']['_hexes']:,}; 2x1 / 1x2 total = {t21 / t12:.3f}")
    pr = {}
    for cfg in ("1x2", "2x1"):
        reps = [load(f"{case}_{cfg}_pr_{r}") for r in (1, 2, 3)]
        pr[cfg] = statistics.median(rep["seconds"]["total"] if not isinstance(rep["seconds"]["total"], dict)
                                    else rep["seconds"]["total"]["wall"] for rep in reps)
        pr[cfg + "_peak"] = [k["peak_bytes"] / 1e6 for k in reps[0].get("ranks", [])]
    print(f"  --per-rank (no join): total 1x2 {pr['1x2']:.3f} s, 2x1 {pr['2x1']:.3f} s, 2x1 / 1x2 = "
          f"{pr['2x1'] / pr['1x2']:.3f}; 2x1 peak MB per rank {[round(x) for x in pr['2x1_peak']]}")
    for r, k in enumerate(rows["2x1"]["_ranks"]):
        print(f"  2x1 rank {r}: box {k['box']['lo']}-{k['box']['hi']}, hexes {k['hexes']:,}, peak {k['peak_bytes'] / 1e6:.0f} MB, "
              f"input held {k.get('input_bytes', 0) / 1e6:.0f} MB, sent input {k['bytes_sent'].get('input', 0) / 1e6:.2f} MB, "
              f"refine {k['bytes_sent']['refine'] / 1e6:.2f} MB, output {k['bytes_sent']['output'] / 1e6:.2f} MB")

print("\nweak scaling: 32^3 base cells per rank, a level-2 rod through every box")
for np in (1, 2, 4, 8):
    j = load(f"weak_{np}")
    ranks = j.get("ranks", [])
    per = [k["hexes"] for k in ranks] or [j["hexes"]]
    sent = [k["bytes_sent"]["refine"] for k in ranks] or [0]
    print(f"  P={np}: hexes {j['hexes']:,}, per rank {min(per):,}-{max(per):,}, "
          f"refine bytes sent per rank {min(sent) / 1e3:.1f}-{max(sent) / 1e3:.1f} kB")
