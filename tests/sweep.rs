//! `recharacterise --sweep` (issue 17, item 1): every setting of a sweep over a run's kept
//! traces equals a separate `recharacterise` with that setting alone, byte for byte; a
//! rerun skips everything; a new value computes only the new settings; the thread count
//! does not change a byte; a pipeline's `[sweep]` table means the same as the flags; bad
//! specs exit 2 naming the key and write nothing.

mod common;

use common::*;
use std::path::Path;

const SWEEP_TABLE: &str = r#"
[sweep]
state-count = { k = [2, 3], filter = [0.005, 0.01] }
average-state = { windows = [1, 5] }
domain = {}
"#;

fn pipeline(extra: &str) -> String {
    TINY_PIPELINE
        .replace("generations = 1", "generations = 2")
        .replace("sims = 1", "sims = 2")
        .replace("population = 4", "population = 6")
        + extra
}

/// Runs the tiny pipeline (with `extra` appended) into `t/e`; returns the run directory.
fn make_run(t: &Tmp, extra: &str) -> std::path::PathBuf {
    let p = t.join("p.toml");
    std::fs::write(&p, pipeline(extra)).unwrap();
    let e = t.join("e");
    run_ok(
        &["run", p.to_str().unwrap(), "--out", e.to_str().unwrap()],
        None,
    );
    e.join("aggregation/SC/run-0")
}

const SPECS: [&str; 3] = [
    "state-count k=2,3 filter=0.005,0.01",
    "average-state windows=1,5",
    "domain",
];

fn sweep(run: &Path, out: &Path, specs: &[&str], j: &str) -> Vec<serde_json::Value> {
    let mut args: Vec<String> = vec![
        "-j".into(),
        j.into(),
        "recharacterise".into(),
        run.to_str().unwrap().into(),
    ];
    for s in specs {
        args.push("--sweep".into());
        args.push(s.to_string());
    }
    args.extend(["--out".into(), out.to_str().unwrap().into()]);
    run_ok(&args, None);
    last_records(out)
}

/// The stage records of the last invocation (the log's lines after the previous ones).
fn last_records(out: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("stage-log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn every_setting_equals_its_own_recharacterise_and_reruns_skip() {
    let t = Tmp::new("sweep");
    let run = make_run(&t, "");
    let out = t.join("sw");
    let recs = sweep(&run, &out, &SPECS, "2");
    // 4 + 2 + 1 settings × 2 kept generations × 2 stages.
    assert_eq!(recs.len(), 28);
    assert!(recs.iter().all(|r| r["action"] == "ran"));
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("sweep.json")).unwrap()).unwrap();
    let settings = index["settings"].as_array().unwrap();
    assert_eq!(settings.len(), 7);
    let single = |name: &str, flags: &[&str]| {
        let o = t.join(&format!("single-{name}"));
        let mut args = vec!["-j", "1", "recharacterise", run.to_str().unwrap()];
        args.extend(flags);
        args.extend(["--out", o.to_str().unwrap()]);
        run_ok(&args, None);
        o
    };
    let cases: [(&str, &[&str]); 7] = [
        (
            "average-state-windows1",
            &["--measure", "average-state", "--windows", "1"],
        ),
        (
            "average-state-windows5",
            &["--measure", "average-state", "--windows", "5"],
        ),
        ("domain", &["--measure", "domain"]),
        (
            "state-count-k2-filter0.005",
            &["--measure", "state-count", "--k", "2", "--filter", "0.005"],
        ),
        (
            "state-count-k2-filter0.01",
            &["--measure", "state-count", "--k", "2", "--filter", "0.01"],
        ),
        (
            "state-count-k3-filter0.005",
            &["--measure", "state-count", "--k", "3", "--filter", "0.005"],
        ),
        (
            "state-count-k3-filter0.01",
            &["--measure", "state-count", "--k", "3", "--filter", "0.01"],
        ),
    ];
    let names: Vec<&str> = settings
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    let mut expected: Vec<&str> = cases.iter().map(|c| c.0).collect();
    expected.sort();
    assert_eq!(names, expected);
    for (name, flags) in cases {
        let o = single(name, flags);
        for g in ["gen-0000", "gen-0001"] {
            for f in ["characterisations.parquet", "distances.parquet"] {
                let a = std::fs::read(out.join(format!("sweep/{name}/{g}/{f}"))).unwrap();
                let b = std::fs::read(o.join(format!("{g}/{f}"))).unwrap();
                assert!(a == b, "{name} {g} {f}: the sweep's bytes differ");
            }
        }
    }
    // The run's own parameters (K = 3, T = 0.01): the sweep's characterisations are the run's.
    assert_eq!(
        std::fs::read(
            out.join("sweep/state-count-k3-filter0.01/gen-0001/characterisations.parquet")
        )
        .unwrap(),
        std::fs::read(
            t.join("single-state-count-k3-filter0.01/gen-0001/characterisations.parquet")
        )
        .unwrap()
    );
    // A rerun skips everything.
    let before = tree_bytes(&out);
    let recs = sweep(&run, &out, &SPECS, "2");
    let second = &recs[28..];
    assert_eq!(second.len(), 28);
    assert!(
        second.iter().all(|r| r["action"] == "skipped"),
        "{second:?}"
    );
    let after = tree_bytes(&out);
    for (k, v) in &before {
        if k != "stage-log.jsonl" {
            assert!(after[k] == *v, "{k} changed on a rerun");
        }
    }
    // One more filter value: only its two settings (K = 2, 3) are computed.
    let recs = sweep(
        &run,
        &out,
        &[
            "state-count k=2,3 filter=0.005,0.01,0.02",
            SPECS[1],
            SPECS[2],
        ],
        "2",
    );
    let third = &recs[56..];
    assert_eq!(third.len(), 36);
    let ran: Vec<&str> = third
        .iter()
        .filter(|r| r["action"] == "ran")
        .map(|r| r["output"].as_str().unwrap())
        .collect();
    assert_eq!(ran.len(), 8, "{ran:?}");
    assert!(ran.iter().all(|o| o.contains("-filter0.02/")), "{ran:?}");
}

#[test]
fn a_hamming_sweep_setting_equals_its_own_recharacterise() {
    let t = Tmp::new("sweep-hamming");
    let run = make_run(&t, "");
    let out = t.join("sw");
    let recs = sweep(&run, &out, &["hamming threshold=0.25,0.5 stride=1,10"], "2");
    // 4 settings × 2 kept generations × 2 stages.
    assert_eq!(recs.len(), 16);
    for (name, threshold, stride) in [
        ("hamming-threshold0.25-stride1", "0.25", "1"),
        ("hamming-threshold0.5-stride10", "0.5", "10"),
    ] {
        let o = t.join(&format!("single-{name}"));
        run_ok(
            &[
                "-j",
                "1",
                "recharacterise",
                run.to_str().unwrap(),
                "--measure",
                "hamming",
                "--threshold",
                threshold,
                "--stride",
                stride,
                "--out",
                o.to_str().unwrap(),
            ],
            None,
        );
        for g in ["gen-0000", "gen-0001"] {
            for f in ["characterisations.parquet", "distances.parquet"] {
                let a = std::fs::read(out.join(format!("sweep/{name}/{g}/{f}"))).unwrap();
                let b = std::fs::read(o.join(format!("{g}/{f}"))).unwrap();
                assert!(a == b, "{name} {g} {f}: the sweep's bytes differ");
            }
        }
    }
    // The [sweep] table means the same, byte for byte.
    let p = t.join("table.toml");
    std::fs::write(
        &p,
        pipeline("[sweep]\nhamming = { threshold = [0.25, 0.5], stride = [1, 10] }\n"),
    )
    .unwrap();
    let tab = t.join("tab");
    run_ok(
        &[
            "recharacterise",
            run.to_str().unwrap(),
            "--pipeline",
            p.to_str().unwrap(),
            "--out",
            tab.to_str().unwrap(),
        ],
        None,
    );
    for name in [
        "hamming-threshold0.25-stride10",
        "hamming-threshold0.5-stride1",
    ] {
        let f = format!("sweep/{name}/gen-0001/distances.parquet");
        assert!(
            std::fs::read(out.join(&f)).unwrap() == std::fs::read(tab.join(&f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn the_thread_count_and_the_pipeline_table_change_no_byte() {
    let t = Tmp::new("sweep-j");
    let run = make_run(&t, SWEEP_TABLE);
    let (a, b) = (t.join("j1"), t.join("j2"));
    sweep(&run, &a, &SPECS, "1");
    sweep(&run, &b, &SPECS, "2");
    assert_eq!(tree_bytes(&a), tree_bytes(&b));
    // `--pipeline FILE` and, without flags, the run's experiment pipeline.toml.
    let c = t.join("table");
    run_ok(
        &[
            "recharacterise",
            run.to_str().unwrap(),
            "--pipeline",
            t.join("p.toml").to_str().unwrap(),
            "--out",
            c.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(tree_bytes(&a), tree_bytes(&c));
    let d = t.join("run-pipeline");
    run_ok(
        &[
            "recharacterise",
            run.to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(tree_bytes(&a), tree_bytes(&d));
}

#[test]
fn bad_sweeps_exit_2_naming_the_key_and_write_nothing() {
    let t = Tmp::new("sweep-bad");
    let run = make_run(&t, "");
    let out = t.join("bad");
    for (spec, key) in [
        ("state-count kk=2", "`kk`"),
        ("state-count k=1", "`k`"),
        ("state-count k=", "`k`"),
        ("state-count k=2,,3", "`k`"),
        ("state-count filter=1.5", "`filter`"),
        ("state-count filter=x", "`filter`"),
        ("state-count filter-stage=both", "`filter-stage`"),
        ("average-state windows=0", "`windows`"),
        ("average-state windows=7", "windows = 7"),
        ("average-state k=3", "`k`"),
        ("hamming k=3", "`k`"),
        ("hamming threshold=1.5", "`threshold`"),
        ("hamming stride=0", "`stride`"),
        ("novelty k=3", "`novelty`"),
        ("fitness", "`fitness`"),
    ] {
        let o = common::run(
            &[
                "recharacterise",
                run.to_str().unwrap(),
                "--sweep",
                spec,
                "--out",
                out.to_str().unwrap(),
            ],
            None,
        );
        let e = exit2(&o);
        assert!(e.contains(key), "{spec}: {e}");
        assert!(!out.exists(), "{spec}: wrote {}", out.display());
    }
    for (table, key) in [
        ("[sweep]\nstate-count = { kk = [2] }\n", "kk"),
        ("[sweep]\nstate-count = { k = [] }\n", "sweep.state-count.k"),
        (
            "[sweep]\naverage-state = { windows = [0] }\n",
            "sweep.average-state.windows",
        ),
        ("[sweep]\nnovelty = {}\n", "novelty"),
        (
            "[sweep]\nhamming = { stride = [0] }\n",
            "sweep.hamming.stride",
        ),
        (
            "[sweep]\nhamming = { threshold = [1.5] }\n",
            "sweep.hamming.threshold",
        ),
        ("[sweep]\nhamming = { bits = [1] }\n", "bits"),
    ] {
        let p = t.join("bad.toml");
        std::fs::write(&p, pipeline(table)).unwrap();
        let o = common::run(
            &[
                "recharacterise",
                run.to_str().unwrap(),
                "--pipeline",
                p.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            None,
        );
        let e = exit2(&o);
        assert!(e.contains(key), "{table}: {e}");
        assert!(!out.exists());
    }
}
