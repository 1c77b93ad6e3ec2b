#!/usr/bin/env python3
"""A minimal outside solver for the workbench's command adapter (docs/outside-solvers.md).

It does not import the workbench: it reads the JSON input, and writes probes.csv and one free-surface
file per snapshot time into the output folder. Its "physics" is the quasi-static pressure of the
still water under the tank-frame body force at the bottom-left corner: p = rho |f| max(0, d), with d
the depth of the probe below the initial water level measured along f. It is a contract example,
not a sloshing solver (it has no waves).

    python3 quasi_static.py INPUT.json OUTPUT_FOLDER
"""

import csv
import json
import math
import os
import sys


def main(input_path, output):
    with open(input_path, encoding="utf-8") as fh:
        job = json.load(fh)
    case, motion = job["case"], job["motion"]
    rho = case["fluid"]["density"]
    level = max(box["y"][1] for box in case["water"]["boxes"])  # the initial water level
    every = job["settings"]["output_every"]
    t_all = motion["t"]
    fx0, fy0 = motion["body_force"]["fx0"], motion["body_force"]["fy0"]
    names = [p["name"] for p in job["probes"]]
    rows = []
    dt = job["probe_interval"] * every
    n = int(math.floor(job["end_time"] / dt + 1e-9)) + 1
    if (n - 1) * dt < job["last_sample_time"] - 1e-9:  # the record must reach the last sample time
        n += 1
    for k in range(n):
        t = min(k * dt, job["end_time"])
        i = min(int(round(t * motion["sample_rate_hz"])), len(t_all) - 1)
        fx, fy = fx0[i], fy0[i]
        g = math.hypot(fx, fy)
        row = [t]
        for p in job["probes"]:
            # depth below the level along the body force (tank corner as the reference point)
            depth = ((p["x"] - 0.0) * fx + (p["y"] - level) * fy) / g if g > 0 else 0.0
            row.append(rho * g * max(depth, 0.0))
        rows.append(row)
        if k % 500 == 0:
            print(f"@progress t={t:.6f} rows={k + 1}", flush=True)
    with open(os.path.join(output, "probes.csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t"] + names)
        w.writerows(rows)
    os.makedirs(os.path.join(output, "snapshots"), exist_ok=True)
    for t, name in zip(job["snapshot_times"], job["output"]["snapshot_surface_files"]):
        with open(os.path.join(output, name), "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "polyline", "x", "y"])
            for x in (0.0, case["tank"]["length"]):
                w.writerow([t, 0, x, level])
    print(f"@result steps={len(rows)} probe_rows={len(rows)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
