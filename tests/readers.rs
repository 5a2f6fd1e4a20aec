//! Independent readers (issue 7 item 3): pyarrow, DuckDB and the Python `mcap` reader read
//! every artefact kind swarmtrace writes and get the values the tool reports
//! (`tests/python/readers.py`). The interpreter is `$SWARMTRACE_PYTHON`, else the `.venv`
//! that `bash .ci/run` creates; without it the test fails and says so.

use std::path::Path;
use std::process::Command;

mod common;
use common::{python, run_ok};

#[test]
fn pyarrow_duckdb_and_mcap_read_every_artefact() {
    let py = python(&["pyarrow", "duckdb", "mcap"]);
    let dir = std::env::temp_dir().join(format!("swarmtrace-readers-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let p = |n: &str| dir.join(n).to_str().unwrap().to_string();
    let (trace, chars, dist, exp, mcap) = (
        p("agg.parquet"),
        p("sc.parquet"),
        p("sc-dist.parquet"),
        p("smoke"),
        p("agg.mcap"),
    );
    let o = run_ok(
        &[
            "simulate",
            "--task",
            "aggregation",
            "--genome",
            "random:1",
            "--sims",
            "3",
            "--seed",
            "7",
            "--steps",
            "150",
            "--out",
            &trace,
        ],
        None,
    );
    let printed: Vec<f64> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| {
            l.strip_prefix("sim ")?
                .split("fitness ")
                .nth(1)?
                .parse()
                .ok()
        })
        .collect();
    assert_eq!(printed.len(), 3);
    run_ok(
        &[
            "characterise",
            "--traces",
            &trace,
            "--measure",
            "state-count",
            "--k",
            "3",
            "--filter",
            "0",
            "--out",
            &chars,
        ],
        None,
    );
    run_ok(&["distances", "--chars", &chars, "--out", &dist], None);
    run_ok(
        &[
            "run",
            "pipelines/smoke.toml",
            "--out",
            &exp,
            "--only",
            "treatment=SC,run=0,task=aggregation",
        ],
        None,
    );
    run_ok(
        &[
            "export",
            "mcap",
            &trace,
            "--individual",
            "0",
            "--sim",
            "1",
            "--out",
            &mcap,
        ],
        None,
    );
    let manifest = serde_json::json!({
        "trace": trace, "printed_fitness": printed, "chars": chars, "distances": dist,
        "gen_dir": format!("{exp}/aggregation/SC/run-0/gen-0000"),
        "mcap": mcap, "robots": 7, "steps": 150,
    });
    let mpath = dir.join("manifest.json");
    std::fs::write(&mpath, manifest.to_string()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/readers.py");
    let o = Command::new(&py).arg(&script).arg(&mpath).output().unwrap();
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    let _ = std::fs::remove_dir_all(&dir);
    assert!(o.status.success(), "readers.py failed:\n{out}\n{err}");
    assert!(
        out.contains("mcap:") && out.contains("DuckDB fitness"),
        "{out}"
    );
}

#[test]
fn mcap_export_is_byte_deterministic() {
    let dir = std::env::temp_dir().join(format!("swarmtrace-mcap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let p = |n: &str| dir.join(n).to_str().unwrap().to_string();
    run_ok(
        &[
            "simulate",
            "--task",
            "resource-sharing",
            "--genome",
            "random:2",
            "--sims",
            "2",
            "--steps",
            "120",
            "--out",
            &p("rs.parquet"),
        ],
        None,
    );
    for out in ["a.mcap", "b.mcap"] {
        run_ok(
            &[
                "export",
                "mcap",
                &p("rs.parquet"),
                "--sim",
                "1",
                "--out",
                &p(out),
            ],
            None,
        );
    }
    let (a, b) = (
        std::fs::read(p("a.mcap")).unwrap(),
        std::fs::read(p("b.mcap")).unwrap(),
    );
    let _ = std::fs::remove_dir_all(&dir);
    assert!(a.len() > 1000);
    assert!(a == b, "two exports of the same simulation differ");
    // Refuses what the trace does not hold.
    let o = Command::new(env!("CARGO_BIN_EXE_swarmtrace"))
        .args([
            "export",
            "mcap",
            "/nonexistent.parquet",
            "--out",
            "/tmp/x.mcap",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
}
