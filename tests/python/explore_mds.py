#!/usr/bin/env python3
"""An independent computation of the explorer's maps (tests/explore.rs), with NumPy.

    explore_mds.py RUN_DIR INDEX.HTML

For every generation mapped in the page: the population's distances from the run's own
gen-NNNN/distances.parquet (pyarrow), B = -1/2 J D^2 J, numpy.linalg.eigh, the two
largest eigenpairs X = V sqrt(lambda); the page's coordinates taken back through its
stored alignment (raw = (p - t) Q^T, Q orthogonal) must equal X up to the sign of each
axis; the archive members (the distances' extra columns) must sit where Gower's formula
puts them, y = 1/2 Lambda^-1 X^T (diag B - a^2); the variance share must be
(l1 + l2) / sum of the positive eigenvalues. Prints a JSON summary; exits 1 on a mismatch.
"""

import json
import re
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq


def distances(path):
    t = pq.read_table(path)
    meta = json.loads(pq.ParquetFile(path).metadata.metadata[b"swarmtrace.distances"])
    n, m = meta["rows"], meta["cols"]
    d = np.zeros((n, m))
    d[np.asarray(t["row"]), np.asarray(t["col"])] = np.asarray(t["distance"])
    return d, meta


def main():
    run, page = Path(sys.argv[1]), Path(sys.argv[2]).read_text()
    data = json.loads(re.search(r'<script id="data" type="application/json">(.*?)</script>',
                                page, re.S).group(1).replace("<\\/", "</"))
    r = data["runs"][0]
    problems, checked, worst = [], 0, 0.0
    for g in r["gens"]:
        d, meta = distances(run / f"gen-{g['g']:04d}" / "distances.parquet")
        n = meta["rows"]
        pop = d[:, :n]
        pop = (pop + pop.T) / 2
        j = np.eye(n) - np.ones((n, n)) / n
        b = -0.5 * j @ (pop ** 2) @ j
        lam, vec = np.linalg.eigh(b)
        order = np.argsort(lam)[::-1]
        lam, vec = lam[order], vec[:, order]
        scale = max(abs(lam[0]), 1.0)
        pos = lam[lam > 1e-12 * scale].sum()
        x = vec[:, :2] * np.sqrt(np.maximum(lam[:2], 0))
        q = np.array(g["q"]).reshape(2, 2)
        if np.abs(q @ q.T - np.eye(2)).max() > 1e-5:
            problems.append(f"generation {g['g']}: Q is not orthogonal: {q}")
        t = np.array(g["t"])
        got = (np.array([[p[1], p[2]] for p in g["pop"]]) - t) @ q.T
        if [p[0] for p in g["pop"]] != meta["row_individuals"]:
            problems.append(f"generation {g['g']}: the points are not the rows of the distances")
        span = np.abs(x).max() + 1e-12
        for axis in range(2):
            if lam[axis] <= 1e-9 * scale:
                continue
            # Up to sign; an axis whose eigenvalue is repeated is not determined.
            if axis + 1 < n and abs(lam[axis] - lam[axis + 1]) < 1e-6 * scale:
                continue
            err = min(np.abs(got[:, axis] - x[:, axis]).max(), np.abs(got[:, axis] + x[:, axis]).max())
            worst = max(worst, err / span)
            if err > 1e-4 * span:
                problems.append(f"generation {g['g']} axis {axis}: coordinates differ by {err} (scale {span})")
            sign = 1.0 if np.abs(got[:, axis] - x[:, axis]).max() <= err else -1.0
            # The archive, by Gower's formula with NumPy's axes (in the page's sign).
            a = d[:, n:]
            if a.shape[1]:
                want = 0.5 * (x[:, axis] @ (np.diag(b)[:, None] - a ** 2)) / lam[axis] * sign
                arc = (np.array([[p[1], p[2]] for p in g["arc"]]) - t) @ q.T
                aerr = np.abs(arc[:, axis] - want).max()
                if aerr > 1e-4 * max(span, np.abs(want).max()):
                    problems.append(f"generation {g['g']} axis {axis}: archive placed {aerr} off")
        share = (max(lam[0], 0) + max(lam[1], 0)) / pos if pos > 0 else None
        if (share is None) != (g["share"] is None) or (share is not None and abs(share - g["share"]) > 1e-5):
            problems.append(f"generation {g['g']}: variance share {g['share']}, NumPy {share}")
        checked += 1
    print(json.dumps({"generations": checked, "worst_relative_error": worst, "problems": problems}))
    sys.exit(1 if problems or checked == 0 else 0)


if __name__ == "__main__":
    main()
