#!/usr/bin/env python3
"""Figures of docs/fidelity.md from run directories (needs pyarrow: `.venv/bin/python`).

  fidelity.py gen0 RUN_DIR...      generation 0 of each run: the share of individuals scoring
                                   exactly the never-moving fitness, median, best, > 0.1, > 0.3
  fidelity.py curve RUN_DIR...     best fitness per generation of each run, and the number of
                                   runs whose best post-evaluated fitness stays below 0.1
  fidelity.py table NAME=DIR...    one row per study (DIR holds run-*/): runs, runs below 0.1
                                   (best post-evaluated) at their last generation, the median
                                   generation of escape (first post-evaluated >= 0.1), the
                                   median gen-0 best, and the median best post-evaluated at
                                   generations 10 and 20 of the full runs
  fidelity.py agg NAME=DIR...      aggregation: gen-0 median and best, gen-0 count above 0.6,
                                   best post-evaluated at generations 5, 10, 20
  fidelity.py csv DIR              every finished run of DIR (run-*/ with `done`) as CSV on
                                   standard output: run, generation, best, median (training
                                   fitness of the population), post (the champion's
                                   post-evaluated harmonic mean), gen0_above_0.6; the record
                                   committed under data/fidelity/ (pyarrow needed)

  fidelity.py contrast THEIRS=DIR NAME=FILE.csv...
                                   aggregation, their code's runs (DIR of run-*.csv) against
                                   each swarmtrace study: never reaching 0.66 (Fisher's
                                   exact), generations to 0.66 and the training best at 20
                                   (Mann-Whitney, Â12)

  fidelity.py fill [DOC]           rewrites the `<!-- table:NAME -->` blocks of DOC (default
                                   docs/fidelity.md) from data/fidelity/ and data/authors-code/

`table` and `agg` read a study either from DIR (run directories) or from a CSV written by
`csv` (NAME=FILE.csv): the tables of docs/fidelity.md recompute from data/fidelity/ alone,
with the standard library only.
"""
import csv as csvmod
import glob
import os
import sys

try:
    import pyarrow.parquet as pq
except ImportError:  # `table` and `agg` over committed CSVs need only the standard library
    pq = None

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


def gens_of(r):
    return sorted(glob.glob(os.path.join(r, "gen-[0-9]*[0-9]")))


def median(v):
    v = sorted(v)
    n = len(v)
    return (v[(n - 1) // 2] + v[n // 2]) / 2 if n else float("nan")


def runs_of(d):
    return sorted(r for r in glob.glob(os.path.join(d, "run-*")) if os.path.exists(os.path.join(r, "done")))


def best_post_by(r, g):
    """Best post-evaluated fitness up to generation g (None if the run is shorter)."""
    gens = gens_of(r)
    if len(gens) <= g:
        return None
    return max(post(x) for x in gens[: g + 1])


def load(d):
    """A study's finished runs: per run, per generation (best, median, post, above_0.6)."""
    if d.endswith(".csv"):
        runs = {}
        with open(d, newline="") as f:
            for row in csvmod.DictReader(f):
                runs.setdefault(int(row["run"]), []).append(
                    (int(row["generation"]), float(row["best"]), float(row["median"]),
                     float(row["post"]), int(row["gen0_above_0.6"] or 0)))
        out = []
        for r in sorted(runs):
            rows = sorted(runs[r])
            assert [g for g, *_ in rows] == list(range(len(rows))), f"{d}: run {r}: generations not 0..n"
            out.append([x[1:] for x in rows])
        return out
    out = []
    for r in runs_of(d):
        recs = []
        for i, g in enumerate(gens_of(r)):
            f = fitness(g)
            recs.append((f[-1], median(f), post(g), sum(v > 0.6 for v in f) if i == 0 else 0))
        out.append(recs)
    return out


def studies(args):
    """(name, runs) of each NAME=DIR or NAME=FILE.csv argument that has finished runs."""
    for a in args:
        name, d = a.split("=", 1)
        runs = load(d)
        if runs:
            yield name, runs


def to_csv(args):
    (d,) = args
    w = csvmod.writer(sys.stdout, lineterminator="\n")
    w.writerow(["run", "generation", "best", "median", "post", "gen0_above_0.6"])
    for r in runs_of(d):
        run = int(os.path.basename(r).split("-")[1])
        for i, g in enumerate(gens_of(r)):
            f = fitness(g)
            w.writerow([run, i, repr(f[-1]), repr(median(f)), repr(post(g)),
                        sum(v > 0.6 for v in f) if i == 0 else ""])


def table(args):
    print("| study | runs | below 0.1 at the end | escape generation: post-evaluated ≥ 0.1 (median, range) | population best ≥ 0.1 (median, range) | gen-0 best (median) | best post-evaluated at 10 / 20 / 50 (median of the full runs) |")
    print("|---|---|---|---|---|---|---|")
    for name, runs in studies(args):
        below, esc, g0, pesc = 0, [], [], []
        marks = {10: [], 20: [], 49: []}
        for recs in runs:
            bests = [x[0] for x in recs]
            posts = [x[2] for x in recs]
            g0.append(bests[0])
            pf = next((i for i, b in enumerate(bests) if b >= 0.1), None)
            if pf is not None:
                pesc.append(pf)
            first = next((i for i, p in enumerate(posts) if p >= 0.1), None)
            if first is None:
                below += 1
            else:
                esc.append(first)
            for m in marks:
                if len(posts) > m:
                    marks[m].append(max(posts[: m + 1]))
        e = f"{median(esc):.0f} ({min(esc)}–{max(esc)})" if esc else "–"
        pe = f"{median(pesc):.0f} ({min(pesc)}–{max(pesc)})" if pesc else "–"
        mk = " / ".join(f"{median(v):.3f}" if v else "–" for v in marks.values())
        print(f"| {name} | {len(runs)} | {below} | {e} | {pe} | {median(g0):.3f} | {mk} |")


def agg(args):
    print("| study | runs | gen-0 median | gen-0 best (per run) | gen-0 above 0.6 | first generation with best ≥ 0.66 (per run) | best post-evaluated at 5 / 10 / 20 (per run) |")
    print("|---|---|---|---|---|---|---|")
    for name, runs in studies(args):
        meds, bests, above, marks, reach = [], [], [], [], []
        for recs in runs:
            meds.append(recs[0][1])
            bests.append(recs[0][0])
            above.append(recs[0][3])
            b = [x[0] for x in recs]
            posts = [x[2] for x in recs]
            reach.append(next((str(i) for i, v in enumerate(b) if v >= 0.66), f">{len(b) - 1}"))
            marks.append("/".join(
                "–" if len(posts) <= g else f"{max(posts[: g + 1]):.2f}" for g in (5, 10, 19)))
        print(f"| {name} | {len(runs)} | {median(meds):.3f} | {', '.join(f'{b:.2f}' for b in bests)} "
              f"| {', '.join(map(str, above))} | {', '.join(reach)} | {'; '.join(marks)} |")


def first_reach(bests, level=0.66):
    """The first generation whose training best is at least `level`, or None."""
    return next((i for i, v in enumerate(bests) if v >= level), None)


def reach(args):
    """Aggregation, item 1 of issue 31: generations to a training best >= 0.66 and the
    training best at generation 20 (median over runs; a run that never reaches it counts
    as its length)."""
    print("| study | runs | generation of training best ≥ 0.66 (median; per run) | training best at generation 20 (median; range) |")
    print("|---|---|---|---|")
    for name, runs in studies(args):
        gens, at20 = [], []
        for recs in runs:
            b = [x[0] for x in recs]
            gens.append(first_reach(b))
            if len(b) > 20:
                at20.append(b[20])
        shown = [str(g) if g is not None else f">{len(r) - 1}" for g, r in zip(gens, runs)]
        g_med = median([g if g is not None else len(r) for g, r in zip(gens, runs)])
        t = f"{median(at20):.3f} ({min(at20):.3f}–{max(at20):.3f})" if at20 else "–"
        print(f"| {name} | {len(runs)} | {g_med:.1f}; {', '.join(shown)} | {t} |")


def start(args):
    """The initial population of each run: its best and median (training fitness), median
    and range over the runs (resource sharing, item 1 of issue 31)."""
    print("| study | runs | gen-0 best of the population (median; range over runs) | gen-0 population median (median over runs) |")
    print("|---|---|---|---|")
    for name, runs in studies(args):
        bests = [recs[0][0] for recs in runs]
        meds = [recs[0][1] for recs in runs]
        print(f"| {name} | {len(runs)} | {median(bests):.3f}; {min(bests):.3f}–{max(bests):.3f} | {median(meds):.4f} |")


def mann_whitney(x, y):
    """Two-sided Mann-Whitney U of x against y as `swarmtrace report` computes it (normal
    approximation, tie and continuity correction; src/report/stats.rs): (p, Â12), Â12 the
    probability that a value of x exceeds one of y, ties counting one half."""
    import math
    allv = sorted((v, i) for i, v in enumerate(list(x) + list(y)))
    ranks, ties, i = [0.0] * len(allv), 0.0, 0
    while i < len(allv):
        j = i + 1
        while j < len(allv) and allv[j][0] == allv[i][0]:
            j += 1
        for _, k in allv[i:j]:
            ranks[k] = (i + 1 + j) / 2
        ties += (j - i) ** 3 - (j - i)
        i = j
    n1, n2 = len(x), len(y)
    n = n1 + n2
    u1 = sum(ranks[:n1]) - n1 * (n1 + 1) / 2
    sigma = math.sqrt(n1 * n2 / 12 * ((n + 1) - ties / (n * (n - 1))))
    z = (max(u1, n1 * n2 - u1) - n1 * n2 / 2 - 0.5) / sigma
    return min(1.0, max(0.0, math.erfc(z / math.sqrt(2)))), u1 / (n1 * n2)


def fisher(a, b, c, d):
    """Two-sided Fisher's exact test of the 2×2 table [[a, b], [c, d]]: the sum of the
    probabilities of the tables with the same margins no likelier than this one."""
    from math import comb
    n1, n2, k = a + b, c + d, a + c
    p = lambda x: comb(n1, x) * comb(n2, k - x) / comb(n1 + n2, k)
    p0 = p(a)
    return sum(p(x) for x in range(max(0, k - n2), min(k, n1) + 1) if p(x) <= p0 * (1 + 1e-7))


def contrast(args):
    """Aggregation, their code against swarmtrace (issue 31, item 1): the first argument is
    their study (NAME=DIR of data/authors-code/<study>/run-*.csv), the others swarmtrace's
    (NAME=FILE.csv of data/fidelity/). Per swarmtrace study: the runs whose training best
    never reaches 0.66 (Fisher's exact, two-sided), the generations to reach it (a run
    that never does counts as its length, a tie at the censoring point) and the training
    best at generation 20, each by Mann-Whitney with Â12 (their code over swarmtrace)."""
    from authors_code_csv import load, run_files
    name, d = args[0].split("=", 1)
    theirs = [[float(r["best"]) for r in load(p)] for p in run_files(d)]

    def reading(runs):
        first = [first_reach(b) for b in runs]
        gens = [len(b) if g is None else g for g, b in zip(first, runs)]
        return gens, first.count(None), [b[20] for b in runs if len(b) > 20]

    tg, tn, t20 = reading(theirs)
    print(f"| {name} against | runs | never ≥ 0.66 in {len(theirs[0])} generations (Fisher's exact p) "
          "| generations to a training best ≥ 0.66, never counted as the run's length (medians; "
          "Mann-Whitney p; Â12) | training best at generation 20 (medians; Mann-Whitney p; Â12) |")
    print("|---|---|---|---|---|")
    for other, runs in studies(args[1:]):
        og, on, o20 = reading([[x[0] for x in recs] for recs in runs])
        pg, ag = mann_whitney(tg, og)
        p20, a20 = mann_whitney(t20, o20)
        pf = fisher(tn, len(tg) - tn, on, len(og) - on)
        print(f"| {other} | {len(tg)} / {len(og)} | {tn} / {on} ({pf:.3f}) "
              f"| {median(tg):.1f} / {median(og):.1f}; {pg:.3f}; {ag:.2f} "
              f"| {median(t20):.3f} / {median(o20):.3f}; {p20:.3f}; {a20:.2f} |")


# The tables of docs/fidelity.md kept between `<!-- table:NAME -->` markers, and how each
# is computed from data/fidelity/ (and data/authors-code/).
SENSING = ["rs-range-0.5", "rs-range-0.25", "rs-range-0.1", "rs-range-on-top", "rs-charge-0.02",
           "rs-station-sep-0.2", "rs-station-sep-0.5", "rs-station-sep-1.0"]
BLOCKS = {
    "sensing": ("table", SENSING),
    "conditions": ("reach", ["ag-conditions-shared", "ag-conditions-per-individual"]),
    "starts": ("start", ["rs-conditions-per-individual"]),
    "rs-conditions": ("table", ["rs-conditions-per-individual"]),
}


def fill(args):
    """Rewrites the `<!-- table:NAME -->` blocks of the given Markdown file (default
    docs/fidelity.md) from the committed records."""
    import contextlib
    import io
    import re
    import subprocess
    doc = args[0] if args else "docs/fidelity.md"
    text = open(doc).read()
    tables = {}
    for block, (cmd, names) in BLOCKS.items():
        have = [f"{n}=data/fidelity/{n}.csv" for n in names if os.path.exists(f"data/fidelity/{n}.csv")]
        if have:
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                COMMANDS[cmd](have)
            tables[block] = out.getvalue().rstrip("\n")
    dirs = sorted(glob.glob("data/authors-code/*/"))
    if dirs:
        tables["authors"] = subprocess.run(
            [sys.executable, "scripts/authors_code_csv.py", "table", *dirs],
            capture_output=True, text=True, check=True).stdout.rstrip("\n")
    if os.path.isdir("data/authors-code/ag-paper"):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            contrast(["ag-paper=data/authors-code/ag-paper"]
                     + [f"{n}=data/fidelity/{n}.csv" for n in BLOCKS["conditions"][1]])
        tables["authors-aggregation"] = out.getvalue().rstrip("\n")
    for block, t in tables.items():
        pat = re.compile(r"<!-- table:%s -->\n.*?<!-- /table:%s -->" % (re.escape(block), re.escape(block)), re.S)
        if not pat.search(text):
            sys.exit(f"{doc}: no <!-- table:{block} --> block")
        text = pat.sub(lambda m: f"<!-- table:{block} -->\n{t}\n<!-- /table:{block} -->", text)
    open(doc, "w").write(text)


COMMANDS = {"gen0": gen0, "curve": curve, "table": table, "agg": agg, "csv": to_csv,
            "reach": reach, "start": start, "contrast": contrast, "fill": fill}

if __name__ == "__main__":
    cmd, runs = sys.argv[1], sys.argv[2:]
    COMMANDS[cmd](runs)
