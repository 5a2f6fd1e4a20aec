#!/usr/bin/env python3
"""Figures of docs/fidelity.md from run directories (needs pyarrow: `.venv/bin/python`).

  fidelity.py gen0 RUN_DIR...      generation 0 of each run: the share of individuals scoring
                                   exactly the never-moving fitness, median, best, > 0.1, > 0.3
  fitness.py curve RUN_DIR...      best fitness per generation of each run, and the number of
                                   runs whose best post-evaluated fitness stays below 0.1
"""
import glob
import os
import sys

import pyarrow.parquet as pq

STILL_RS = 0.04002  # resource sharing: robots that never move (rounded as printed)


def fitness(gen_dir):
    t = pq.read_table(os.path.join(gen_dir, "population.parquet"), columns=["fitness"])
    return sorted(t.column("fitness").to_pylist())


def post(gen_dir):
    t = pq.read_table(os.path.join(gen_dir, "post-evaluation.parquet"))
    cols = t.column_names
    col = "harmonic_mean"
    return t.column(col).to_pylist()[0]


def gen0(runs):
    print("| run | n | exactly never-moving | median | best | > 0.1 | > 0.3 |")
    print("|---|---|---|---|---|---|---|")
    for r in runs:
        f = fitness(os.path.join(r, "gen-0000"))
        n = len(f)
        still = sum(1 for v in f if round(v, 5) == STILL_RS)
        med = (f[(n - 1) // 2] + f[n // 2]) / 2
        print(
            f"| {os.path.basename(os.path.normpath(r))} | {n} | {still} ({100 * still / n:.0f}%) "
            f"| {med:.4f} | {f[-1]:.4f} | {sum(v > 0.1 for v in f)} | {sum(v > 0.3 for v in f)} |"
        )


def curve(runs, every=5):
    below = 0
    for r in runs:
        gens = sorted(glob.glob(os.path.join(r, "gen-[0-9]*[0-9]")))
        best = [fitness(g)[-1] for g in gens]
        posts = [post(g) for g in gens]
        best_post = max(posts) if posts else 0.0
        below += best_post < 0.1
        pts = " ".join(f"{i}:{b:.3f}" for i, b in enumerate(best) if i % every == 0 or i == len(best) - 1)
        print(f"{os.path.basename(os.path.normpath(r))}: best fitness by generation {pts}; "
              f"best post-evaluated {best_post:.3f}")
    print(f"runs whose best post-evaluated fitness stays below 0.1: {below} of {len(runs)}")


if __name__ == "__main__":
    cmd, runs = sys.argv[1], sys.argv[2:]
    {"gen0": gen0, "curve": curve}[cmd](runs)
