#!/usr/bin/env python3
"""Compare distance matrices written by `swarmtrace distances` (pyarrow only).

Usage: compare-distances.py A.parquet B.parquet [C.parquet ...]
For every pair of matrices over the same individuals: the Spearman rank correlation of
their off-diagonal cells, and how often each row's nearest neighbour (and its 5 nearest)
agree. Also prints each matrix's median distance.
"""

import itertools
import os
import sys

import pyarrow.parquet as pq


def load(path):
    t = pq.read_table(path).to_pydict()
    n = max(t["row"]) + 1
    m = max(t["col"]) + 1
    d = [[0.0] * m for _ in range(n)]
    for r, c, v in zip(t["row"], t["col"], t["distance"]):
        d[r][c] = v
    return d


def ranks(xs):
    order = sorted(range(len(xs)), key=lambda i: xs[i])
    r = [0.0] * len(xs)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and xs[order[j + 1]] == xs[order[i]]:
            j += 1
        for k in range(i, j + 1):
            r[order[k]] = (i + j) / 2
        i = j + 1
    return r


def spearman(a, b):
    ra, rb = ranks(a), ranks(b)
    ma, mb = sum(ra) / len(ra), sum(rb) / len(rb)
    cov = sum((x - ma) * (y - mb) for x, y in zip(ra, rb))
    va = sum((x - ma) ** 2 for x in ra) ** 0.5
    vb = sum((y - mb) ** 2 for y in rb) ** 0.5
    return cov / (va * vb) if va and vb else float("nan")


def nearest(d, i, k):
    others = sorted((v, j) for j, v in enumerate(d[i]) if j != i)
    return {j for _, j in others[:k]}


names = [os.path.basename(p) for p in sys.argv[1:]]
mats = {n: load(p) for n, p in zip(names, sys.argv[1:])}
for n, d in mats.items():
    cells = sorted(v for i, row in enumerate(d) for j, v in enumerate(row) if i != j)
    print(f"{n}: {len(d)} x {len(d[0])}, median distance {cells[len(cells) // 2]:.4f}")
for a, b in itertools.combinations(names, 2):
    da, db = mats[a], mats[b]
    n = len(da)
    off = [(i, j) for i in range(n) for j in range(n) if i != j]
    rho = spearman([da[i][j] for i, j in off], [db[i][j] for i, j in off])
    nn1 = sum(nearest(da, i, 1) == nearest(db, i, 1) for i in range(n)) / n
    nn5 = sum(len(nearest(da, i, 5) & nearest(db, i, 5)) for i in range(n)) / (5 * n)
    print(f"{a} vs {b}: Spearman {rho:.3f}, same nearest neighbour {nn1:.0%}, "
          f"5-nearest overlap {nn5:.0%}")
