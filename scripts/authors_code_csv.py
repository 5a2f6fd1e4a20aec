#!/usr/bin/env python3
"""One run of the authors' code (jorgemcgomes/evosimbad, driven as data/authors-code/README.md
says) as the CSV committed under data/authors-code/: its log, as the driver prints it, in;
one row per generation out (standard library only).

  authors_code_csv.py RUN.log > RUN.csv
  authors_code_csv.py table STUDY_DIR...   one table row per run of each study directory
                                           (data/authors-code/<study>/run-*.csv), as in
                                           docs/fidelity.md ("Their code at the paper's
                                           protocol")

Columns: generation (0 = the initial population; the driver prints it as generation 1),
best, median, mean (the population's training fitness: the harmonic mean over its 10
simulations), species, post (the generation's best post-evaluated on 50 fresh
placements, harmonic mean; empty without post-evaluation), best_post_so_far, seconds (the
generation's wall time, as printed).
"""
import re
import sys

GEN = re.compile(r"^gen (\d+) best=([0-9.]+) bestSoFar=[0-9.]+ mean=([0-9.]+) species=(\d+) \((\d+)s\).*median=([0-9.]+)")
POST = re.compile(r"^post (\d+) post=([0-9.]+) postSoFar=([0-9.]+)")


def main(path):
    posts, rows, done = {}, [], False
    with open(path) as f:
        for line in f:
            if m := POST.match(line):
                posts[int(m[1])] = (m[2], m[3])
            elif m := GEN.match(line):
                g = int(m[1])
                p, ps = posts.get(g, ("", ""))
                rows.append([g - 1, m[2], m[6], m[3], m[4], p, ps, m[5]])
            elif line.startswith("wall "):
                done = True
    if not done:
        sys.exit(f"{path}: the run did not finish (no 'wall' line)")
    if [r[0] for r in rows] != list(range(len(rows))):
        sys.exit(f"{path}: generations are not 1..n")
    print("generation,best,median,mean,species,post,best_post_so_far,seconds")
    for r in rows:
        print(",".join(str(x) for x in r))


def load(path):
    import csv
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def run_files(d):
    """The run-*.csv files of a study directory, in run order."""
    import glob
    import os
    return sorted(glob.glob(os.path.join(d, "run-*.csv")), key=lambda p: int(os.path.basename(p)[4:-4]))


def table(dirs):
    import os
    print("| study | run | generations | first generation post-evaluated ≥ 0.1 | best post-evaluated so far at 10 / 20 / last | training best: first ≥ 0.66 / at 20 | population median at the last generation |")
    print("|---|---|---|---|---|---|---|")
    for d in dirs:
        study = os.path.basename(os.path.normpath(d))
        for p in run_files(d):
            rows = load(p)
            run = os.path.basename(p)[4:-4]
            n = len(rows)
            posts = [float(r["post"]) for r in rows if r["post"] != ""]
            bests = [float(r["best"]) for r in rows]
            if posts:
                first = next((str(i) for i, v in enumerate(posts) if v >= 0.1), "never")
                so_far = lambda g: f"{max(posts[: g + 1]):.3f}" if len(posts) > g else "–"
                marks = f"{so_far(10)} / {so_far(20)} / {max(posts):.3f}"
            else:
                first, marks = "–", "–"
            reach = next((str(i) for i, v in enumerate(bests) if v >= 0.66), "never")
            at20 = f"{bests[20]:.3f}" if n > 20 else "–"
            print(f"| {study} | {run} | {n} | {first} | {marks} | {reach} / {at20} | {float(rows[-1]['median']):.3f} |")


if __name__ == "__main__":
    if sys.argv[1] == "table":
        table(sys.argv[2:])
    else:
        main(sys.argv[1])
