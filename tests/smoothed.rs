//! The smoothed state count end to end: a short run's traces through `characterise` and
//! `distances` equal what the evolution loop computed in memory; R = 1 gives the state
//! count's rows and distances bit for bit; a sweep setting is byte-identical to its own
//! `recharacterise`; the evolution with this treatment does not depend on the thread
//! count; bad radii and unknown keys exit 2 naming the key.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use swarmtrace::characterise::io::read_characterisations;
use swarmtrace::distance::batch::read_distances;

/// Two generations, two simulations, six individuals, traces kept; a smoothed treatment
/// (default R = 2), one at R = 1 and the state count, which share run 0's initial
/// population and conditions.
fn pipeline() -> String {
    TINY_PIPELINE
        .replace("generations = 1", "generations = 2")
        .replace("sims = 1", "sims = 2")
        .replace("population = 4", "population = 6")
        + "[treatments.SSC]\nmeasure = \"smoothed-state-count\"\n\
           [treatments.SSC1]\nmeasure = \"smoothed-state-count\"\nradius = 1\n"
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs the pipeline with `-j threads` into `t/name`; returns the experiment directory.
fn make_run(t: &Tmp, name: &str, threads: &str) -> PathBuf {
    let p = t.join("p.toml");
    std::fs::write(&p, pipeline()).unwrap();
    let e = t.join(name);
    run_ok(&["-j", threads, "run", s(&p), "--out", s(&e)], None);
    e
}

fn chars(trace: &Path, out: &Path, flags: &[&str]) {
    let mut args = vec!["characterise", "--traces", s(trace)];
    args.extend(flags);
    args.extend(["--out", s(out)]);
    run_ok(&args, None);
}

/// The `distance` column of a distances file (a run's, or the `distances` command's), in
/// row-major order.
fn distance_column(path: &Path) -> Vec<f64> {
    use arrow_array::{Array, Float64Array};
    let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
        std::fs::File::open(path).unwrap(),
    )
    .unwrap()
    .build()
    .unwrap();
    let mut out = Vec::new();
    for rb in r {
        let rb = rb.unwrap();
        let c = rb.column_by_name("distance").unwrap();
        let c = c.as_any().downcast_ref::<Float64Array>().unwrap();
        assert_eq!(c.null_count(), 0);
        out.extend(c.values().iter().copied());
    }
    out
}

/// Every column of a Parquet file, batch by batch (without the file's metadata).
fn columns(path: &Path) -> Vec<Vec<arrow_array::ArrayRef>> {
    parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
        std::fs::File::open(path).unwrap(),
    )
    .unwrap()
    .build()
    .unwrap()
    .map(|rb| rb.unwrap().columns().to_vec())
    .collect()
}

fn distances(chars: &Path, out: &Path) {
    run_ok(&["distances", "--chars", s(chars), "--out", s(out)], None);
}

#[test]
fn smoothed_state_count_end_to_end() {
    let t = Tmp::new("smoothed");
    let e1 = make_run(&t, "e1", "1");
    let e2 = make_run(&t, "e2", "2");
    // The evolution does not depend on the thread count.
    for tr in ["SSC", "SSC1", "SC"] {
        let a = tree_bytes(&e1.join(format!("aggregation/{tr}/run-0")));
        let b = tree_bytes(&e2.join(format!("aggregation/{tr}/run-0")));
        assert_eq!(
            a.keys().collect::<Vec<_>>(),
            b.keys().collect::<Vec<_>>(),
            "{tr}"
        );
        for (k, v) in &a {
            assert!(b[k] == *v, "{tr}/{k} differs between -j 1 and -j 2");
        }
    }
    let run = e1.join("aggregation/SSC/run-0");
    let gen0 = run.join("gen-0000");
    let trace = gen0.join("traces.parquet");

    // The command on the run's kept traces gives what the evolution loop computed.
    let c = t.join("ssc.parquet");
    chars(&trace, &c, &["--measure", "smoothed-state-count"]);
    let mine = read_characterisations(&c).unwrap();
    let run_chars = read_characterisations(&gen0.join("characterisations.parquet")).unwrap();
    assert_eq!(mine.meta.measure, run_chars.meta.measure);
    assert_eq!(mine.meta.individuals, run_chars.meta.individuals);
    assert_eq!(mine.chars, run_chars.chars);
    let d = t.join("ssc-d.parquet");
    distances(&c, &d);
    let mine = read_distances(&d).unwrap();
    let theirs = distance_column(&gen0.join("distances.parquet"));
    // Generation 0 compares the population with itself (the archive is still empty).
    assert_eq!((mine.meta.rows, mine.meta.cols), (6, 6));
    assert_eq!(theirs.len(), 36);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&mine.values), bits(&theirs));
    assert_eq!(bits(&distance_column(&d)), bits(&theirs));
    // Smoothing credits similar states: the smoothed maps hold more states, and some pair
    // of individuals is closer than by the plain state count.
    let sc = t.join("sc.parquet");
    chars(&trace, &sc, &["--measure", "state-count"]);
    let (n_sm, n_sc) = match (
        read_characterisations(&c).unwrap().chars,
        read_characterisations(&sc).unwrap().chars,
    ) {
        (
            swarmtrace::characterise::io::Characterisations::StateCounts(a),
            swarmtrace::characterise::io::Characterisations::StateCounts(b),
        ) => (
            a.iter().map(|m| m.states.len()).sum::<usize>(),
            b.iter().map(|m| m.states.len()).sum::<usize>(),
        ),
        _ => panic!("state maps expected"),
    };
    assert!(n_sm > n_sc, "{n_sm} smoothed states, {n_sc} plain");
    let scd = t.join("sc-d.parquet");
    distances(&sc, &scd);
    let plain = read_distances(&scd).unwrap();
    assert!(
        mine.values.iter().zip(&plain.values).any(|(a, b)| a < b),
        "no pair is closer when similar states are credited"
    );

    // R = 1: the state count's rows and distances, bit for bit (only the metadata's
    // measure name and parameters differ).
    let c1 = t.join("ssc1.parquet");
    chars(
        &trace,
        &c1,
        &["--measure", "smoothed-state-count", "--radius", "1"],
    );
    let one = read_characterisations(&c1).unwrap();
    let plain_chars = read_characterisations(&sc).unwrap();
    assert_eq!(one.chars, plain_chars.chars);
    assert_eq!(one.meta.individuals, plain_chars.meta.individuals);
    assert_eq!(one.meta.measure.name(), "smoothed-state-count");
    let d1 = t.join("ssc1-d.parquet");
    distances(&c1, &d1);
    assert_eq!(
        bits(&read_distances(&d1).unwrap().values),
        bits(&plain.values)
    );
    // And the R = 1 treatment's run gives the state-count treatment's characterisations
    // and distances in every generation (same initial population, same distances, hence
    // the same evolution).
    for g in ["gen-0000", "gen-0001"] {
        let r1 = e1.join(format!("aggregation/SSC1/run-0/{g}"));
        let sc = e1.join(format!("aggregation/SC/run-0/{g}"));
        assert_eq!(
            read_characterisations(&r1.join("characterisations.parquet"))
                .unwrap()
                .chars,
            read_characterisations(&sc.join("characterisations.parquet"))
                .unwrap()
                .chars,
            "{g}"
        );
        assert_eq!(
            bits(&distance_column(&r1.join("distances.parquet"))),
            bits(&distance_column(&sc.join("distances.parquet"))),
            "{g}"
        );
        // The populations' columns (their metadata names the treatment and measure).
        assert!(
            columns(&r1.join("population.parquet")) == columns(&sc.join("population.parquet")),
            "{g}: populations differ"
        );
    }

    // A sweep: each setting byte-identical to its own recharacterise; R = 2 (the run's
    // parameters) gives the run's own characterisations.
    let sw = t.join("sw");
    run_ok(
        &[
            "recharacterise",
            s(&run),
            "--sweep",
            "smoothed-state-count k=3 radius=1,2,3",
            "--out",
            s(&sw),
        ],
        None,
    );
    for radius in ["1", "2", "3"] {
        let o = t.join(&format!("single-{radius}"));
        run_ok(
            &[
                "-j",
                "1",
                "recharacterise",
                s(&run),
                "--measure",
                "smoothed-state-count",
                "--k",
                "3",
                "--radius",
                radius,
                "--out",
                s(&o),
            ],
            None,
        );
        let name = format!("smoothed-state-count-k3-filter0.01-radius{radius}");
        for g in ["gen-0000", "gen-0001"] {
            for f in ["characterisations.parquet", "distances.parquet"] {
                let a = std::fs::read(sw.join(format!("sweep/{name}/{g}/{f}"))).unwrap();
                let b = std::fs::read(o.join(format!("{g}/{f}"))).unwrap();
                assert!(a == b, "{name} {g} {f}: the sweep's bytes differ");
            }
            if radius == "2" {
                // The run's own parameters: its characterisations (the metadata differs:
                // it names the run's stage).
                let a = read_characterisations(&o.join(format!("{g}/characterisations.parquet")))
                    .unwrap();
                let b = read_characterisations(&run.join(format!("{g}/characterisations.parquet")))
                    .unwrap();
                assert_eq!(a.chars, b.chars, "{g}");
                assert_eq!(a.meta.individuals, b.meta.individuals, "{g}");
                assert_eq!(a.meta.measure, b.meta.measure, "{g}");
            }
        }
    }
    // The sensitivity section accepts the sweep (states figure of the smoothed maps).
    let rep = t.join("rep");
    run_ok(&["report", s(&sw), "--out", s(&rep)], None);
    let states = std::fs::read_to_string(rep.join("states-by-generation.csv")).unwrap();
    assert!(
        states.contains("smoothed-state-count-k3-filter0.01-radius3"),
        "{states}"
    );
}

#[test]
fn bad_radii_and_keys_exit_2_naming_the_key() {
    let t = Tmp::new("smoothed-bad");
    let p = t.join("p.toml");
    std::fs::write(&p, pipeline()).unwrap();
    // A trace to characterise: simulate one individual.
    let trace = t.join("agg.parquet");
    run_ok(
        &[
            "simulate",
            "--task",
            "aggregation",
            "--genome",
            "random:1",
            "--sims",
            "1",
            "--steps",
            "50",
            "--seed",
            "7",
            "--out",
            s(&trace),
        ],
        None,
    );
    let out = t.join("c.parquet");
    for (flags, key) in [
        (
            &["--measure", "smoothed-state-count", "--radius", "0"][..],
            "radius",
        ),
        (
            &["--measure", "smoothed-state-count", "--radius", "4"],
            "radius",
        ),
        (
            &["--measure", "smoothed-state-count", "--windows", "5"],
            "--windows",
        ),
        (&["--measure", "state-count", "--radius", "2"], "--radius"),
        (&["--measure", "domain", "--radius", "1"], "--radius"),
    ] {
        let mut args = vec!["characterise", "--traces", s(&trace)];
        args.extend(flags);
        args.extend(["--out", s(&out)]);
        let e = exit2(&run(&args, None));
        assert!(e.contains(key), "{flags:?}: {e}");
        assert!(!out.exists(), "{flags:?} wrote its output");
    }
    // Sweeps: a bad radius, an unknown key.
    let e = make_run(&t, "e", "2");
    let run_dir = e.join("aggregation/SSC/run-0");
    for (spec, key) in [
        ("smoothed-state-count radius=0,2", "radius"),
        ("smoothed-state-count radius=4", "radius"),
        ("smoothed-state-count sigma=1", "sigma"),
        ("smoothed-state-count windows=10", "windows"),
    ] {
        let o = t.join("sw-bad");
        let err = exit2(&run(
            &[
                "recharacterise",
                s(&run_dir),
                "--sweep",
                spec,
                "--out",
                s(&o),
            ],
            None,
        ));
        assert!(err.contains(&format!("key `{key}`")), "{spec}: {err}");
        assert!(!o.exists(), "{spec} wrote {}", o.display());
    }
    // Treatments: a bad radius, a key of another measure, an unknown key; the `[sweep]`
    // table likewise.
    for (from, to, key) in [
        ("radius = 1\n", "radius = 4\n", "radius"),
        ("radius = 1\n", "radius = 0\n", "radius"),
        ("radius = 1\n", "windows = 10\n", "treatments.SSC1.windows"),
        ("radius = 1\n", "sigma = 1\n", "sigma"),
        (
            "[treatments.SC]\nmeasure = \"state-count\"\n",
            "[treatments.SC]\nmeasure = \"state-count\"\nradius = 2\n",
            "treatments.SC.radius",
        ),
        (
            "radius = 1\n",
            "radius = 1\n[sweep]\nsmoothed-state-count = { radius = [2, 5] }\n",
            "sweep.smoothed-state-count.radius",
        ),
        (
            "radius = 1\n",
            "radius = 1\n[sweep]\nsmoothed-state-count = { sigma = [2] }\n",
            "sigma",
        ),
    ] {
        let text = pipeline().replace(from, to);
        assert_ne!(text, pipeline(), "{from:?} not in the pipeline");
        let bad = t.join("bad.toml");
        std::fs::write(&bad, &text).unwrap();
        let o = t.join("e-bad");
        let err = exit2(&run(&["run", s(&bad), "--out", s(&o)], None));
        assert!(err.contains(key), "{to:?}: {err}");
        assert!(!o.exists(), "{to:?} wrote {}", o.display());
    }
}

#[test]
fn a_killed_smoothed_run_resumes_to_the_bytes_of_an_uninterrupted_run() {
    let t = Tmp::new("smoothed-resume");
    let p = t.join("p.toml");
    std::fs::write(
        &p,
        pipeline()
            .replace("generations = 2", "generations = 8")
            .replace("population = 6", "population = 10"),
    )
    .unwrap();
    let args = |out: &Path, resume: bool| {
        let mut a = vec![
            "evolve",
            "--pipeline",
            s(&p),
            "--task",
            "aggregation",
            "--treatment",
            "SSC",
            "--run",
            "0",
            "--out",
            s(out),
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        if resume {
            a.push("--resume".into());
        }
        a
    };
    let reference = t.join("reference");
    run_ok(&args(&reference, false), None);
    let killed = t.join("killed");
    let mut child = command(&args(&killed, false), None)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while !killed.join("gen-0002").exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before gen-0002 appeared"
        );
        assert!(start.elapsed().as_secs() < 300, "timed out");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    child.kill().unwrap();
    assert!(
        !child.wait().unwrap().success(),
        "the run was not interrupted"
    );
    assert!(
        !killed.join("gen-0007").exists(),
        "the run was not interrupted"
    );
    run_ok(&args(&killed, true), None);
    let mut a = tree_bytes(&reference);
    let mut b = tree_bytes(&killed);
    a.remove(".lock");
    b.remove(".lock");
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "entries differ"
    );
    for (k, v) in &a {
        assert!(b[k] == *v, "{k}: resumed vs uninterrupted");
    }
}
