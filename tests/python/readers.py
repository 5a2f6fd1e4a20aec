"""Independent readers of every artefact kind swarmtrace writes (issue 7 item 3).

pyarrow and DuckDB read the trace, the characterisations, the distances and a run's
population, genomes, archive, post-evaluation and traces, and recompute values the tool
reported: a simulation's aggregation fitness from its last trace rows (DuckDB, against the
fitness `simulate` printed and the trace's `swarmtrace.fitness` metadata) and a state count
(DuckDB discretises and counts the states, Python hashes them, against the characterisation
file). The Python `mcap` reader reads the MCAP export with CRC validation and finds the
Foxglove schema, the channels and the provenance record.

Usage: readers.py MANIFEST.json with keys trace, printed_fitness, chars, distances, gen_dir,
mcap. Exits 0 when everything matches, 1 otherwise (differences on stderr).
"""

import json
import math
import os
import sys

import duckdb
import pyarrow.parquet as pq
from mcap.reader import make_reader

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from recompute import jenkins  # noqa: E402

ERRORS = []


def check(cond, what):
    if not cond:
        ERRORS.append(what)
    return cond


def close(a, b, tol):
    return abs(a - b) <= tol


def trace_checks(m, con):
    path = m["trace"]
    pf = pq.ParquetFile(path)
    meta = json.loads(pf.metadata.metadata[b"swarmtrace.trace"])
    recorded = json.loads(pf.metadata.metadata[b"swarmtrace.fitness"])
    check(meta["task"] == "aggregation", f"trace task {meta['task']}")
    check(pf.metadata.num_row_groups == meta["sims"], "one row group per simulation")
    for f in pf.schema_arrow:
        if f.name.startswith(("s_", "e_")):
            md = f.metadata
            check(md[b"role"] in (b"sensor", b"effector") and b"min" in md and b"max" in md,
                  f"field metadata of {f.name}")
    rows = con.execute("SELECT count(*) FROM read_parquet(?)", [path]).fetchone()[0]
    check(rows == pf.metadata.num_rows == meta["sims"] * meta["steps"] * meta["robots"],
          f"trace rows {rows}")
    # Aggregation fitness from the last rows, per simulation.
    got = con.execute(
        """
        WITH t AS (SELECT * FROM read_parquet(?)),
        last AS (SELECT sim, x::DOUBLE AS x, y::DOUBLE AS y FROM t
                 WHERE step = (SELECT max(step) FROM t)),
        c AS (SELECT sim, avg(x) AS cx, avg(y) AS cy FROM last GROUP BY sim)
        SELECT sim, 1 - avg(sqrt((x - cx) ^ 2 + (y - cy) ^ 2)) / (3 * sqrt(2) / 2)
        FROM last JOIN c USING (sim) GROUP BY sim ORDER BY sim
        """,
        [path],
    ).fetchall()
    check(len(got) == len(recorded) == len(m["printed_fitness"]), "fitness count")
    for (sim, f), rec, printed in zip(got, recorded, m["printed_fitness"]):
        check(close(f, rec, 1e-12), f"sim {sim}: DuckDB fitness {f!r} vs recorded {rec!r}")
        check(close(f, printed, 5.1e-7), f"sim {sim}: DuckDB fitness {f!r} vs printed {printed}")
    print(f"trace: {rows} rows; DuckDB fitness {[round(f, 6) for _, f in got]} matches")
    return meta


def state_count_checks(m, con, meta):
    """State count K=3, no filter: DuckDB discretises and counts; Python hashes."""
    path = m["chars"]
    pf = pq.ParquetFile(path)
    cmeta = json.loads(pf.metadata.metadata[b"swarmtrace.characterisation"])
    check(cmeta["measure"] == "state-count" and cmeta["params"]["k"] == 3, f"chars {cmeta}")
    k1 = cmeta["params"]["k"] - 1
    triples = [(7, 0, 1), (1, 2, 3), (3, 4, 5), (5, 6, 7)]
    elems = [f"greatest({', '.join(f's_{a}_{s}' for s in t)})" for a in ("wall", "robot")
             for t in triples] + ["s_near"]
    # The wheels as applied (0.5, speed 0, when halted) and the effective binary stop.
    elems += [f"CASE WHEN e_halt > 0.5 THEN 0.5 ELSE {w} END" for w in ("e_left", "e_right")]
    elems += ["CASE WHEN e_halt > 0.5 THEN 1.0 ELSE 0.0 END"]
    q = [f"(floor(least(greatest(({e})::DOUBLE, 0), 1) * {k1}) + CASE WHEN "
         f"least(greatest(({e})::DOUBLE, 0), 1) * {k1} - floor(least(greatest(({e})::DOUBLE, 0), 1)"
         f" * {k1}) >= 0.5 THEN 1 ELSE 0 END)::INTEGER" for e in elems]
    rows = con.execute(
        f"SELECT individual, [{', '.join(q)}] AS state, count(*) AS n FROM read_parquet(?) "
        "GROUP BY individual, state", [m["trace"]]).fetchall()
    mine = {}
    for ind, state, n in rows:
        h = jenkins(bytes(state))
        d = mine.setdefault(ind, {})
        d[h] = d.get(h, 0) + n / (meta["robots"] * meta["sims"])
    theirs = {}
    for ind, s, n in con.execute(
            "SELECT individual, state, count FROM read_parquet(?) ORDER BY individual, state",
            [path]).fetchall():
        theirs.setdefault(ind, {})[s] = n
    check(set(mine) == set(theirs), f"individuals {set(mine)} vs {set(theirs)}")
    for ind in mine:
        a, b = mine[ind], theirs.get(ind, {})
        check(set(a) == set(b), f"individual {ind}: {len(a)} states vs {len(b)} in the file")
        worst = max((abs(a[s] - b.get(s, math.inf)) for s in a), default=0.0)
        check(worst < 1e-12, f"individual {ind}: state counts differ by {worst}")
    print(f"characterisation: {sum(len(v) for v in mine.values())} states recomputed by DuckDB")
    # Distances: Bray-Curtis of the single individual with itself is 0.
    d = pq.read_table(m["distances"]).to_pydict()
    dmeta = json.loads(pq.ParquetFile(m["distances"]).metadata.metadata[b"swarmtrace.distances"])
    check(len(d["distance"]) == dmeta["rows"] * dmeta["cols"], "distances cells")
    n = con.execute("SELECT count(*), max(distance) FROM read_parquet(?) WHERE row = col",
                    [m["distances"]]).fetchone()
    check(n[0] == dmeta["rows"] and n[1] == 0.0, f"distance diagonal {n}")


def harmonic(values):
    return len(values) / sum(1.0 / max(f, 1e-4) for f in values)


def run_checks(m, con):
    g = m["gen_dir"]
    p = lambda name: os.path.join(g, name)  # noqa: E731
    pop = pq.read_table(p("population.parquet")).to_pydict()
    for f, sims in zip(pop["fitness"], pop["fitness_sims"]):
        check(close(f, harmonic(sims), 1e-12), f"population fitness {f} vs harmonic mean")
    genomes = pq.read_table(p("genomes.parquet")).to_pydict()
    check(genomes["genome_id"] == pop["genome_id"], "genomes ids = population ids")
    for text in genomes["genome"]:
        check(json.loads(text)["format"].startswith("swarmtrace"), "genome JSON format")
    arch = con.execute("SELECT count(*), coalesce(max(position) + 1, 0) FROM read_parquet(?)",
                       [p("archive.parquet")]).fetchone()
    arrow_arch = pq.read_table(p("archive.parquet")).to_pydict()
    check(arch[0] == arch[1] == len(arrow_arch["position"])
          and arrow_arch["position"] == list(range(arch[0])), f"archive {arch}")
    chars = con.execute("SELECT count(DISTINCT individual) FROM read_parquet(?)",
                        [p("characterisations.parquet")]).fetchone()[0]
    check(chars == len(pop["genome_id"]), f"characterised individuals {chars}")
    dist = pq.ParquetFile(p("distances.parquet"))
    dmeta = json.loads(dist.metadata.metadata[b"swarmtrace.distances"])
    check(dist.metadata.num_rows == dmeta["rows"] * dmeta["cols"]
          and dmeta["rows"] == len(pop["genome_id"]), "run distances shape")
    # Traces: the population trace's fitness metadata is the population's fitness_sims.
    tr = pq.ParquetFile(p("traces.parquet"))
    rec = json.loads(tr.metadata.metadata[b"swarmtrace.fitness"])
    check(rec == [f for sims in pop["fitness_sims"] for f in sims],
          "traces fitness = population fitness_sims")
    post = pq.read_table(p("post-evaluation.parquet")).to_pydict()
    ptr = pq.ParquetFile(p("post-evaluation-traces.parquet"))
    prec = json.loads(ptr.metadata.metadata[b"swarmtrace.fitness"])
    check(post["fitness_sims"][0] == prec, "post-evaluation fitness = its traces' fitness")
    check(close(post["harmonic_mean"][0], harmonic(prec), 1e-12), "post-evaluation mean")
    best = max(range(len(pop["fitness"])), key=lambda i: (pop["fitness"][i], -i))
    check(post["genome_id"][0] == pop["genome_id"][best], "post-evaluated = the best")
    rows = con.execute("SELECT count(*) FROM read_parquet(?)",
                       [p("post-evaluation-traces.parquet")]).fetchone()[0]
    check(rows == ptr.metadata.num_rows, "post-evaluation trace rows")
    print(f"run: population {len(pop['genome_id'])}, archive {arch[0]}, post-evaluation "
          f"{post['harmonic_mean'][0]:.6f} match")


def mcap_checks(m):
    with open(m["mcap"], "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        check("foxglove.SceneUpdate" in schemas, f"schemas {list(schemas)}")
        s = schemas.get("foxglove.SceneUpdate")
        if s:
            check(s.encoding == "jsonschema", f"schema encoding {s.encoding}")
            check(json.loads(s.data)["title"] == "foxglove.SceneUpdate", "schema title")
        topics = {c.topic: c for c in summary.channels.values()}
        want = {"/arena", "/scene"} | {f"/robot/{i}/values" for i in range(m["robots"])}
        check(set(topics) == want, f"channels {sorted(topics)}")
        check(all(c.message_encoding == "json" for c in topics.values()), "json channels")
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
        check("swarmtrace.provenance" in meta, f"metadata records {list(meta)}")
        n, last = 0, -1
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            d = json.loads(message.data)
            if channel.topic == "/scene":
                check(len(d["entities"]) == m["robots"], "one entity per robot")
                e = d["entities"][0]
                check(e["cylinders"] and e["arrows"], "robot disc and arrow")
                ts = e["timestamp"]
                check(ts["sec"] * 10**9 + ts["nsec"] == message.log_time, "entity time")
            elif channel.topic == "/robot/0/values":
                check(message.log_time == d["step"] * 100_000_000, "simulated time")
                check("s_wall_0" in d and "e_halt" in d, "values for the Plot panel")
            last = max(last, message.log_time)
            n += 1
        check(n == 1 + (m["steps"]) * (1 + m["robots"]), f"{n} messages")
    print(f"mcap: {n} messages, CRCs valid, channels {sorted(topics)}")


def main():
    m = json.load(open(sys.argv[1]))
    con = duckdb.connect()
    meta = trace_checks(m, con)
    state_count_checks(m, con, meta)
    run_checks(m, con)
    mcap_checks(m)
    for e in ERRORS:
        print("MISMATCH", e, file=sys.stderr)
    sys.exit(1 if ERRORS else 0)


if __name__ == "__main__":
    main()
