//! Golden digests (`data/golden/`): every artefact of `pipelines/smoke.toml` (swarmtrace's
//! original setting) and `pipelines/smoke-paper.toml` (the paper pipelines' setting), and a
//! small `simulate` trace of each task in each setting, hashed with blake3. A change of any byte fails this test.
//!
//! A change that alters results on purpose regenerates the digests in the same commit and
//! says why in its message:
//!
//! ```bash
//! SWARMTRACE_BLESS_GOLDEN=1 cargo test --release --test golden
//! ```

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

mod common;
use common::Tmp;

const BIN: &str = env!("CARGO_BIN_EXE_swarmtrace");

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn run(args: &[&str]) {
    let o = Command::new(BIN)
        .args(args)
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "swarmtrace {args:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// blake3 of every file under `dir` (relative path → hex), except the run lock and the
/// stage log, whose contents are not results.
fn digests(dir: &Path) -> BTreeMap<String, String> {
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, String>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap().to_string_lossy().into_owned();
                if !rel.ends_with(".lock") && !rel.ends_with("stage-log.jsonl") {
                    let h = blake3::hash(&std::fs::read(&p).unwrap())
                        .to_hex()
                        .to_string();
                    out.insert(rel, h);
                }
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn render(d: &BTreeMap<String, String>) -> String {
    d.iter().map(|(p, h)| format!("{h}  {p}\n")).collect()
}

/// Compares with `data/golden/NAME`, or rewrites it under `SWARMTRACE_BLESS_GOLDEN=1`.
fn check(name: &str, got: &BTreeMap<String, String>) {
    let path = root().join("data/golden").join(name);
    let text = render(got);
    if std::env::var_os("SWARMTRACE_BLESS_GOLDEN").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &text).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; regenerate with SWARMTRACE_BLESS_GOLDEN=1",
            path.display()
        )
    });
    let want: BTreeMap<&str, &str> = want
        .lines()
        .filter_map(|l| l.split_once("  ").map(|(h, p)| (p, h)))
        .collect();
    let mut diffs = Vec::new();
    for (p, h) in got {
        match want.get(p.as_str()) {
            Some(w) if *w == h => {}
            Some(_) => diffs.push(format!("changed: {p}")),
            None => diffs.push(format!("new: {p}")),
        }
    }
    for p in want.keys() {
        if !got.contains_key(*p) {
            diffs.push(format!("missing: {p}"));
        }
    }
    assert!(
        diffs.is_empty(),
        "{} differs from the golden digests ({} files):\n{}\nIf the change of results is \
         intended, regenerate with SWARMTRACE_BLESS_GOLDEN=1 and say why in the commit.",
        path.display(),
        diffs.len(),
        diffs.join("\n")
    );
}

#[test]
fn smoke_pipeline_artefacts_match_the_golden_digests() {
    for name in ["smoke", "smoke-paper"] {
        let t = Tmp::new(name);
        let out = t.0.join(name);
        let pipeline = root().join(format!("pipelines/{name}.toml"));
        run(&[
            "run",
            pipeline.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        check(&format!("{name}.b3"), &digests(&out));
    }
}

#[test]
fn simulate_traces_match_the_golden_digests() {
    let t = Tmp::new("simulate");
    for task in ["aggregation", "resource-sharing"] {
        // swarmtrace's original setting, and the paper pipeline's (the authors' code).
        let paper = root().join(format!("pipelines/paper/{task}.toml"));
        for (tag, setting) in [("", None), ("-paper", Some(paper.to_str().unwrap()))] {
            let out = t.0.join(format!("{task}{tag}.parquet"));
            let mut args = vec![
                "simulate",
                "--task",
                task,
                "--genome",
                "random:1",
                "--sims",
                "2",
                "--steps",
                "300",
                "--seed",
                "5",
                "--out",
                out.to_str().unwrap(),
            ];
            if let Some(p) = setting {
                args.extend(["--setting", p]);
            }
            run(&args);
        }
    }
    check("simulate.b3", &digests(&t.0));
}

/// Issue 10 item 1: a run recomputed with `swarmtrace run … --only` and summarised gives
/// the committed summary bit for bit (`data/golden/summaries/`, regenerated with the
/// digests; the summaries embed the digest set, so they change with it).
#[test]
fn recomputed_run_summaries_equal_the_committed_ones() {
    let t = Tmp::new("summaries");
    let exp = t.0.join("exp");
    let pipeline = root().join("pipelines/smoke-paper.toml");
    for (task, treatment) in [("resource-sharing", "SC"), ("aggregation", "Fit")] {
        run(&[
            "run",
            pipeline.to_str().unwrap(),
            "--out",
            exp.to_str().unwrap(),
            "--only",
            &format!("task={task},treatment={treatment},run=0"),
        ]);
        let name = format!("{task}-{treatment}-run-0.parquet");
        let file = t.0.join(&name);
        let rd = exp.join(task).join(treatment).join("run-0");
        run(&[
            "summarise",
            rd.to_str().unwrap(),
            "--out",
            file.to_str().unwrap(),
        ]);
        let got = std::fs::read(&file).unwrap();
        let committed = root().join("data/golden/summaries").join(&name);
        if std::env::var_os("SWARMTRACE_BLESS_GOLDEN").is_some() {
            std::fs::create_dir_all(committed.parent().unwrap()).unwrap();
            std::fs::write(&committed, &got).unwrap();
            continue;
        }
        let want = std::fs::read(&committed).unwrap_or_else(|e| {
            panic!(
                "{}: {e}; regenerate with SWARMTRACE_BLESS_GOLDEN=1",
                committed.display()
            )
        });
        assert!(
            got == want,
            "the recomputed summary of {task} {treatment} run 0 differs from {}",
            committed.display()
        );
    }
}
