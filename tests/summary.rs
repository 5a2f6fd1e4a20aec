//! Issue 10 items 1–2: `swarmtrace summarise`, end to end with the binary on
//! `pipelines/smoke.toml`: deterministic bytes, rows against the run directory read
//! independently, nulls by treatment, incomplete runs, bad input.

use std::collections::BTreeSet;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use arrow_array::{Array, Float64Array, RecordBatch, UInt32Array};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::file::reader::{FileReader, SerializedFileReader};

mod common;
use common::Tmp;

const BIN: &str = env!("CARGO_BIN_EXE_swarmtrace");

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn swarmtrace(args: &[&str], threads: &str) -> Output {
    Command::new(BIN)
        .args(args)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap()
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The stderr of a failed command, which must exit with status 2 and not panic.
fn exit2(o: &Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "expected exit 2: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    e
}

/// Runs one run of the smoke pipeline into experiment directory `exp`; returns its run
/// directory.
fn run_one(exp: &Path, task: &str, treatment: &str, threads: &str) -> PathBuf {
    let pipeline = root().join("pipelines/smoke.toml");
    let only = format!("task={task},treatment={treatment},run=0");
    ok(&swarmtrace(
        &[
            "run",
            pipeline.to_str().unwrap(),
            "--out",
            exp.to_str().unwrap(),
            "--only",
            &only,
        ],
        threads,
    ));
    exp.join(task).join(treatment).join("run-0")
}

fn summarise(run: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "summarise",
        run.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    swarmtrace(&args, "2")
}

fn batches(path: &Path) -> Vec<RecordBatch> {
    ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap())
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect()
}

fn f64col(b: &[RecordBatch], name: &str) -> Vec<Option<f64>> {
    b.iter()
        .flat_map(|rb| {
            let a = rb
                .column_by_name(name)
                .unwrap()
                .as_any()
                .downcast_ref::<Float64Array>()
                .unwrap()
                .clone();
            (0..a.len())
                .map(|i| a.is_valid(i).then(|| a.value(i)))
                .collect::<Vec<_>>()
        })
        .collect()
}

fn u32col(b: &[RecordBatch], name: &str) -> Vec<Option<u32>> {
    b.iter()
        .flat_map(|rb| {
            let a = rb
                .column_by_name(name)
                .unwrap()
                .as_any()
                .downcast_ref::<UInt32Array>()
                .unwrap()
                .clone();
            (0..a.len())
                .map(|i| a.is_valid(i).then(|| a.value(i)))
                .collect::<Vec<_>>()
        })
        .collect()
}

fn metadata(path: &Path) -> serde_json::Value {
    let r = SerializedFileReader::new(File::open(path).unwrap()).unwrap();
    let kv = r.metadata().file_metadata().key_value_metadata().unwrap();
    let e = kv.iter().find(|k| k.key == "swarmtrace.summary").unwrap();
    serde_json::from_str(e.value.as_ref().unwrap()).unwrap()
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Checks each summary row against the run's own files, read here without swarmtrace.
fn check_rows(run: &Path, summary: &Path, novelty: bool) {
    let s = batches(summary);
    let gens = u32col(&s, "generation");
    assert_eq!(gens.len(), 3);
    for (g, row) in gens.iter().enumerate() {
        assert_eq!(*row, Some(g as u32));
        let gd = run.join(format!("gen-{g:04}"));
        let post = batches(&gd.join("post-evaluation.parquet"));
        let pop = batches(&gd.join("population.parquet"));
        let fitness: Vec<f64> = f64col(&pop, "fitness").into_iter().flatten().collect();
        let best = fitness.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mean = fitness.iter().sum::<f64>() / fitness.len() as f64;
        let at = |c: &str| f64col(&s, c)[g];
        assert_eq!(at("best_fitness"), Some(best));
        assert!((at("mean_fitness").unwrap() - mean).abs() < 1e-12);
        assert_eq!(
            u32col(&s, "best_genome_id")[g],
            u32col(&post, "genome_id")[0]
        );
        assert_eq!(at("post_harmonic_mean"), f64col(&post, "harmonic_mean")[0]);
        assert_eq!(
            at("post_arithmetic_mean"),
            f64col(&post, "arithmetic_mean")[0]
        );
        let species: BTreeSet<u32> = u32col(&pop, "species").into_iter().flatten().collect();
        assert_eq!(u32col(&s, "species")[g], Some(species.len() as u32));
        let nov = f64col(&pop, "novelty");
        if novelty {
            let nov: Vec<f64> = nov.into_iter().map(Option::unwrap).collect();
            let min = nov.iter().copied().fold(f64::INFINITY, f64::min);
            let max = nov.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(at("novelty_min"), Some(min));
            assert_eq!(at("novelty_max"), Some(max));
            let m = nov.iter().sum::<f64>() / nov.len() as f64;
            assert!((at("novelty_mean").unwrap() - m).abs() < 1e-12);
            let archive = batches(&gd.join("archive.parquet"));
            let n: usize = archive.iter().map(|b| b.num_rows()).sum();
            assert_eq!(u32col(&s, "archive_size")[g], Some(n as u32));
        } else {
            assert!(nov.iter().all(Option::is_none));
            for c in ["novelty_min", "novelty_mean", "novelty_max"] {
                assert_eq!(at(c), None, "{c}");
            }
            assert_eq!(u32col(&s, "archive_size")[g], None);
        }
    }
}

#[test]
fn summaries_are_deterministic_and_match_the_run_directory() {
    let t = Tmp::new("det");
    // The same run twice, with different thread counts.
    let a = run_one(&t.0.join("a"), "aggregation", "SC", "1");
    let b = run_one(&t.0.join("b"), "aggregation", "SC", "2");
    let (sa, sb) = (t.0.join("sa/SC.parquet"), t.0.join("sb/SC.parquet"));
    ok(&summarise(&a, &sa, &[]));
    ok(&summarise(&b, &sb, &[]));
    assert_eq!(std::fs::read(&sa).unwrap(), std::fs::read(&sb).unwrap());
    // Summarising again rewrites the same bytes.
    let before = std::fs::read(&sa).unwrap();
    ok(&summarise(&a, &sa, &[]));
    assert_eq!(std::fs::read(&sa).unwrap(), before);
    assert_eq!(files_in(&t.0.join("sa")), vec!["SC.parquet"]);

    check_rows(&a, &sa, true);
    // The state-count statistics: present, coherent, and those of the report's reader.
    let s = batches(&sa);
    let states = f64col(&s, "sc_states");
    let shared_p = f64col(&s, "sc_shared_population");
    let shared_a = f64col(&s, "sc_shared_archive");
    assert_eq!(
        shared_a[0],
        Some(0.0),
        "the archive is empty at generation 0"
    );
    let exp = swarmtrace::report::load::load(&t.0.join("a")).unwrap();
    let rd = exp
        .runs
        .iter()
        .find(|r| r.rel == "aggregation/SC/run-0")
        .unwrap();
    assert_eq!(rd.state_counts.len(), 3);
    for (g, sc) in rd.state_counts.iter().enumerate() {
        assert_eq!(states[g], Some(sc.states));
        assert_eq!(shared_p[g], Some(sc.shared_population));
        assert_eq!(shared_a[g], Some(sc.shared_archive));
        assert!(sc.states >= sc.shared_population && sc.states >= sc.shared_archive);
    }

    // Provenance.
    let m = metadata(&sa);
    assert_eq!(m["task"], "aggregation");
    assert_eq!(m["treatment"], "SC");
    assert_eq!(m["run"], 0);
    assert_eq!(m["experiment"], "smoke");
    assert_eq!(m["complete"], true);
    assert_eq!(m["generations"], 3);
    let manifest = std::fs::read(a.join("manifest.json")).unwrap();
    assert_eq!(
        m["manifest_blake3"],
        blake3::hash(&manifest).to_hex().as_str()
    );
    let rj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("run.json")).unwrap()).unwrap();
    assert_eq!(m["pipeline_hash"], rj["spec"]["pipeline_hash"]);
    assert_eq!(m["run_spec_hash"], rj["spec_hash"]);
    assert_eq!(
        m["software"],
        format!("swarmtrace {}", env!("CARGO_PKG_VERSION"))
    );
    // The digest set is that of data/golden/*.b3 in name order.
    let golden = root().join("data/golden");
    let mut names: Vec<String> = files_in(&golden)
        .into_iter()
        .filter(|n| n.ends_with(".b3"))
        .collect();
    names.sort();
    let mut all = Vec::new();
    for n in &names {
        let bytes = std::fs::read(golden.join(n)).unwrap();
        assert_eq!(
            m["golden"]["files"][n.as_str()],
            blake3::hash(&bytes).to_hex().as_str(),
            "{n}"
        );
        all.extend_from_slice(&bytes);
    }
    assert_eq!(
        m["golden"]["files"].as_object().unwrap().len(),
        names.len(),
        "GOLDEN_FILES names every data/golden/*.b3"
    );
    assert_eq!(m["golden"]["blake3"], blake3::hash(&all).to_hex().as_str());
}

#[test]
fn fitness_only_has_null_novelty_and_other_measures_no_state_counts() {
    let t = Tmp::new("null");
    let fit = run_one(&t.0.join("e"), "aggregation", "Fit", "2");
    let dd = run_one(&t.0.join("e"), "resource-sharing", "DD", "2");
    let (sf, sd) = (t.0.join("fit.parquet"), t.0.join("dd.parquet"));
    ok(&summarise(&fit, &sf, &[]));
    ok(&summarise(&dd, &sd, &[]));
    check_rows(&fit, &sf, false);
    check_rows(&dd, &sd, true);
    for s in [&sf, &sd] {
        let b = batches(s);
        for c in ["sc_states", "sc_shared_population", "sc_shared_archive"] {
            assert!(f64col(&b, c).iter().all(Option::is_none), "{c}");
        }
    }
    assert_eq!(metadata(&sf)["measure"], serde_json::Value::Null);
    assert_eq!(metadata(&sd)["measure"], "domain");
}

#[test]
fn incomplete_runs_are_refused_unless_partial_and_bad_input_is_clear() {
    let t = Tmp::new("bad");
    let exp = t.0.join("e");
    let run = run_one(&exp, "aggregation", "SC", "2");
    let out_dir = t.0.join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    let out = out_dir.join("s.parquet");

    // An interrupted run: the last generation missing.
    let cut = t.0.join("cut");
    ok(&Command::new("cp")
        .args(["-a", run.to_str().unwrap(), cut.to_str().unwrap()])
        .output()
        .unwrap());
    std::fs::remove_dir_all(cut.join("gen-0002")).unwrap();
    let e = exit2(&summarise(&cut, &out, &[]));
    assert!(
        e.contains("incomplete run") && e.contains("gen-0002"),
        "{e}"
    );
    assert!(e.contains("--partial"), "{e}");
    assert!(files_in(&out_dir).is_empty(), "{:?}", files_in(&out_dir));
    ok(&summarise(&cut, &out, &["--partial"]));
    assert_eq!(u32col(&batches(&out), "generation"), vec![Some(0), Some(1)]);
    let m = metadata(&out);
    assert_eq!(m["complete"], false);
    assert_eq!(
        (
            m["generations"].as_u64(),
            m["expected_generations"].as_u64()
        ),
        (Some(2), Some(3))
    );
    // The rows of a partial summary are those of the complete one.
    let full = t.0.join("full.parquet");
    ok(&summarise(&run, &full, &[]));
    let (p, f) = (batches(&out), batches(&full));
    assert_eq!(
        f64col(&p, "sc_shared_archive"),
        f64col(&f, "sc_shared_archive")[..2]
    );
    std::fs::remove_file(&out).unwrap();

    // Not a run: an empty directory, an experiment directory, a missing path.
    let empty = t.0.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = exit2(&summarise(&empty, &out, &[]));
    assert!(
        e.contains("not a run directory") && e.contains("run.json"),
        "{e}"
    );
    let e = exit2(&summarise(&exp, &out, &[]));
    assert!(e.contains("experiment directory"), "{e}");
    let e = exit2(&summarise(&t.0.join("nowhere"), &out, &[]));
    assert!(e.contains("does not exist"), "{e}");
    // A corrupt artefact is named, with --partial too.
    let bad = t.0.join("corrupt");
    ok(&Command::new("cp")
        .args(["-a", run.to_str().unwrap(), bad.to_str().unwrap()])
        .output()
        .unwrap());
    std::fs::write(bad.join("gen-0001/population.parquet"), b"not parquet").unwrap();
    let e = exit2(&summarise(&bad, &out, &["--partial"]));
    assert!(
        e.contains("gen-0001/population.parquet") && e.contains("Parquet"),
        "{e}"
    );
    // None of these left an output or a temporary file.
    assert!(files_in(&out_dir).is_empty(), "{:?}", files_in(&out_dir));
}
