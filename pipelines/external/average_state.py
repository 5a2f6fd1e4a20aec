#!/usr/bin/env python3
"""The sampled average state (docs/characterise.md, "Sampled average state"), re-implemented
in numpy as an external measure (docs/external-measures.md): reads one generation's traces
as an Arrow IPC stream (one record batch per simulation; memory-mapped from the file
SWARMTRACE_TRACES names, or from stdin with `input = "stdin"`), writes one vector per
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


def window_means(batch, task, rng, windows):
    """The average state of one simulation: per window of rows (rows by step, then robot;
    the last len % W rows left out), the mean of each element of the normalised canonical
    vector, windows first. Normalising is affine and clamps, so the mean of
    clamp((v - lo) / (hi - lo), 0, 1) is (mean(clip(v, lo, hi)) - lo) / (hi - lo): the
    columns are clipped and summed as they are stored (float32, summed in float64) and
    only the W means are normalised; the maximum over a triple of sectors is taken before
    (the normalisation is monotone)."""
    per = batch.num_rows // windows
    cut = per * windows

    def col(name):
        return batch.column(name).to_numpy()[:cut]

    def mean(name, x):
        lo, hi = rng[name]
        x = np.clip(x, np.float32(lo), np.float32(hi))
        s = x.reshape(windows, per).sum(axis=1, dtype=np.float64)
        return (s / per - lo) / (hi - lo)

    arrays = ["wall", "robot"] + (["station"] if task == "resource-sharing" else [])
    cols = []
    for a in arrays:
        for t in TRIPLES:
            names = [f"s_{a}_{s}" for s in t]
            m = np.maximum(np.maximum(col(names[0]), col(names[1])), col(names[2]))
            cols.append(mean(names[0], m))
    singles = ["s_near"] if task == "aggregation" else ["s_on_station", "s_energy"]
    cols += [mean(n, col(n)) for n in singles]
    # The wheels as applied (0.5, speed 0, when halted) and the effective stop.
    halted = col("e_halt") > 0.5
    for w in ["e_left", "e_right"]:
        cols.append(mean(w, np.where(halted, np.float32(0.5), col(w))))
    cols.append(halted.reshape(windows, per).sum(axis=1, dtype=np.float64) / per)
    return np.stack(cols, axis=1).ravel()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--windows", type=int, default=10)
    windows = ap.parse_args().windows
    path = os.environ.get("SWARMTRACE_TRACES")
    reader = pa.ipc.open_stream(pa.memory_map(path) if path else sys.stdin.buffer)
    task = os.environ["SWARMTRACE_TASK"]
    rng = ranges(reader.schema)
    sums, sims = {}, {}
    for batch in reader:  # one simulation
        vec = window_means(batch, task, rng, windows)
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
