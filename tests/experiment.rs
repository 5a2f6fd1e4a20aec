//! Issue 5: `run`, the stage cache, provenance and `verify`, end to end with the binary.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::Tmp;

const BIN: &str = env!("CARGO_BIN_EXE_swarmtrace");

fn smoke() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/smoke.toml")
}

fn swarmtrace(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The stderr of a check (`verify`) that found problems: exit status 1, no panic.
fn found_problems(o: &Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "expected exit 1: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    e
}

fn failed(o: &Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "expected a failure, got success: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    e
}

/// Every file under `dir` (relative path → bytes), except the lock and the stage log.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap().to_string_lossy().into_owned();
                if !rel.ends_with(".lock") && !rel.ends_with("stage-log.jsonl") {
                    out.insert(rel, std::fs::read(&p).unwrap());
                }
            }
        }
    }
    let mut m = BTreeMap::new();
    walk(dir, dir, &mut m);
    m
}

fn run_smoke(out: &Path) {
    ok(&swarmtrace(&[
        "run",
        smoke().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
}

#[test]
fn run_twice_gives_byte_identical_manifests_and_skips_what_is_current() {
    let t = Tmp::new("twice");
    let (a, b) = (t.0.join("a"), t.0.join("b"));
    run_smoke(&a);
    run_smoke(&b);
    let (ma, mb) = (
        std::fs::read(a.join("manifest.json")).unwrap(),
        std::fs::read(b.join("manifest.json")).unwrap(),
    );
    assert_eq!(ma, mb);
    assert_eq!(snapshot(&a), snapshot(&b));
    // The manifest lists every artefact of every run (6 treatments × 2 tasks × 2 runs).
    let m: serde_json::Value = serde_json::from_slice(&ma).unwrap();
    assert_eq!(m["runs"].as_object().unwrap().len(), 24);
    let arts = m["artefacts"].as_array().unwrap();
    for stage in [
        "simulate",
        "characterise",
        "distances",
        "evolve",
        "post-evaluate",
        "pipeline",
    ] {
        assert!(
            arts.iter().any(|x| x["stage"] == stage),
            "no {stage} artefact"
        );
    }
    // A rerun computes nothing and leaves every byte unchanged.
    let before = snapshot(&a);
    let o = swarmtrace(&[
        "run",
        smoke().to_str().unwrap(),
        "--out",
        a.to_str().unwrap(),
    ]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("0 run(s) computed, 24 already current"));
    assert_eq!(snapshot(&a), before);
    let log = std::fs::read_to_string(a.join("stage-log.jsonl")).unwrap();
    assert_eq!(
        log.lines().filter(|l| l.contains("\"skipped\"")).count(),
        24
    );
}

#[test]
fn an_interrupted_experiment_resumes_to_the_same_manifest() {
    let t = Tmp::new("resume");
    let (a, b) = (t.0.join("a"), t.0.join("b"));
    run_smoke(&a);
    // Part of the experiment, then a run killed part-way, then the whole.
    ok(&swarmtrace(&[
        "run",
        smoke().to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "--only",
        "treatment=SC,run=1",
    ]));
    let child = Command::new(BIN)
        .args([
            "run",
            smoke().to_str().unwrap(),
            "--out",
            b.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::null())
        .spawn();
    let mut child = child.unwrap();
    // Kill it as soon as some other run has a complete generation.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::time::Instant::now() < deadline
        && !b.join("aggregation/AS-1/run-0/gen-0000").exists()
        && child.try_wait().unwrap().is_none()
    {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let _ = child.kill();
    let _ = child.wait();
    run_smoke(&b);
    assert_eq!(
        std::fs::read(a.join("manifest.json")).unwrap(),
        std::fs::read(b.join("manifest.json")).unwrap()
    );
    assert_eq!(snapshot(&a), snapshot(&b));
}

#[test]
fn changing_a_characterisation_parameter_reruns_only_characterise_and_distances() {
    let t = Tmp::new("rechar");
    let e = t.0.join("e");
    ok(&swarmtrace(&[
        "run",
        smoke().to_str().unwrap(),
        "--out",
        e.to_str().unwrap(),
        "--only",
        "treatment=SC,run=0,task=aggregation",
    ]));
    let run = e.join("aggregation/SC/run-0");
    let before = snapshot(&run);
    let out = t.0.join("rc");
    let rc = |k: &str| {
        swarmtrace(&[
            "recharacterise",
            run.to_str().unwrap(),
            "--measure",
            "state-count",
            "--k",
            k,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let log = || std::fs::read_to_string(out.join("stage-log.jsonl")).unwrap();
    ok(&rc("3"));
    let first: Vec<serde_json::Value> = log()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // smoke keeps traces every 2 generations of 3: generations 0 and 2.
    assert_eq!(first.len(), 4);
    assert!(first.iter().all(|r| r["action"] == "ran"));
    let stages: Vec<&str> = first.iter().map(|r| r["stage"].as_str().unwrap()).collect();
    assert_eq!(
        stages,
        ["characterise", "distances", "characterise", "distances"]
    );
    // K = 3 is the run's own parameter: the recomputed characterisations equal the run's.
    let rows = |p: &Path| {
        let f = std::fs::File::open(p).unwrap();
        let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
            .unwrap()
            .build()
            .unwrap();
        r.map(|b| b.unwrap()).collect::<Vec<_>>()
    };
    assert_eq!(
        rows(&run.join("gen-0000/characterisations.parquet")),
        rows(&out.join("gen-0000/characterisations.parquet"))
    );
    // Same parameters again: everything current.
    ok(&rc("3"));
    let second: Vec<serde_json::Value> = log()
        .lines()
        .skip(4)
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        second.iter().all(|r| r["action"] == "skipped"),
        "{second:?}"
    );
    // K = 2: characterise and distances rerun, nothing else.
    ok(&rc("2"));
    let third: Vec<serde_json::Value> = log()
        .lines()
        .skip(8)
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(third.len(), 4);
    assert!(third.iter().all(|r| r["action"] == "ran"));
    assert!(
        third
            .iter()
            .all(|r| r["stage"] == "characterise" || r["stage"] == "distances")
    );
    assert_ne!(
        rows(&run.join("gen-0000/characterisations.parquet")),
        rows(&out.join("gen-0000/characterisations.parquet"))
    );
    // The run itself (its traces, fitness, everything) is untouched.
    assert_eq!(snapshot(&run), before);
    // A run without kept traces cannot be recharacterised.
    let o = swarmtrace(&[
        "recharacterise",
        t.0.to_str().unwrap(),
        "--measure",
        "domain",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(failed(&o).contains("not a run directory"));
}

#[test]
fn verify_catches_a_flipped_byte_in_any_artefact_and_replay_passes() {
    let t = Tmp::new("verify");
    let e = t.0.join("e");
    run_smoke(&e);
    let o = swarmtrace(&["verify", e.to_str().unwrap(), "--replay", "6"]);
    ok(&o);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(out.contains("0 mismatch(es)"), "{out}");
    assert_eq!(out.matches(": identical").count(), 6, "{out}");
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(e.join("manifest.json")).unwrap()).unwrap();
    let arts = m["artefacts"].as_array().unwrap();
    // One artefact of every kind, each with one byte flipped in the middle.
    let mut kinds = std::collections::BTreeSet::new();
    for a in arts {
        let kind = a["kind"].as_str().unwrap();
        if !kinds.insert(kind.to_string()) {
            continue;
        }
        let rel = a["path"].as_str().unwrap();
        let p = e.join(rel);
        let orig = std::fs::read(&p).unwrap();
        let mut bytes = orig.clone();
        let i = bytes.len() / 2;
        bytes[i] ^= 0x01;
        std::fs::write(&p, &bytes).unwrap();
        let o = swarmtrace(&["verify", e.to_str().unwrap()]);
        let err = found_problems(&o);
        assert!(err.contains(&format!("MISMATCH {rel}")), "{kind}: {err}");
        std::fs::write(&p, &orig).unwrap();
    }
    assert!(kinds.len() >= 10, "{kinds:?}");
    // A deleted artefact is named too.
    let victim = e.join(arts[5]["path"].as_str().unwrap());
    std::fs::remove_file(&victim).unwrap();
    assert!(
        found_problems(&swarmtrace(&["verify", e.to_str().unwrap()]))
            .contains(arts[5]["path"].as_str().unwrap())
    );
}

#[test]
fn bad_pipelines_and_foreign_output_directories_are_refused() {
    let t = Tmp::new("bad");
    let text = std::fs::read_to_string(smoke()).unwrap();
    let cases = [
        (
            text.replace("runs = 2", "runs = 2\ncolour = \"red\""),
            "colour",
        ),
        (
            text.replace("[treatments.DD]", "[treatments.SC]"),
            "duplicate key",
        ),
        (
            text.replace("windows = 10", "windows = 7"),
            "treatments.AS-10.windows",
        ),
        (text.replace("seed = 7", "seed = \"seven\""), "seed"),
    ];
    for (i, (bad, needle)) in cases.iter().enumerate() {
        let p = t.0.join(format!("bad{i}.toml"));
        std::fs::write(&p, bad).unwrap();
        let out = t.0.join(format!("out{i}"));
        let e = failed(&swarmtrace(&[
            "run",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]));
        assert!(
            e.contains(&format!("bad{i}.toml")) && e.contains(needle),
            "{needle}: {e}"
        );
        assert!(!out.exists(), "nothing may be written for a bad pipeline");
    }
    // Line numbers for syntax-level errors.
    let e = failed(&swarmtrace(&[
        "run",
        t.0.join("bad1.toml").to_str().unwrap(),
    ]));
    assert!(e.contains("line"), "{e}");
    // An output directory holding another pipeline's runs: refused, nothing overwritten.
    let e1 = t.0.join("e1");
    ok(&swarmtrace(&[
        "run",
        smoke().to_str().unwrap(),
        "--out",
        e1.to_str().unwrap(),
        "--only",
        "treatment=Fit,run=0",
    ]));
    let before = snapshot(&e1);
    let other = t.0.join("other.toml");
    std::fs::write(&other, text.replace("seed = 7", "seed = 8")).unwrap();
    let e = failed(&swarmtrace(&[
        "run",
        other.to_str().unwrap(),
        "--out",
        e1.to_str().unwrap(),
    ]));
    assert!(e.contains("another pipeline"), "{e}");
    assert_eq!(snapshot(&e1), before);
    // A non-empty directory that is no experiment is refused too.
    let junk = t.0.join("junk");
    std::fs::create_dir_all(&junk).unwrap();
    std::fs::write(junk.join("notes.txt"), "mine").unwrap();
    let e = failed(&swarmtrace(&[
        "run",
        smoke().to_str().unwrap(),
        "--out",
        junk.to_str().unwrap(),
    ]));
    assert!(e.contains("not an experiment directory"), "{e}");
    assert_eq!(
        std::fs::read_to_string(junk.join("notes.txt")).unwrap(),
        "mine"
    );
    // Bad --only.
    let e = failed(&swarmtrace(&[
        "run",
        smoke().to_str().unwrap(),
        "--out",
        e1.to_str().unwrap(),
        "--only",
        "treatment=XX",
    ]));
    assert!(e.contains("no treatment `XX`"), "{e}");
}

/// Every pipeline file shipped under `pipelines/` parses and checks; the measures pipeline
/// holds every measure as a treatment and its `[sweep]` table the settings its comment
/// promises.
#[test]
fn every_shipped_pipeline_parses_and_the_measures_pipeline_has_every_measure() {
    use swarmtrace::characterise::{FilterStage, Measure};
    use swarmtrace::experiment::pipeline::Pipeline;
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "toml") {
                out.push(p);
            }
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines");
    let mut files = Vec::new();
    walk(&root, &mut files);
    files.sort();
    assert!(files.len() >= 30, "{files:?}");
    for f in &files {
        Pipeline::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
    let p = Pipeline::read(&root.join("measures.toml")).unwrap();
    let names: Vec<&str> = p
        .treatments
        .iter()
        .map(|t| t.measure.as_ref().map_or("fitness", |m| m.name()))
        .collect();
    for m in [
        "state-count",
        "smoothed-state-count",
        "hamming",
        "average-state",
        "domain",
        "fitness",
    ] {
        assert!(names.contains(&m), "{m} missing from {names:?}");
    }
    assert!(p.treatments.iter().any(|t| matches!(
        t.measure,
        Some(Measure::StateCount(s)) if s.filter_stage == FilterStage::PerSim
    )));
    let of = swarmtrace::experiment::sweep::Treatments {
        file: None,
        list: &p.treatments,
    };
    let sweeps = p
        .sweep
        .as_ref()
        .expect("a [sweep] table")
        .sweeps(&of)
        .unwrap();
    // 17 settings of the built-in measures, 3 of GRID's cells and PyAS-10.
    let settings = swarmtrace::experiment::sweep::settings(&sweeps).unwrap();
    assert_eq!(settings.len(), 21);
    assert!(settings.iter().any(|(n, _)| n == "external-GRID-cells-20"));
    assert!(
        settings
            .iter()
            .any(|(n, _)| n == "external-PyAS-10-windows-10")
    );
}
