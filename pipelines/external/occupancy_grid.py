#!/usr/bin/env python3
"""An occupancy-grid trajectory characterisation, as an external measure
(docs/external-measures.md): the share of each robot-step spent in each cell of a
CELLS x CELLS grid over the arena, averaged over an individual's simulations (a vector of
CELLS², summing to 1; the classic behaviour measure of evolutionary robotics). Reads one
generation's traces as an Arrow IPC stream (memory-mapped from the file SWARMTRACE_TRACES
names, or from stdin with `input = "stdin"`), writes the vectors as an Arrow IPC stream on
stdout. Usage: occupancy_grid.py [--cells CELLS]."""
import argparse
import json
import os
import sys

import numpy as np
import pyarrow as pa


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=10)
    cells = ap.parse_args().cells
    arena = json.loads(os.environ["SWARMTRACE_RANGES"])["x"][1]  # x and y span [0, arena]
    path = os.environ.get("SWARMTRACE_TRACES")
    reader = pa.ipc.open_stream(pa.memory_map(path) if path else sys.stdin.buffer)
    sums, sims = {}, {}
    for batch in reader:  # one simulation of one individual
        xy = [batch.column(c).to_numpy().astype(np.float64) for c in ("x", "y")]
        i, j = (np.clip((c / arena * cells).astype(np.int64), 0, cells - 1) for c in xy)
        grid = np.bincount(i * cells + j, minlength=cells * cells) / len(i)
        ind = batch.column("individual")[0].as_py()
        sums[ind] = sums.get(ind, 0.0) + grid
        sims[ind] = sims.get(ind, 0) + 1
    ids = sorted(sums)
    out = pa.table({"individual": pa.array(ids, pa.uint32()),
                    "values": pa.array([(sums[k] / sims[k]).tolist() for k in ids],
                                       pa.list_(pa.float64()))})
    with pa.ipc.new_stream(sys.stdout.buffer, out.schema) as w:
        w.write_table(out)


if __name__ == "__main__":
    main()
