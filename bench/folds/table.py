#!/usr/bin/env python3
"""Prints the fold set's table (markdown) from a `dragd3d batch` summary.json: per case and
method, flipped faces, self-intersections created, the max handle error (% of the diagonal) and
the p95 of the area and conformal distortion.   table.py OUT/summary.json"""
import json
import sys

summary = json.load(open(sys.argv[1]))
runs = {(r["case"], r["method"]): r for r in summary["runs"]}
methods = summary["methods"]
print("| case | " + " | ".join(f"{m}: flips / SI / handle % / area p95 / conformal p95" for m in methods) + " |")
print("| --- |" + " --- |" * len(methods))
worse = 0
for case in summary["cases"]:
    cells = []
    for m in methods:
        r = runs.get((case, m))
        if not r or r.get("status") != "done":
            cells.append(r.get("status", "missing") if r else "missing")
            continue
        q = r["metrics"]
        si = q["self_intersections"].get("created")
        cells.append("%d / %s / %.3f / %.3f / %.2f" % (
            q["flipped_faces"]["count"], "n/a" if si is None else si, q["handle_error"]["max_pct"],
            q["distortion"]["area"]["p95"], q["distortion"]["conformal"]["p95"]))
    print(f"| {case} | " + " | ".join(cells) + " |")
    d, a = runs.get((case, "dragd3d")), runs.get((case, "arap"))
    if d and a and d.get("status") == a.get("status") == "done":
        dq, aq = d["metrics"], a["metrics"]
        if (dq["flipped_faces"]["count"] > aq["flipped_faces"]["count"] or
                (dq["self_intersections"].get("created") or 0) > (aq["self_intersections"].get("created") or 0) or
                dq["handle_error"]["max_pct"] > 1.0):
            worse += 1
print(f"\ndragd3d worse than ARAP (flips or self-intersections) or above 1 % handle error: {worse} case(s)")
sys.exit(1 if worse else 0)
