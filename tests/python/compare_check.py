#!/usr/bin/env python3
"""An independent computation of `swarmtrace compare` (tests/compare.rs), plain Python
and pyarrow only.

    compare_check.py check K A.parquet B.parquet [...]
        prints a JSON array, one object per pair (i < j, in the order given): spearman,
        mantel_r (Pearson of the cells' ranks), knn_agreement, novelty_spearman.
    compare_check.py shuffle SRC.parquet OUT.parquet SEED
        writes OUT: SRC's metadata and cells, the cells of the population square
        symmetrically shuffled (Python's random, seeded), a matrix of the same individuals
        that hardly correlates with SRC.

A matrix's rows are the population, its columns the population then the archive; row
i's own cell is column i, which no figure uses.
"""

import itertools
import json
import random
import sys

import pyarrow as pa
import pyarrow.parquet as pq


def load(path):
    t = pq.read_table(path)
    meta = json.loads(pq.ParquetFile(path).metadata.metadata[b"swarmtrace.distances"])
    n, m = meta["rows"], meta["cols"]
    d = [[None] * m for _ in range(n)]
    cols = t.to_pydict()
    for r, c, v in zip(cols["row"], cols["col"], cols["distance"]):
        d[r][c] = v
    return d, n, m


def ranks(xs):
    order = sorted(range(len(xs)), key=lambda i: (xs[i], i))
    r = [0.0] * len(xs)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and xs[order[j + 1]] == xs[order[i]]:
            j += 1
        for k in range(i, j + 1):
            r[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return r


def pearson(a, b):
    ma, mb = sum(a) / len(a), sum(b) / len(b)
    cov = sum((x - ma) * (y - mb) for x, y in zip(a, b))
    va = sum((x - ma) ** 2 for x in a)
    vb = sum((y - mb) ** 2 for y in b)
    return cov / (va * vb) ** 0.5 if va and vb else None


def spearman(a, b):
    return pearson(ranks(a), ranks(b))


def cells(d, n, m):
    return [d[i][j] for i in range(n) for j in range(m) if j != i]


def nearest(row, i, k):
    others = sorted((v, j) for j, v in enumerate(row) if j != i)
    return {j for _, j in others[:k]}


def novelty(d, n, m, k):
    out = []
    for i in range(n):
        others = sorted(v for j, v in enumerate(d[i]) if j != i)[:k]
        out.append(sum(others) / len(others) if others else 0.0)
    return out


def check(k, paths):
    mats = [load(p) for p in paths]
    out = []
    for (pa_, (da, n, m)), (pb, (db, _, _)) in itertools.combinations(zip(paths, mats), 2):
        ca, cb = cells(da, n, m), cells(db, n, m)
        kk = min(k, m - 1)
        knn = sum(len(nearest(da[i], i, kk) & nearest(db[i], i, kk)) / kk for i in range(n)) / n
        out.append({
            "a": pa_,
            "b": pb,
            "spearman": spearman(ca, cb),
            "mantel_r": pearson(ranks(ca), ranks(cb)),
            "knn_agreement": knn,
            "novelty_spearman": spearman(novelty(da, n, m, k), novelty(db, n, m, k)),
        })
    print(json.dumps(out))


def shuffle(src, dst, seed):
    t = pq.read_table(src)
    d, n, m = load(src)
    upper = [d[i][j] for i in range(n) for j in range(i + 1, n)]
    random.Random(seed).shuffle(upper)
    it = iter(upper)
    for i in range(n):
        for j in range(i + 1, n):
            d[i][j] = d[j][i] = next(it)
    dist = pa.array([d[i][j] for i in range(n) for j in range(m)], pa.float64())
    out = t.set_column(t.schema.get_field_index("distance"), "distance", dist)
    kv = {b"swarmtrace.distances": pq.ParquetFile(src).metadata.metadata[b"swarmtrace.distances"]}
    pq.write_table(out.replace_schema_metadata(kv), dst)


if __name__ == "__main__":
    if sys.argv[1] == "check":
        check(int(sys.argv[2]), sys.argv[3:])
    elif sys.argv[1] == "shuffle":
        shuffle(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    else:
        sys.exit(f"unknown command {sys.argv[1]}")
