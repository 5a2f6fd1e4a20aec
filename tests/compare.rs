//! `swarmtrace compare` (issue 17 item 2) on distance matrices made by the real commands
//! (`evolve` on a tiny pipeline, `characterise`, `distances`), checked against an
//! independent Python computation (`tests/python/compare_check.py`, plain Python and
//! pyarrow): Spearman, the Mantel statistic, the kNN agreement and the novelty rank
//! correlation to 1e-9, for square matrices and for population × (population + archive)
//! ones; the Mantel p-value against its own count, reproducible with its seed and whatever
//! the thread count; and the errors (other individuals, not Parquet, truncated, not a
//! distances file) exit 2 naming the file.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

mod common;
use common::{Tmp, exit2, python, root, run, run_ok, text};

const PIPELINE: &str = r#"name = "tiny-compare"
seed = 1
runs = 1
traces = "every:1"
[tasks.aggregation]
generations = 2
[evaluation]
sims = 1
steps = 60
post_sims = 1
[neat]
population = 12
[novelty]
k = 3
[treatments.SC]
measure = "state-count"
"#;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The matrices: square ones of generation 0 (`d-sc2`, `d-sc3`, `d-as5`), 12 × 24 ones of
/// generation 0 against generation 1 as an archive (`a-as5`, `a-as1`), and the square
/// `d-g1` of generation 1 (other individuals).
fn setup(dir: &Tmp) -> PathBuf {
    let p = dir.join("p.toml");
    std::fs::write(&p, PIPELINE).unwrap();
    let runp = dir.join("run");
    run_ok(
        &[
            "-q",
            "evolve",
            "--pipeline",
            s(&p),
            "--task",
            "aggregation",
            "--treatment",
            "SC",
            "--run",
            "0",
            "--out",
            s(&runp),
        ],
        None,
    );
    let t0 = runp.join("gen-0000/traces.parquet");
    let t1 = runp.join("gen-0001/traces.parquet");
    let chars = |t: &Path, name: &str, measure: &[&str]| {
        let out = dir.join(&format!("{name}.parquet"));
        let mut a = vec!["-q", "characterise", "--traces", s(t)];
        a.extend(measure);
        a.extend(["--out", s(&out)]);
        run_ok(&a, None);
        out
    };
    let sc2 = chars(&t0, "sc2", &["--measure", "state-count", "--k", "2"]);
    let sc3 = chars(&t0, "sc3", &["--measure", "state-count", "--k", "3"]);
    let as5 = chars(
        &t0,
        "as5",
        &["--measure", "average-state", "--windows", "5"],
    );
    let as1 = chars(
        &t0,
        "as1",
        &["--measure", "average-state", "--windows", "1"],
    );
    let as5g1 = chars(
        &t1,
        "as5-g1",
        &["--measure", "average-state", "--windows", "5"],
    );
    let as1g1 = chars(
        &t1,
        "as1-g1",
        &["--measure", "average-state", "--windows", "1"],
    );
    let dist = |c: &Path, against: Option<&Path>, name: &str| {
        let out = dir.join(&format!("{name}.parquet"));
        let mut a = vec!["-q", "distances", "--chars", s(c)];
        if let Some(b) = against {
            a.extend(["--against", s(b)]);
        }
        a.extend(["--out", s(&out)]);
        run_ok(&a, None);
    };
    dist(&sc2, None, "d-sc2");
    dist(&sc3, None, "d-sc3");
    dist(&as5, None, "d-as5");
    dist(&as5, Some(&as5g1), "a-as5");
    dist(&as1, Some(&as1g1), "a-as1");
    dist(&as5g1, None, "d-g1");
    dir.0.clone()
}

fn py() -> PathBuf {
    python(&["pyarrow"])
}

fn script() -> PathBuf {
    root().join("tests/python/compare_check.py")
}

fn compare_json(args: &[&str], threads: Option<&str>) -> (Vec<Value>, Vec<u8>) {
    let mut a = vec!["compare", "--json"];
    a.extend(args);
    let o = run_ok(&a, threads);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    (v.as_array().unwrap().clone(), o.stdout)
}

fn python_check(k: u32, files: &[&str]) -> Vec<Value> {
    let o = Command::new(py())
        .arg(script())
        .arg("check")
        .arg(k.to_string())
        .args(files)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    serde_json::from_slice::<Value>(&o.stdout)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

fn close(rust: &Value, py: &Value, what: &str) {
    let (r, p) = (rust.as_f64(), py.as_f64());
    match (r, p) {
        (Some(r), Some(p)) => assert!((r - p).abs() <= 1e-9, "{what}: swarmtrace {r}, Python {p}"),
        _ => assert!(rust.is_null() && py.is_null(), "{what}: {rust} vs {py}"),
    }
}

fn check_against_python(files: &[&str], k: u32) {
    let (ours, _) = compare_json(&[&["--k", &k.to_string()][..], files].concat(), Some("2"));
    let theirs = python_check(k, files);
    assert_eq!(ours.len(), files.len() * (files.len() - 1) / 2);
    assert_eq!(ours.len(), theirs.len());
    for (o, t) in ours.iter().zip(&theirs) {
        assert_eq!(o["a"], t["a"]);
        assert_eq!(o["b"], t["b"]);
        let pair = format!("{} vs {} (k = {k})", o["a"], o["b"]);
        for f in ["spearman", "mantel_r", "knn_agreement", "novelty_spearman"] {
            close(&o[f], &t[f], &format!("{pair}: {f}"));
        }
        // The p-value is its own count's.
        let (c, p, n) = (
            o["mantel_count"].as_u64().unwrap() as f64,
            o["mantel_p"].as_f64().unwrap(),
            o["permutations"].as_u64().unwrap() as f64,
        );
        assert!(p > 0.0 && p <= 1.0, "{pair}: p {p}");
        assert_eq!(p, (1.0 + c) / (1.0 + n), "{pair}");
        assert!(o["spearman"].as_f64().unwrap().abs() <= 1.0);
    }
}

#[test]
fn figures_match_an_independent_python_computation() {
    let dir = Tmp::new("compare-python");
    let d = setup(&dir);
    let f = |n: &str| d.join(format!("{n}.parquet")).to_str().unwrap().to_string();
    let square = [f("d-sc2"), f("d-sc3"), f("d-as5")];
    let square: Vec<&str> = square.iter().map(String::as_str).collect();
    for k in [1, 3, 15] {
        check_against_python(&square, k);
    }
    // Population × (population + archive).
    let arch = [f("a-as5"), f("a-as1")];
    let arch: Vec<&str> = arch.iter().map(String::as_str).collect();
    for k in [2, 15] {
        check_against_python(&arch, k);
    }
    let (o, _) = compare_json(&arch, None);
    assert_eq!(
        (o[0]["rows"].as_u64(), o[0]["cols"].as_u64()),
        (Some(12), Some(24))
    );
    assert_eq!(o[0]["cells"].as_u64(), Some(12 * 23));
}

#[test]
fn the_mantel_test_is_seeded_and_the_outputs_do_not_depend_on_threads() {
    let dir = Tmp::new("compare-seed");
    let d = setup(&dir);
    let as5 = d.join("d-as5.parquet");
    // A matrix of the same individuals that hardly correlates: d-as5's cells shuffled
    // (written by pyarrow, so also a file of another writer).
    let sh = d.join("shuffled.parquet");
    let o = Command::new(py())
        .arg(script())
        .args(["shuffle", s(&as5), s(&sh), "7"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    check_against_python(&[s(&as5), s(&sh)], 3);
    let base = [s(&as5), s(&sh), "--permutations", "99"];
    let count = |seed: &str| {
        let (o, bytes) = compare_json(&[&base[..], &["--seed", seed]].concat(), Some("1"));
        (o[0]["mantel_count"].as_u64().unwrap(), bytes)
    };
    let (c1, b1) = count("1");
    let (c1_again, b1_again) = count("1");
    assert_eq!((c1, &b1), (c1_again, &b1_again), "same seed, same output");
    // A weak correlation: some permutations reach it, and how many depends on the seed.
    let counts: Vec<u64> = ["2", "3", "4"].iter().map(|s| count(s).0).collect();
    assert!(c1 > 0 && c1 < 99, "count {c1}");
    assert!(counts.iter().any(|&c| c != c1), "{c1} {counts:?}");
    // The default 999 permutations, on 1 and 4 threads and with -j: the same bytes, CSV
    // included.
    let all = [
        d.join("d-sc2.parquet"),
        d.join("d-sc3.parquet"),
        as5.clone(),
        sh.clone(),
    ];
    let mut outs = Vec::new();
    for (i, threads) in [Some("1"), Some("4"), None].into_iter().enumerate() {
        let csv = d.join(format!("c{i}.csv"));
        let mut a: Vec<&str> = vec!["compare"];
        if threads.is_none() {
            a.extend(["-j", "3"]);
        }
        a.extend(all.iter().map(|p| s(p)));
        a.extend(["--csv", s(&csv)]);
        let table = run_ok(&a, threads).stdout;
        a.push("--json");
        let json = run_ok(&a, threads).stdout;
        outs.push((table, json, std::fs::read(&csv).unwrap()));
    }
    assert!(
        outs.windows(2).all(|w| w[0] == w[1]),
        "output depends on threads"
    );
    // The table: a header and 6 pairs; the CSV: the JSON's numbers.
    let table = text(&outs[0].0);
    assert_eq!(table.lines().count(), 7, "{table}");
    assert!(table.lines().next().unwrap().contains("Mantel p"));
    let json: Vec<Value> = serde_json::from_slice(&outs[0].1).unwrap();
    let csv = text(&outs[0].2);
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for (line, o) in lines.zip(&json) {
        for (h, v) in header.iter().zip(line.split(',')) {
            match &o[*h] {
                Value::String(x) => assert_eq!(x, v),
                Value::Null => assert_eq!(v, ""),
                n => assert_eq!(n.as_f64().unwrap(), v.parse::<f64>().unwrap(), "{h}"),
            }
        }
    }
    // -q: no table; --json still prints.
    let o = run_ok(&["-q", "compare", s(&as5), s(&sh)], None);
    assert!(o.stdout.is_empty() && o.stderr.is_empty());
}

#[test]
fn matrices_of_other_individuals_and_unreadable_files_exit_2_naming_the_file() {
    let dir = Tmp::new("compare-errors");
    let d = setup(&dir);
    let sc2 = d.join("d-sc2.parquet");
    let g1 = d.join("d-g1.parquet");
    // Same shape, other individuals (generation 1).
    let e = exit2(&run(&["compare", s(&sc2), s(&g1)], None));
    assert!(
        e.contains("d-g1.parquet") && e.contains("same individuals"),
        "{e}"
    );
    // Other shape.
    let e = exit2(&run(
        &["compare", s(&sc2), s(&d.join("a-as5.parquet"))],
        None,
    ));
    assert!(e.contains("12 × 24") && e.contains("a-as5.parquet"), "{e}");
    // Not Parquet.
    let junk = d.join("junk.parquet");
    std::fs::write(&junk, b"not a parquet file at all").unwrap();
    let e = exit2(&run(&["compare", s(&sc2), s(&junk)], None));
    assert!(e.contains("junk.parquet") && e.contains("Parquet"), "{e}");
    // Truncated.
    let bytes = std::fs::read(&sc2).unwrap();
    let cut = d.join("cut.parquet");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = exit2(&run(&["compare", s(&cut), s(&sc2)], None));
    assert!(e.contains("cut.parquet"), "{e}");
    // A Parquet file of another kind (a characterisation file).
    let e = exit2(&run(&["compare", s(&sc2), s(&d.join("sc2.parquet"))], None));
    assert!(
        e.contains("sc2.parquet") && e.contains("not a distances file"),
        "{e}"
    );
    // Missing file.
    let e = exit2(&run(
        &["compare", s(&sc2), s(&d.join("nope.parquet"))],
        None,
    ));
    assert!(e.contains("nope.parquet"), "{e}");
    // One file only: a usage error.
    exit2(&run(&["compare", s(&sc2)], None));
    // The CSV may not overwrite an input.
    let e = exit2(&run(
        &[
            "compare",
            s(&sc2),
            s(&d.join("d-sc3.parquet")),
            "--csv",
            s(&sc2),
        ],
        None,
    ));
    assert!(e.contains("d-sc2.parquet"), "{e}");
    // A NaN in a matrix (rewritten by pyarrow).
    let nan = d.join("nan.parquet");
    let code = format!(
        "import pyarrow as pa, pyarrow.parquet as pq\n\
         f = pq.ParquetFile({src:?}); t = f.read()\n\
         d = t.column('distance').to_pylist(); d[5] = float('nan')\n\
         t = t.set_column(2, 'distance', pa.array(d, pa.float64()))\n\
         kv = {{b'swarmtrace.distances': f.metadata.metadata[b'swarmtrace.distances']}}\n\
         pq.write_table(t.replace_schema_metadata(kv), {dst:?})\n",
        src = s(&sc2),
        dst = s(&nan)
    );
    let o = Command::new(py()).args(["-c", &code]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let e = exit2(&run(&["compare", s(&sc2), s(&nan)], None));
    assert!(e.contains("nan.parquet") && e.contains("NaN"), "{e}");
}
