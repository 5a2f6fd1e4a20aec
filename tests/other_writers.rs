//! Parquet from other writers (issue 14 item 6): traces and characterisation files
//! rewritten by pyarrow, DuckDB and Polars at their default settings (snappy or zstd, list
//! items named `element`, their own page and row-group layouts), and by pyarrow with lz4
//! and gzip (`tests/python/other_writers.py`), read back through the parquet crate
//! ([`TraceReader`], [`read_characterisations`]) and through the project's own page reader
//! (the `characterise` stage's [`TraceInput`]) to the same values as the originals. The
//! interpreter is `$SWARMTRACE_PYTHON`, else the `.venv` that `bash .ci/run` creates;
//! without pyarrow, duckdb and polars the test fails and says so.

use std::path::Path;
use std::process::Command;

use swarmtrace::characterise::batch::TraceInput;
use swarmtrace::characterise::io::read_characterisations;
use swarmtrace::characterise::{AverageStateParams, Characterisation, Measure, StateCountParams};
use swarmtrace::trace::{TraceBatch, TraceReader};

mod common;
use common::python;

const WRITERS: [&str; 5] = ["pyarrow", "duckdb", "polars", "pyarrow-lz4", "pyarrow-gzip"];

fn run_ok(cmd: &mut Command) -> String {
    let o = cmd.output().expect("the command runs");
    assert!(
        o.status.success(),
        "{cmd:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn swarmtrace(args: &[&str]) {
    run_ok(Command::new(env!("CARGO_BIN_EXE_swarmtrace")).args(args));
}

/// Every row of a trace, through the parquet crate's Arrow reader.
fn all_rows(path: &Path) -> (serde_json::Value, TraceBatch) {
    let r = TraceReader::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut all = TraceBatch::with_capacity(r.task(), 0);
    for g in 0..r.num_row_groups() {
        let b = r.read_row_group(g).unwrap();
        all.individual.extend(b.individual);
        all.sim.extend(b.sim);
        all.step.extend(b.step);
        all.robot.extend(b.robot);
        all.x.extend(b.x);
        all.y.extend(b.y);
        all.heading.extend(b.heading);
        all.energy.extend(b.energy);
        all.alive.extend(b.alive);
        for (d, s) in all.sensors.iter_mut().zip(b.sensors) {
            d.extend(s);
        }
        for (d, s) in all.effectors.iter_mut().zip(b.effectors) {
            d.extend(s);
        }
    }
    (r.metadata().clone(), all)
}

/// The characterisations of a trace, through the `characterise` stage's reader.
fn characterise(path: &Path, m: &Measure) -> Vec<(u32, Characterisation)> {
    let input = TraceInput::open(path, m).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    input
        .for_each(m, |i, c| {
            out.push((i, c));
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    out
}

#[test]
fn pyarrow_duckdb_and_polars_files_read_like_the_originals() {
    let py = python(&["pyarrow", "duckdb", "polars"]);
    // Removed on drop, also when an assertion fails.
    let tmp = common::Tmp::new("writers");
    let dir = tmp.0.clone();
    std::fs::create_dir_all(&dir).unwrap();
    let p = |n: &str| dir.join(n).to_str().unwrap().to_string();
    for (task, name, seed) in [("aggregation", "agg", "1"), ("resource-sharing", "rs", "2")] {
        swarmtrace(&[
            "simulate",
            "--task",
            task,
            "--genome",
            &format!("random:{seed}"),
            "--sims",
            "3",
            "--steps",
            "40",
            "--seed",
            "7",
            "--out",
            &p(&format!("{name}.parquet")),
        ]);
    }
    let agg = p("agg.parquet");
    swarmtrace(&[
        "characterise",
        "--traces",
        &agg,
        "--measure",
        "state-count",
        "--k",
        "3",
        "--filter",
        "0.01",
        "--out",
        &p("sc.parquet"),
    ]);
    swarmtrace(&[
        "characterise",
        "--traces",
        &agg,
        "--measure",
        "average-state",
        "--windows",
        "4",
        "--out",
        &p("as.parquet"),
    ]);
    swarmtrace(&[
        "characterise",
        "--traces",
        &p("rs.parquet"),
        "--measure",
        "domain",
        "--out",
        &p("dd.parquet"),
    ]);
    let names = ["agg", "rs", "sc", "as", "dd"];
    let listing = run_ok(
        Command::new(&py)
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/other_writers.py"))
            .arg(&dir)
            .args(names.map(|n| format!("{n}={}", p(&format!("{n}.parquet"))))),
    );
    // The files are what the writers' defaults make: snappy for pyarrow and DuckDB, zstd
    // (the project's own page reader) for Polars.
    for (writer, codec) in [
        ("pyarrow", "SNAPPY"),
        ("duckdb", "SNAPPY"),
        ("polars", "ZSTD"),
        ("pyarrow-lz4", "LZ4"),
        ("pyarrow-gzip", "GZIP"),
    ] {
        let line = listing
            .lines()
            .find(|l| l.contains(&format!("/{writer}-agg.parquet:")))
            .unwrap_or_else(|| panic!("no {writer} trace in:\n{listing}"));
        assert!(line.ends_with(codec), "{line}");
    }

    let measures = [
        Measure::StateCount(StateCountParams {
            k: 3,
            filter: 0.01,
            ..StateCountParams::default()
        }),
        Measure::AverageState(AverageStateParams { windows: 4 }),
        Measure::Domain,
    ];
    for trace in ["agg", "rs"] {
        let original = dir.join(format!("{trace}.parquet"));
        let want = all_rows(&original);
        let want_chars: Vec<_> = measures
            .iter()
            .map(|m| characterise(&original, m))
            .collect();
        for w in WRITERS {
            let f = dir.join(format!("{w}-{trace}.parquet"));
            assert_eq!(
                all_rows(&f),
                want,
                "{w} {trace}: rows through the parquet crate"
            );
            for (m, want) in measures.iter().zip(&want_chars) {
                assert_eq!(
                    &characterise(&f, m),
                    want,
                    "{w} {trace}: {} through the characterise reader",
                    m.name()
                );
            }
        }
    }
    for chars in ["sc", "as", "dd"] {
        let original = read_characterisations(&dir.join(format!("{chars}.parquet"))).unwrap();
        let want = swarmtrace::distance::batch::compute(&original, None).unwrap();
        for w in WRITERS {
            let f = dir.join(format!("{w}-{chars}.parquet"));
            let got = read_characterisations(&f).unwrap_or_else(|e| panic!("{w} {chars}: {e}"));
            assert_eq!(got.meta, original.meta, "{w} {chars}");
            assert_eq!(got.chars, original.chars, "{w} {chars}");
            assert_eq!(
                swarmtrace::distance::batch::compute(&got, None).unwrap(),
                want,
                "{w} {chars}: distances"
            );
        }
    }
}
