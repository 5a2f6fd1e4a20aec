//! Issue 8: `swarmtrace slurm` writes a job array (one task per (task, treatment, run)) and
//! a dependent report job; the tasks write concurrently into one experiment directory and
//! the result is byte-identical to a local `run`. Without Slurm: the scripts are checked
//! as text, and the array tasks are executed by hand, all at once.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use swarmtrace::experiment::pipeline::Pipeline;
use swarmtrace::experiment::runs;

mod common;
use common::Tmp;

const BIN: &str = env!("CARGO_BIN_EXE_swarmtrace");

fn smoke() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/smoke.toml")
}

fn swarmtrace(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn failed(o: &Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "expected a failure, got success: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    e
}

/// The single-quoted words of a script line, unquoted.
fn quoted(line: &str) -> Vec<String> {
    line.split('\'')
        .enumerate()
        .filter(|(i, _)| i % 2 == 1)
        .map(|(_, s)| s.to_string())
        .collect()
}

/// The value of the `#SBATCH --KEY=` directive.
fn directive<'a>(script: &'a str, key: &str) -> Option<&'a str> {
    let prefix = format!("#SBATCH --{key}=");
    script.lines().find_map(|l| l.strip_prefix(prefix.as_str()))
}

/// The `RUNS=( … )` table of the array script, in index order.
fn run_table(script: &str) -> Vec<String> {
    let mut lines = script.lines().skip_while(|l| *l != "RUNS=(");
    assert_eq!(lines.next(), Some("RUNS=("), "no RUNS table:\n{script}");
    let mut out = Vec::new();
    for l in lines {
        if l == ")" {
            return out;
        }
        let (entry, index) = l
            .split_once('#')
            .expect("each entry is commented with its index");
        assert_eq!(
            index.trim(),
            out.len().to_string(),
            "index comment of `{l}`"
        );
        let q = quoted(entry);
        assert_eq!(q.len(), 1, "{l}");
        out.push(q[0].clone());
    }
    panic!("unterminated RUNS table:\n{script}");
}

#[test]
fn scripts_one_task_per_run_absolute_paths_and_a_dependent_report_job() {
    let t = Tmp::new("scripts");
    let dir = t.0.join("exp");
    let e = ok(&swarmtrace(&[
        "slurm",
        smoke().to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--cpus",
        "2",
        "--time",
        "01:30:00",
        "--partition",
        "batch",
    ]));
    // How to resubmit failed tasks is printed.
    assert!(e.contains("--array=K"), "{e}");

    // The experiment directory is opened before anything is submitted.
    assert!(dir.join("experiment.json").is_file());
    assert!(dir.join("pipeline.toml").is_file());
    assert!(dir.join("slurm/logs").is_dir());

    let p = Pipeline::read(&smoke()).unwrap();
    let expected: BTreeSet<(String, String, u32)> = runs(&p)
        .iter()
        .map(|r| {
            (
                r.spec.task.name().to_string(),
                r.spec.treatment.name.clone(),
                r.spec.run,
            )
        })
        .collect();
    assert_eq!(
        expected.len(),
        24,
        "the smoke pipeline: 2 tasks × 6 treatments × 2 runs"
    );

    let dir_abs = std::fs::canonicalize(&dir).unwrap();
    let dir_s = dir_abs.to_str().unwrap();
    let bin_abs = std::fs::canonicalize(BIN).unwrap();
    let pipe_abs = std::fs::canonicalize(smoke()).unwrap();

    // The array: its size is the number of runs; every index a distinct run.
    let array = std::fs::read_to_string(dir.join("slurm/array.sbatch")).unwrap();
    assert!(array.starts_with("#!/bin/bash\n"));
    assert_eq!(directive(&array, "array"), Some("0-23"));
    assert_eq!(directive(&array, "cpus-per-task"), Some("2"));
    assert_eq!(directive(&array, "time"), Some("01:30:00"));
    assert_eq!(directive(&array, "partition"), Some("batch"));
    let log = directive(&array, "output").unwrap();
    assert_eq!(log, format!("{dir_s}/slurm/logs/%A_%a.out"));
    assert!(Path::new(log).is_absolute());
    let table = run_table(&array);
    assert_eq!(table.len(), expected.len());
    let mut seen = BTreeSet::new();
    for only in &table {
        let mut task = None;
        let mut treatment = None;
        let mut run = None;
        for kv in only.split(',') {
            match kv.split_once('=').unwrap() {
                ("task", v) => task = Some(v.to_string()),
                ("treatment", v) => treatment = Some(v.to_string()),
                ("run", v) => run = Some(v.parse::<u32>().unwrap()),
                other => panic!("unexpected {other:?} in `{only}`"),
            }
        }
        assert!(
            seen.insert((task.unwrap(), treatment.unwrap(), run.unwrap())),
            "`{only}` twice"
        );
    }
    assert_eq!(seen, expected, "every (task, treatment, run) exactly once");
    assert!(array.contains("export RAYON_NUM_THREADS=2\n"));
    let exec = array.lines().find(|l| l.starts_with("exec ")).unwrap();
    assert!(exec.contains("--only \"${RUNS[$K]}\""), "{exec}");
    let q = quoted(exec);
    assert_eq!(q.len(), 3, "{exec}");
    for s in &q {
        assert!(Path::new(s).is_absolute(), "`{s}` is not absolute: {exec}");
    }
    assert_eq!(Path::new(&q[0]), bin_abs);
    assert_eq!(Path::new(&q[1]), pipe_abs);
    assert_eq!(Path::new(&q[2]), dir_abs);
    assert!(
        exec.contains(&format!("' run '{}' --out '", q[1])),
        "{exec}"
    );

    // The dependent job: the whole pipeline again (the authoritative manifest), then the
    // report; absolute paths too.
    let report = std::fs::read_to_string(dir.join("slurm/report.sbatch")).unwrap();
    assert!(report.contains("afterok"));
    assert_eq!(directive(&report, "array"), None);
    assert_eq!(
        directive(&report, "output"),
        Some(format!("{dir_s}/slurm/logs/report_%j.out").as_str())
    );
    let run_line = format!(
        "'{}' run '{}' --out '{}'",
        bin_abs.display(),
        pipe_abs.display(),
        dir_s
    );
    assert!(
        report.lines().any(|l| l == run_line),
        "no `{run_line}` in\n{report}"
    );
    assert!(!report.contains("--only"));
    assert!(report.contains(&format!("'{}' report '{dir_s}'", bin_abs.display())));

    for s in [&array, &report] {
        let o = Command::new("bash").args(["-n", "-c", s]).output().unwrap();
        assert!(
            o.status.success(),
            "bash -n: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }

    // Writing the scripts again is fine; an index out of range fails loudly.
    ok(&swarmtrace(&[
        "slurm",
        smoke().to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]));
    let o = Command::new("bash")
        .arg(dir.join("slurm/array.sbatch"))
        .env("SLURM_ARRAY_TASK_ID", "24")
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not an index 0..23"));
}

#[test]
fn bad_options_and_foreign_directories_are_refused() {
    let t = Tmp::new("bad");
    let dir = t.0.join("exp");
    let d = dir.to_str().unwrap();
    let s = smoke();
    let s = s.to_str().unwrap();
    let e = failed(&swarmtrace(&["slurm", s, "--out", d, "--cpus", "0"]));
    assert!(e.contains("--cpus"), "{e}");
    let e = failed(&swarmtrace(&["slurm", s, "--out", d, "--time", "soon"]));
    assert!(e.contains("--time"), "{e}");
    let e = failed(&swarmtrace(&["slurm", s, "--out", d, "--partition", "a b"]));
    assert!(e.contains("--partition"), "{e}");
    // A directory of another pipeline.
    let other = t.0.join("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(smoke())
            .unwrap()
            .replace("seed = 7", "seed = 8"),
    )
    .unwrap();
    ok(&swarmtrace(&["slurm", s, "--out", d]));
    let e = failed(&swarmtrace(&["slurm", other.to_str().unwrap(), "--out", d]));
    assert!(e.contains("another pipeline"), "{e}");
}

/// The array tasks, all started at once as Slurm would on enough nodes (first into a
/// directory nobody created yet, then through the generated script), then the report
/// job's `run`: the manifest is byte-identical to a local run's.
#[test]
fn concurrent_array_tasks_give_the_local_results() {
    let t = Tmp::new("concurrent");
    let local = t.0.join("local");
    ok(&swarmtrace(&[
        "run",
        smoke().to_str().unwrap(),
        "--out",
        local.to_str().unwrap(),
    ]));

    // `run --only` processes racing to create one experiment directory.
    let fresh = t.0.join("fresh");
    let p = Pipeline::read(&smoke()).unwrap();
    let all = runs(&p);
    let children: Vec<_> = all
        .iter()
        .take(8)
        .map(|r| {
            let only = format!(
                "task={},treatment={},run={}",
                r.spec.task.name(),
                r.spec.treatment.name,
                r.spec.run
            );
            Command::new(BIN)
                .args([
                    "run",
                    smoke().to_str().unwrap(),
                    "--out",
                    fresh.to_str().unwrap(),
                    "--only",
                    &only,
                ])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        ok(&c.wait_with_output().unwrap());
    }

    // Every task of the generated array at once, then the dependent job's `run`.
    let dir = t.0.join("exp");
    ok(&swarmtrace(&[
        "slurm",
        smoke().to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]));
    let script = dir.join("slurm/array.sbatch");
    let children: Vec<_> = (0..all.len())
        .map(|k| {
            Command::new("bash")
                .arg(&script)
                .env("SLURM_ARRAY_TASK_ID", k.to_string())
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        ok(&c.wait_with_output().unwrap());
    }
    let e = ok(&swarmtrace(&[
        "run",
        smoke().to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]));
    assert!(e.contains("0 run(s) computed, 24 already current"), "{e}");
    assert_eq!(
        std::fs::read(dir.join("manifest.json")).unwrap(),
        std::fs::read(local.join("manifest.json")).unwrap(),
        "the experiment manifest differs from a local run's"
    );
    ok(&swarmtrace(&["verify", dir.to_str().unwrap()]));
    // No temporary file is left behind.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".partial"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
