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


class Layout:
    """What the average state reads, resolved once from the stream's schema: for each
    element of the canonical vector, the columns it takes the maximum of (one column for
    the single sensors and the wheels) and its range, from the field metadata."""

    def __init__(self, schema, task):
        index = {f.name: i for i, f in enumerate(schema)}
        rng = {f.name: (float(f.metadata[b"min"]), float(f.metadata[b"max"]))
               for f in schema if f.metadata and b"min" in f.metadata}
        arrays = ["wall", "robot"] + (["station"] if task == "resource-sharing" else [])
        singles = ["s_near"] if task == "aggregation" else ["s_on_station", "s_energy"]
        groups = [[f"s_{a}_{s}" for s in t] for a in arrays for t in TRIPLES]
        groups += [[n] for n in singles] + [["e_left"], ["e_right"]]
        self.elements = []
        for names in groups:
            lo, hi = rng[names[0]]
            self.elements.append(([index[n] for n in names], np.array(lo, np.float32),
                                  np.array(hi, np.float32), lo, hi - lo))
        self.halt = index["e_halt"]
        self.individual = index["individual"]


def window_means(batch, layout, windows):
    """The average state of one simulation: per window of rows (rows by step, then robot;
    the last len % W rows left out), the mean of each element of the normalised canonical
    vector, windows first. The normalisation is affine and clamps, so the mean of
    clamp((v - lo) / (hi - lo), 0, 1) is (mean(clip(v, lo, hi)) - lo) / (hi - lo): the
    columns are clipped as stored (float32, exactly), summed in float64, and only the W
    means are normalised. The maximum over a triple of sectors is taken first (the
    normalisation is monotone). The wheels are taken as applied (0.5, speed 0, when
    halted), and the last element is the effective stop."""
    per = batch.num_rows // windows
    cut = per * windows
    ones = np.ones(per)

    def col(i):
        return batch.column(i).to_numpy()[:cut]

    halted = col(layout.halt) > 0.5
    out = np.empty((windows, len(layout.elements) + 1))
    for e, (cols, lo32, hi32, lo, span) in enumerate(layout.elements):
        x = col(cols[0])
        for c in cols[1:]:
            x = np.maximum(x, col(c))
        if e >= len(layout.elements) - 2:  # a wheel
            x = np.where(halted, np.float32(0.5), x)
        x = np.clip(x, lo32, hi32)
        sums = x.reshape(windows, per).astype(np.float64) @ ones
        out[:, e] = (sums / per - lo) / span
    out[:, -1] = halted.reshape(windows, per).sum(axis=1) / per
    return out.ravel()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--windows", type=int, default=10)
    windows = ap.parse_args().windows
    path = os.environ.get("SWARMTRACE_TRACES")
    reader = pa.ipc.open_stream(pa.memory_map(path) if path else sys.stdin.buffer)
    layout = Layout(reader.schema, os.environ["SWARMTRACE_TASK"])
    sums, sims = {}, {}
    for batch in reader:  # one simulation
        vec = window_means(batch, layout, windows)
        ind = int(batch.column(layout.individual)[0].as_py())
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
