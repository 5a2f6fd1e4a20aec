#!/usr/bin/env python3
"""The sampled average state (docs/characterise.md, "Sampled average state"), re-implemented
in numpy as an external measure (docs/external-measures.md): reads one generation's traces
as an Arrow IPC stream on stdin (one record batch per simulation), writes one vector per
individual as an Arrow IPC stream on stdout. Usage: average_state.py [--windows W]."""
import argparse
import os
import sys

import numpy as np
import pyarrow as pa

TRIPLES = [[7, 0, 1], [1, 2, 3], [3, 4, 5], [5, 6, 7]]


def ranges(schema):
    """Each sensor and effector column's (min, max), from the trace's field metadata."""
    out = {}
    for f in schema:
        md = f.metadata or {}
        if b"min" in md:
            out[f.name] = (float(md[b"min"]), float(md[b"max"]))
    return out


def canonical(batch, task, rng):
    """The normalised canonical state vector of every row: (rows, n), float64."""
    def norm(name, x=None):
        lo, hi = rng[name]
        x = batch.column(name).to_numpy().astype(np.float64) if x is None else x
        return np.clip((x - lo) / (hi - lo), 0.0, 1.0)

    arrays = ["wall", "robot"] + (["station"] if task == "resource-sharing" else [])
    cols = [np.max([norm(f"s_{a}_{s}") for s in t], axis=0) for a in arrays for t in TRIPLES]
    singles = ["s_near"] if task == "aggregation" else ["s_on_station", "s_energy"]
    cols += [norm(n) for n in singles]
    # The wheels as applied (0.5, speed 0, when halted) and the effective stop.
    halted = batch.column("e_halt").to_numpy() > 0.5
    for w in ["e_left", "e_right"]:
        raw = batch.column(w).to_numpy().astype(np.float64)
        cols.append(norm(w, np.where(halted, 0.5, raw)))
    cols.append(halted.astype(np.float64))
    return np.stack(cols, axis=1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--windows", type=int, default=10)
    windows = ap.parse_args().windows
    reader = pa.ipc.open_stream(sys.stdin.buffer)
    task = os.environ["SWARMTRACE_TASK"]
    rng = ranges(reader.schema)
    sums, sims = {}, {}
    for batch in reader:  # one simulation, rows by step then robot
        v = canonical(batch, task, rng)
        per = len(v) // windows
        vec = v[: per * windows].reshape(windows, per, -1).mean(axis=1).ravel()
        ind = int(batch.column("individual")[0].as_py())
        sums[ind] = sums.get(ind, 0.0) + vec
        sims[ind] = sims.get(ind, 0) + 1
    ids = sorted(sums)
    values = [(sums[i] / sims[i]).tolist() for i in ids]
    out = pa.table({"individual": pa.array(ids, pa.uint32()),
                    "values": pa.array(values, pa.list_(pa.float64()))})
    with pa.ipc.new_stream(sys.stdout.buffer, out.schema) as w:
        w.write_table(out)


if __name__ == "__main__":
    main()
