#!/usr/bin/env python3
"""Independent recomputation of swarmtrace's characterisations and distances.

Follows DESIGN section 6 (and section 4 for the domain vectors) row by row, in plain
Python over pyarrow's reading of the trace (and, for the smoothed state count and the
Hamming measure, their definitions in docs/characterise.md), and compares with the files written by
`swarmtrace characterise` and `swarmtrace distances`.

Usage: recompute.py MANIFEST.json, where the manifest is
  {"cases": [{"name", "trace", "measure", "params", "chars",
              "distances" (optional), "against_trace" and "against_chars" (optional)}]}
Exits 0 when every case matches, 1 otherwise (with the differences on stderr).
"""

import json
import math
import sys

import pyarrow.parquet as pq

TRIPLES = [(7, 0, 1), (1, 2, 3), (3, 4, 5), (5, 6, 7)]  # front, left, back, right
ARENA, RADIUS, ROBOT_RANGE, MAX_SPEED, ENERGY_MAX = 3.0, 0.04, 0.25, 0.12, 1000.0
STATION = (1.5, 1.5)
HALF_DIAG = ARENA * math.sqrt(2) / 2
SAMPLES = 10
M32 = 0xFFFFFFFF
TOL = 1e-12
MAPS = ("state-count", "smoothed-state-count")  # measures whose characterisations are maps


def jenkins(data):
    """Jenkins' one-at-a-time hash, u32."""
    h = 0
    for b in data:
        h = (h + b) & M32
        h = (h + (h << 10)) & M32
        h ^= h >> 6
    h = (h + (h << 3)) & M32
    h ^= h >> 11
    return (h + (h << 15)) & M32


assert jenkins(b"") == 0
assert jenkins(b"a") == 0xCA2E9442
assert jenkins(b"The quick brown fox jumps over the lazy dog") == 0x519E91F5


def round_half_up(x):
    """round(x) half away from zero for x >= 0 (x - floor(x) is exact in binary64)."""
    r = math.floor(x)
    return r + (1 if x - r >= 0.5 else 0)


class Trace:
    """A trace read with pyarrow: rows grouped by (individual, sim), ordered by (step, robot)."""

    def __init__(self, path):
        pf = pq.ParquetFile(path)
        self.meta = json.loads(pf.metadata.metadata[b"swarmtrace.trace"])
        self.task = self.meta["task"]
        self.ranges = {}
        self.raw = []  # sensor and effector columns, in schema order (the Hamming bits)
        for f in pf.schema_arrow:
            md = f.metadata or {}
            if b"min" in md:
                self.ranges[f.name] = (float(md[b"min"]), float(md[b"max"]))
            if md.get(b"role") in (b"sensor", b"effector"):
                self.raw.append(f.name)
        self.cols = pf.read().to_pydict()
        self.robots = 7 if self.task == "aggregation" else 3
        sims = {}
        for i in range(len(self.cols["step"])):
            sims.setdefault((self.cols["individual"][i], self.cols["sim"][i]), []).append(i)
        for rows in sims.values():
            rows.sort(key=lambda i: (self.cols["step"][i], self.cols["robot"][i]))
        self.sims = sims
        self.individuals = sorted({k[0] for k in sims})
        self._canon = {}

    def sims_of(self, individual):
        return [self.sims[k] for k in sorted(self.sims) if k[0] == individual]

    def canonical(self, i):
        """The normalised canonical state vector of row i."""
        if i in self._canon:
            return self._canon[i]
        c = self.cols

        def norm(name):
            lo, hi = self.ranges[name]
            return min(max((c[name][i] - lo) / (hi - lo), 0.0), 1.0)

        arrays = ["wall", "robot"] + (["station"] if self.task == "resource-sharing" else [])
        v = [max(norm(f"s_{a}_{s}") for s in t) for a in arrays for t in TRIPLES]
        singles = ["s_near"] if self.task == "aggregation" else ["s_on_station", "s_energy"]
        v += [norm(n) for n in singles]
        # The wheels as applied (speed 0, the middle of the range, when halted) and the
        # effective binary stop, as the authors' code encodes them.
        halted = c["e_halt"][i] > 0.5
        for w in ["e_left", "e_right"]:
            lo, hi = self.ranges[w]
            x = 0.5 if halted else c[w][i]
            v.append(min(max((x - lo) / (hi - lo), 0.0), 1.0))
        v.append(1.0 if halted else 0.0)
        self._canon[i] = v
        return v


def state_count(trace, individual, k, filt, stage):
    n_robots = trace.robots
    sims = trace.sims_of(individual)
    per_sim = []
    for rows in sims:
        counts = {}
        for i in rows:
            v = trace.canonical(i)
            if trace.cols["alive"][i]:
                h = jenkins(bytes(round_half_up(x * (k - 1)) for x in v))
            else:
                h = jenkins(bytes([0xFF] * len(v)))
            counts[h] = counts.get(h, 0) + 1  # robot-steps; each weighs 1/N
        if stage == "per-sim":
            counts = {h: n for h, n in counts.items() if n > filt * len(rows)}
        per_sim.append(counts)
    merged = {}
    for counts in per_sim:
        for h, n in counts.items():
            merged[h] = merged.get(h, 0) + n
    if stage == "merged":
        total = sum(len(rows) for rows in sims)
        merged = {h: n for h, n in merged.items() if n > filt * total}
    return {h: n / (n_robots * len(sims)) for h, n in merged.items()}


def state_levels(trace, individual, k, filt, stage):
    """The state count's map, with the level vector of each state (the first row seen;
    None for the dead state): what the smoothed state count smooths."""
    levels = {}
    for rows in trace.sims_of(individual):
        for i in rows:
            v = trace.canonical(i)
            if trace.cols["alive"][i]:
                lv = tuple(round_half_up(x * (k - 1)) for x in v)
                h = jenkins(bytes(lv))
            else:
                lv, h = None, jenkins(bytes([0xFF] * len(v)))
            levels.setdefault(h, lv)
    counts = state_count(trace, individual, k, filt, stage)
    return {h: (n, levels[h]) for h, n in counts.items()}


def neighbours(lv, k, budget):
    """Every level vector within L1 distance <= budget of lv (levels in 0..k-1), with its
    distance."""
    out = []

    def walk(j, cur, used):
        if j == len(lv):
            out.append((tuple(cur), used))
            return
        for d in range(-(budget - used), budget - used + 1):
            x = lv[j] + d
            if 0 <= x <= k - 1:
                cur.append(x)
                walk(j + 1, cur, used + abs(d))
                cur.pop()

    walk(0, [], 0)
    return out


def smoothed_state_count(trace, individual, k, filt, stage, radius):
    """Za[u] = sum_s a_s * max(0, 1 - |v_u - v_s|_1 / R) over the whole level space; the
    dead state similar only to itself; keyed by the Jenkins hash of u."""
    out = {}
    for h, (a, lv) in sorted(state_levels(trace, individual, k, filt, stage).items()):
        if lv is None:
            out[h] = out.get(h, 0.0) + a
            continue
        for u, d in neighbours(lv, k, radius - 1):
            key = jenkins(bytes(u))
            out[key] = out.get(key, 0.0) + a * (radius - d) / radius
    return out


def hamming_bits(trace, individual, threshold, stride):
    """The binarised sensor-effector sequence: per simulation, sampled step (step % stride
    == 0), robot: [alive (resource sharing)] + one bit per sensor and effector column,
    1 iff (v - min)/(max - min) > threshold; a dead robot's bits all 0."""
    energy = trace.task == "resource-sharing"
    c = trace.cols
    bits = []
    for rows in trace.sims_of(individual):
        for i in rows:
            if c["step"][i] % stride:
                continue
            if energy:
                if not c["alive"][i]:
                    bits += [0] * (1 + len(trace.raw))
                    continue
                bits.append(1)
            for name in trace.raw:
                lo, hi = trace.ranges[name]
                bits.append(1 if (c[name][i] - lo) / (hi - lo) > threshold else 0)
    return bits


def average_state(trace, individual, windows):
    vectors = []
    for rows in trace.sims_of(individual):
        steps = len(rows) // trace.robots
        per = steps // windows * trace.robots
        out = []
        for w in range(windows):
            window = [trace.canonical(i) for i in rows[w * per:(w + 1) * per]]
            out += [math.fsum(v[e] for v in window) / per for e in range(len(window[0]))]
        vectors.append(out)
    return [math.fsum(col) / len(vectors) for col in zip(*vectors)]


def clusters(points):
    parent = list(range(len(points)))

    def root(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(len(points)):
        for j in range(i + 1, len(points)):
            d = math.hypot(points[i][0] - points[j][0], points[i][1] - points[j][1])
            if d - 2 * RADIUS < ROBOT_RANGE:
                parent[root(i)] = root(j)
    return len({root(i) for i in range(len(points))})


def domain(trace, individual):
    c, n = trace.cols, trace.robots
    vectors = []
    for rows in trace.sims_of(individual):
        steps = len(rows) // n
        if trace.task == "aggregation":
            cm, cl = [], []
            for k in range(SAMPLES):
                t = (k + 1) * steps // SAMPLES - 1
                pts = [(c["x"][i], c["y"][i]) for i in rows[t * n:(t + 1) * n]]
                cx = sum(p[0] for p in pts) / n
                cy = sum(p[1] for p in pts) / n
                cm.append(sum(math.hypot(p[0] - cx, p[1] - cy) for p in pts) / n / HALF_DIAG)
                cl.append(clusters(pts) / n)
            vectors.append(cm + cl)
        else:
            alive_end = sum(1 for i in rows[-n:] if c["alive"][i])
            alive = [i for i in rows if c["alive"][i]]
            energy = [c["energy"][i] / ENERGY_MAX for i in alive]
            moves = []
            for i in alive:
                if c["e_halt"][i] > 0.5:
                    moves.append(0.0)
                else:
                    vl = (2 * c["e_left"][i] - 1) * MAX_SPEED
                    vr = (2 * c["e_right"][i] - 1) * MAX_SPEED
                    moves.append((abs(vl) + abs(vr)) / (2 * MAX_SPEED))
            dist = [math.hypot(c["x"][i] - STATION[0], c["y"][i] - STATION[1]) / HALF_DIAG
                    for i in alive]
            mean = lambda xs: math.fsum(xs) / len(xs) if xs else 0.0
            vectors.append([alive_end / n, mean(energy), mean(moves), mean(dist)])
    return [math.fsum(col) / len(vectors) for col in zip(*vectors)]


def characterise(trace, measure, params):
    out = {}
    for ind in trace.individuals:
        if measure == "state-count":
            out[ind] = state_count(trace, ind, params["k"], params["filter"], params["filter-stage"])
        elif measure == "smoothed-state-count":
            out[ind] = smoothed_state_count(trace, ind, params["k"], params["filter"],
                                            params["filter-stage"], params["radius"])
        elif measure == "hamming":
            out[ind] = hamming_bits(trace, ind, params["threshold"], params["stride"])
        elif measure == "average-state":
            out[ind] = average_state(trace, ind, params["windows"])
        else:
            out[ind] = domain(trace, ind)
    return out


def read_chars(path):
    pf = pq.ParquetFile(path)
    meta = json.loads(pf.metadata.metadata[b"swarmtrace.characterisation"])
    cols = pf.read().to_pydict()
    maps = meta["measure"] in MAPS
    chars = {i: ({} if maps else None) for i in meta["individuals"]}
    if maps:
        for i, s, n in zip(cols["individual"], cols["state"], cols["count"]):
            chars[i][s] = n
    elif meta["measure"] == "hamming":
        for i, b in zip(cols["individual"], cols["bits"]):
            chars[i] = [(b[j // 8] >> (j % 8)) & 1 for j in range(meta["length"])]
    else:
        for i, v in zip(cols["individual"], cols["values"]):
            chars[i] = v
    return meta, chars, pf.metadata.created_by


def bray_curtis(a, b):
    den = sum(a.values()) + sum(b.values())
    if den == 0:
        return 0.0
    num = sum(abs(a.get(s, 0.0) - b.get(s, 0.0)) for s in set(a) | set(b))
    return num / den


def distance(measure, a, b):
    if measure in MAPS:
        return bray_curtis(a, b)
    if measure == "hamming":
        return sum(x != y for x, y in zip(a, b)) / len(a) if a else 0.0
    if measure == "average-state":
        return math.fsum(abs(x - y) for x, y in zip(a, b))
    return math.sqrt(math.fsum((x - y) ** 2 for x, y in zip(a, b)))


def compare(name, mine, theirs, measure, errors):
    if sorted(mine) != sorted(theirs):
        errors.append(f"{name}: individuals {sorted(mine)} vs file {sorted(theirs)}")
        return 0.0
    worst = 0.0
    for ind in mine:
        a, b = mine[ind], theirs[ind]
        if measure in MAPS:
            if set(a) != set(b):
                errors.append(f"{name}: individual {ind}: states {sorted(set(a) ^ set(b))} "
                              f"in only one of recomputed / file")
                continue
            diffs = [abs(a[s] - b[s]) / max(abs(a[s]), 1e-300) for s in a]
        else:
            if len(a) != len(b):
                errors.append(f"{name}: individual {ind}: length {len(a)} vs {len(b)}")
                continue
            diffs = [abs(x - y) for x, y in zip(a, b)]
        worst = max([worst] + diffs)
    if worst > TOL:
        errors.append(f"{name}: largest difference {worst:g} > {TOL:g}")
    return worst


def main():
    manifest = json.load(open(sys.argv[1]))
    errors = []
    traces = {}
    for case in manifest["cases"]:
        name, measure, params = case["name"], case["measure"], case["params"]
        trace = traces.setdefault(case["trace"], Trace(case["trace"]))
        mine = characterise(trace, measure, params)
        meta, theirs, created_by = read_chars(case["chars"])
        if meta["measure"] != measure or meta.get("params", {}) != params:
            errors.append(f"{name}: file metadata {meta['measure']} {meta.get('params')}")
        if created_by != meta["software"]:
            errors.append(f"{name}: created_by {created_by!r} vs software {meta['software']!r}")
        worst = compare(name, mine, theirs, measure, errors)
        sizes = (sum(len(m) for m in mine.values()) if measure in MAPS
                 else len(next(iter(mine.values()))))
        if measure == "hamming":
            expect = (["alive"] if trace.task == "resource-sharing" else []) + trace.raw
            if meta["elements"] != expect:
                errors.append(f"{name}: bit names {meta['elements']} vs {expect}")
        line = (f"{name}: {len(mine)} individuals, "
                f"{'states' if measure in MAPS else 'length'} {sizes}, "
                f"max diff {worst:.3g}")
        if "distances" in case:
            rows = [mine[i] for i in trace.individuals]
            cols = list(rows)
            col_ids = list(trace.individuals)
            if case.get("against_trace"):
                other = traces.setdefault(case["against_trace"], Trace(case["against_trace"]))
                theirs_b = read_chars(case["against_chars"])[1]
                mine_b = characterise(other, measure, params)
                compare(name + " (against)", mine_b, theirs_b, measure, errors)
                cols += [mine_b[i] for i in other.individuals]
                col_ids += other.individuals
            pf = pq.ParquetFile(case["distances"])
            dmeta = json.loads(pf.metadata.metadata[b"swarmtrace.distances"])
            if (dmeta["rows"], dmeta["cols"]) != (len(rows), len(cols)) \
                    or dmeta["row_individuals"] != trace.individuals \
                    or dmeta["col_individuals"] != col_ids:
                errors.append(f"{name}: distances metadata {dmeta['rows']}x{dmeta['cols']}")
            d = pf.read().to_pydict()
            if len(d["row"]) != len(rows) * len(cols):
                errors.append(f"{name}: {len(d['row'])} cells, expected {len(rows) * len(cols)}")
            dworst = 0.0
            for r, c, v in zip(d["row"], d["col"], d["distance"]):
                dworst = max(dworst, abs(distance(measure, rows[r], cols[c]) - v))
            if dworst > 1e-12:
                errors.append(f"{name}: distances differ by up to {dworst:g}")
            line += f"; distances {len(rows)}x{len(cols)} ({dmeta['distance']}) max diff {dworst:.3g}"
        print(line)
    for e in errors:
        print("MISMATCH", e, file=sys.stderr)
    sys.exit(1 if errors else 0)


if __name__ == "__main__":
    main()
