#!/usr/bin/env python3
"""One run of the authors' code (jorgemcgomes/evosimbad, driven as data/authors-code/README.md
says) as the CSV committed under data/authors-code/: its log, as the driver prints it, in;
one row per generation out (standard library only).

  authors_code_csv.py RUN.log > RUN.csv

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


if __name__ == "__main__":
    main(sys.argv[1])
