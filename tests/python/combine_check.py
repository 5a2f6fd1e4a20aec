#!/usr/bin/env python3
"""Independent recomputation of each generation's `score` from `population.parquet`.

Follows docs/combinations.md, in plain Python over pyarrow's reading of the stored
columns only (fitness, novelty, and for NSGA-II diversity and genome ids; the method and
its parameters from run.json), for every generation of each run directory given:

  blend              (1 - rho) * norm(fitness) + rho * norm(novelty); fitness-only: fitness
  pmcns              criterion c' = c + max(0, (cut - c) * smoothing), cut the fitness at
                     index floor(percentile * N) (clamped) of the sorted fitness, c = 0 before
                     generation 0; score novelty if fitness >= c' else 0.01 * novelty
  progressive-blend  the same criterion; below it novelty * (f - min) / (c' - min)
  nsga2              parents (kept last generation) + offspring, Deb's non-dominated fronts
                     (maximised objectives fitness, novelty, diversity), crowding per front
                     (ends inf, interior (next - prev) / (max - min) per objective, members
                     sorted by (value, genome id)), the best N by (front, -crowding, id)
                     kept; score of a kept one 1/(f+1) + (1/f - 1/(f+1)) * w, w = c/(1+c)
                     (1 when c is inf); 0 for one not kept (and its species null)
  random             uniform in [0, 1) (the stream itself is checked in Rust)

The comparison is exact (==): the same operations in the same order as the code.

Usage: combine_check.py RUN_DIR... ; prints one line per run, exits 1 on a difference.
"""

import json
import math
import os
import sys

import pyarrow.parquet as pq


def normalise(v):
    lo, hi = min(v), max(v)
    if hi > lo:
        return [(x - lo) / (hi - lo) for x in v]
    return [0.0] * len(v)


def next_criterion(prev, fitness, c):
    s = sorted(fitness)
    i = min(int(c["percentile"] * len(s)), len(s) - 1)
    return prev + max(0.0, (s[i] - prev) * c["smoothing"])


def dominates(a, b):
    better = False
    for x, y in zip(a, b):
        if x < y:
            return False
        if x > y:
            better = True
    return better


def fronts(objs):
    n = len(objs)
    front = [0] * n
    rest = set(range(n))
    k = 1
    while rest:
        cur = [p for p in rest if not any(dominates(objs[q], objs[p]) for q in rest if q != p)]
        for p in cur:
            front[p] = k
        rest -= set(cur)
        k += 1
    return front


def crowding(objs, front, ids):
    n = len(objs)
    c = [0.0] * n
    m = len(objs[0]) if objs else 0
    for f in sorted(set(front)):
        members = [i for i in range(n) if front[i] == f]
        for o in range(m):
            s = sorted(members, key=lambda i: (objs[i][o], ids[i]))
            lo, hi = objs[s[0]][o], objs[s[-1]][o]
            c[s[0]] = math.inf
            c[s[-1]] = math.inf
            if hi > lo:
                for a, b, d in zip(s, s[1:], s[2:]):
                    c[b] += (objs[d][o] - objs[a][o]) / (hi - lo)
    return c


def nsga_score(front, c):
    lo, hi = 1.0 / (front + 1.0), 1.0 / front
    w = 1.0 if math.isinf(c) else c / (1.0 + c)
    return lo + (hi - lo) * w


def check_run(run_dir):
    spec = json.load(open(os.path.join(run_dir, "run.json")))["spec"]
    combine = spec["treatment"].get("combine", {"method": "blend"})
    method = combine["method"]
    rho = spec["novelty"]["rho"]
    gens = sorted(d for d in os.listdir(run_dir) if d.startswith("gen-") and not d.endswith(".partial"))
    problems = []
    criterion = 0.0
    seen = {"below": 0, "not_kept": 0, "parents_kept": 0}  # cases the run exercised
    parents = []  # (id, objectives) kept by the previous generation
    for g in gens:
        t = pq.read_table(os.path.join(run_dir, g, "population.parquet")).to_pydict()
        f, nov, score = t["fitness"], t["novelty"], t["score"]
        n = len(f)
        has_nov = nov[0] is not None
        bad = lambda what: problems.append(f"{run_dir}/{g}: {what}")
        if method == "blend":
            want = (
                [(1.0 - rho) * a + rho * b for a, b in zip(normalise(f), normalise(nov))]
                if has_nov
                else list(f)
            )
        elif method in ("pmcns", "progressive-blend"):
            criterion = next_criterion(criterion, f, combine)
            if any(c != criterion for c in t["criterion"]):
                bad(f"criterion {t['criterion'][0]!r}, recomputed {criterion!r}")
            lo = min(f)
            seen["below"] += sum(1 for a in f if a < criterion)
            if method == "pmcns":
                want = [b if a >= criterion else b * 0.01 for a, b in zip(f, nov)]
            else:
                want = [b if a >= criterion else b * ((a - lo) / (criterion - lo)) for a, b in zip(f, nov)]
        elif method == "nsga2":
            objs = [[f[i]] + ([nov[i]] if has_nov else []) + ([t["diversity"][i]] if "diversity" in t else []) for i in range(n)]
            union = parents + list(zip(t["genome_id"], objs))
            ids = [u[0] for u in union]
            uo = [u[1] for u in union]
            fr = fronts(uo)
            cr = crowding(uo, fr, ids)
            order = sorted(range(len(union)), key=lambda i: (fr[i], -cr[i], ids[i]))[:n]
            kept = set(order)
            off = len(parents)
            if fr[off:] != t["front"]:
                bad(f"fronts {t['front']}, recomputed {fr[off:]}")
            if cr[off:] != t["crowding"]:
                bad(f"crowding {t['crowding']}, recomputed {cr[off:]}")
            want = [nsga_score(fr[off + i], cr[off + i]) if off + i in kept else 0.0 for i in range(n)]
            species_null = [s is None for s in t["species"]]
            if species_null != [off + i not in kept for i in range(n)]:
                bad("species is null exactly for those not kept: it is not")
            seen["not_kept"] += sum(1 for i in range(n) if off + i not in kept)
            seen["parents_kept"] += sum(1 for i in order if i < off)
            parents = [union[i] for i in order]
        elif method == "random":
            if not all(0.0 <= s < 1.0 for s in score) or score == f:
                bad("random scores out of [0, 1) or equal to fitness")
            want = score
        else:
            bad(f"unknown method {method}")
            want = score
        if want != score:
            diffs = [(i, a, b) for i, (a, b) in enumerate(zip(score, want)) if a != b][:3]
            bad(f"{len([1 for a, b in zip(score, want) if a != b])} scores differ (index, stored, recomputed): {diffs}")
    cases = " ".join(f"{k}={v}" for k, v in seen.items())
    print(f"{run_dir}: {method}, {len(gens)} generations recomputed, {cases}" + (" — DIFFERENT" if problems else ""))
    return problems


def main():
    problems = []
    for d in sys.argv[1:]:
        problems += check_run(d)
    for p in problems:
        print(p, file=sys.stderr)
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
