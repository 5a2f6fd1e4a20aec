"""Recomputes a report's Mann-Whitney table with SciPy (issue 35 item 7).

Reads REPORT/fitness-samples.csv (every run's value at each sampled generation) and
REPORT/mann-whitney.csv (the report's tests), and checks every row: U and the two-sided
p-value against scipy.stats.mannwhitneyu (asymptotic, continuity correction), the
Vargha-Delaney A12 as U / (n_a n_b) with SciPy's U, its magnitude, and the Holm-corrected
p-values over each (task, generation)'s pairs, computed here by hand from SciPy's p-values.
Prints the number of rows checked; exits 1 on the first mismatch.
"""

import csv
import sys
from collections import defaultdict

from scipy.stats import mannwhitneyu


def close(a, b, tol=1e-9):
    return abs(a - b) <= tol * max(1.0, abs(b))


def magnitude(a):
    d = max(a, 1.0 - a)
    if d >= 0.71:
        return "large"
    if d >= 0.64:
        return "medium"
    if d >= 0.56:
        return "small"
    return "negligible"


def holm(ps):
    m = len(ps)
    order = sorted(range(m), key=lambda i: ps[i])
    out = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * ps[i]))
        out[i] = running
    return out


def main(report):
    samples = defaultdict(list)
    with open(f"{report}/fitness-samples.csv") as f:
        for r in csv.DictReader(f):
            samples[(r["task"], r["generation"], r["treatment"])].append(float(r["best_so_far"]))
    rows = list(csv.DictReader(open(f"{report}/mann-whitney.csv")))
    families = defaultdict(list)
    checked = 0
    for r in rows:
        if not r["p_value"]:
            continue
        x = samples[(r["task"], r["generation"], r["treatment_a"])]
        y = samples[(r["task"], r["generation"], r["treatment_b"])]
        res = mannwhitneyu(x, y, alternative="two-sided", method="asymptotic")
        a12 = res.statistic / (len(x) * len(y))
        where = f"{r['task']} gen {r['generation']} {r['treatment_a']} vs {r['treatment_b']}"
        for name, got, want in [
            ("u_a", float(r["u_a"]), res.statistic),
            ("p_value", float(r["p_value"]), res.pvalue),
            ("a12", float(r["a12"]), a12),
        ]:
            if not close(got, want):
                sys.exit(f"{where}: {name} {got} but SciPy gives {want}")
        if r["a12_magnitude"] != magnitude(a12):
            sys.exit(f"{where}: magnitude {r['a12_magnitude']}, expected {magnitude(a12)}")
        families[(r["task"], r["generation"])].append((r, res.pvalue))
        checked += 1
    for key, fam in families.items():
        for (r, _), want in zip(fam, holm([p for _, p in fam])):
            if not close(float(r["p_holm"]), want):
                sys.exit(f"{key} {r['treatment_a']} vs {r['treatment_b']}: Holm {r['p_holm']}, expected {want}")
            if (r["significant_holm"] == "true") != (want < 0.05):
                sys.exit(f"{key}: significant_holm {r['significant_holm']} but Holm p {want}")
    print(f"checked {checked} tests in {len(families)} families")


if __name__ == "__main__":
    main(sys.argv[1])
