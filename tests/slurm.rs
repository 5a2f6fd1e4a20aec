//! Issue 8: `swarmtrace slurm` writes a job array (one task per (task, treatment, run)) and
//! a dependent report job; the tasks write concurrently into one experiment directory and
//! the result is byte-identical to a local `run`. Without Slurm: the scripts are checked
//! as text, and the array tasks are executed by hand, all at once. A pipeline with an
//! external measure (issue 36): its jobs run in the directory `slurm` ran in, with its
//! program's directory first on PATH, wherever they are started from.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use swarmtrace::experiment::pipeline::Pipeline;
use swarmtrace::experiment::runs;

mod common;
use common::{Tmp, root, text};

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
    // No external measure: the jobs run in the experiment directory, PATH as it is.
    assert_eq!(directive(&array, "chdir"), Some(dir_s));
    assert!(array.contains(&format!("\ncd '{dir_s}'\n")), "{array}");
    assert!(!array.contains("export PATH"), "{array}");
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
    run_all_at_once(all.iter().take(8).map(|r| {
        let only = format!(
            "task={},treatment={},run={}",
            r.spec.task.name(),
            r.spec.treatment.name,
            r.spec.run
        );
        let mut c = Command::new(BIN);
        c.args([
            "run",
            smoke().to_str().unwrap(),
            "--out",
            fresh.to_str().unwrap(),
            "--only",
            &only,
        ]);
        c
    }));

    // Every task of the generated array at once, then the dependent job's `run`.
    let dir = t.0.join("exp");
    ok(&swarmtrace(&[
        "slurm",
        smoke().to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]));
    let script = dir.join("slurm/array.sbatch");
    run_array_at_once(&script, all.len(), |_| {});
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

fn external_smoke() -> PathBuf {
    root().join("pipelines/external/smoke.toml")
}

/// A directory `DIR/bin` holding a `python3` that runs the tests' Python (numpy, pyarrow),
/// and a PATH with it first.
fn python_on_path(t: &Tmp) -> (PathBuf, String) {
    let python = common::python(&["numpy", "pyarrow"]);
    let bin = t.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let wrapper = bin.join("python3");
    std::fs::write(
        &wrapper,
        format!("#!/bin/sh\nexec '{}' \"$@\"\n", python.display()),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    (std::fs::canonicalize(&bin).unwrap(), path)
}

/// A PATH with the shell's tools and no `python3` of the tests'.
const BARE_PATH: &str = "/usr/bin:/bin";

/// Issue 36 under Slurm: the scripts of a pipeline with an external treatment run in the
/// directory `slurm` ran in (where the command's and `files`' relative paths resolve), put
/// the directory its `python3` was found in first on PATH, and check that the program is
/// there. Run by hand from `/` with a PATH that lacks that Python, the array tasks and the
/// report job give the manifest of a local `run`, byte for byte.
#[test]
fn external_treatment_jobs_run_in_the_submit_directory_with_its_program() {
    let t = Tmp::new("external");
    let (bin, path) = python_on_path(&t);
    let dir = t.join("exp");
    let pipe = external_smoke();
    let slurm = |dir: &Path, path: &str| {
        Command::new(BIN)
            .args(["slurm", "pipelines/external/smoke.toml", "--out"])
            .arg(dir)
            .current_dir(root())
            .env("PATH", path)
            .output()
            .unwrap()
    };
    ok(&slurm(&dir, &path));
    let root_abs = std::fs::canonicalize(root()).unwrap();
    let root_s = root_abs.to_str().unwrap();
    let bin_s = bin.to_str().unwrap();
    for name in ["array", "report"] {
        let s = std::fs::read_to_string(dir.join(format!("slurm/{name}.sbatch"))).unwrap();
        assert_eq!(directive(&s, "chdir"), Some(root_s), "{name}:\n{s}");
        let lines: Vec<&str> = s.lines().collect();
        let at = |l: &str| lines.iter().position(|x| *x == l);
        let cd = at(&format!("cd '{root_s}'")).unwrap_or_else(|| panic!("{name}: no cd:\n{s}"));
        let export = at(&format!("export PATH='{bin_s}':\"$PATH\""))
            .unwrap_or_else(|| panic!("{name}: no PATH:\n{s}"));
        let check = lines
            .iter()
            .position(|l| l.starts_with("command -v 'python3' >/dev/null || { echo "))
            .unwrap_or_else(|| panic!("{name}: no check of python3:\n{s}"));
        let run = lines
            .iter()
            .position(|l| l.contains("' run '"))
            .expect("the run line");
        assert!(cd < export && export < check && check < run, "{name}:\n{s}");
        assert!(
            s.contains(&format!("#   python3 (treatment GRID): {bin_s}/python3\n")),
            "{name}:\n{s}"
        );
        let o = Command::new("bash")
            .args(["-n", "-c", &s])
            .output()
            .unwrap();
        assert!(o.status.success(), "bash -n: {}", text(&o.stderr));
    }

    // The array tasks at once, then the report job, each from `/` without the wrapper
    // on PATH: the scripts' own directory and PATH are what they use.
    let array = dir.join("slurm/array.sbatch");
    let p = Pipeline::read(&pipe).unwrap();
    let n = runs(&p).len();
    assert_eq!(n, 2);
    run_array_at_once(&array, n, |c| {
        c.current_dir("/").env("PATH", BARE_PATH);
    });
    let e = ok(&Command::new("bash")
        .arg(dir.join("slurm/report.sbatch"))
        .current_dir("/")
        .env("PATH", BARE_PATH)
        .output()
        .unwrap());
    assert!(e.contains("0 run(s) computed, 2 already current"), "{e}");
    let local = t.join("local");
    ok(&Command::new(BIN)
        .args(["run", "pipelines/external/smoke.toml", "--out"])
        .arg(&local)
        .current_dir(root())
        .env("PATH", &path)
        .output()
        .unwrap());
    assert_eq!(
        std::fs::read(dir.join("manifest.json")).unwrap(),
        std::fs::read(local.join("manifest.json")).unwrap(),
        "the experiment manifest differs from a local run's"
    );

    // A script whose program has gone from its PATH directory stops before running,
    // naming it (exit status 2).
    let lost = Tmp::new("external-lost");
    let (lost_bin, lost_path) = python_on_path(&lost);
    std::fs::rename(lost_bin.join("python3"), lost_bin.join("st-lost-python")).unwrap();
    let lost_pipe = lost.join("lost.toml");
    std::fs::write(
        &lost_pipe,
        std::fs::read_to_string(&pipe)
            .unwrap()
            .replace("[\"python3\",", "[\"st-lost-python\","),
    )
    .unwrap();
    let ldir = lost.join("exp");
    ok(&Command::new(BIN)
        .arg("slurm")
        .arg(&lost_pipe)
        .arg("--out")
        .arg(&ldir)
        .current_dir(root())
        .env("PATH", &lost_path)
        .output()
        .unwrap());
    std::fs::remove_file(lost_bin.join("st-lost-python")).unwrap();
    let o = Command::new("bash")
        .arg(ldir.join("slurm/array.sbatch"))
        .env("PATH", BARE_PATH)
        .env("SLURM_ARRAY_TASK_ID", "0")
        .output()
        .unwrap();
    let e = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains(
            "array.sbatch: `st-lost-python`, the program of treatment GRID, is not found (PATH="
        ),
        "{e}"
    );
    assert!(!ldir.join("aggregation").exists(), "a run started");

    // A program on no directory of PATH is refused before the experiment directory is made.
    let bad = t.join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&pipe)
            .unwrap()
            .replace("[\"python3\",", "[\"no-such-measure-program\","),
    )
    .unwrap();
    let nodir = t.join("nodir");
    let o = Command::new(BIN)
        .arg("slurm")
        .arg(&bad)
        .arg("--out")
        .arg(&nodir)
        .current_dir(root())
        .env("PATH", &path)
        .output()
        .unwrap();
    let e = failed(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    for needle in [
        "treatment GRID",
        "`no-such-measure-program`",
        "not found on PATH",
    ] {
        assert!(e.contains(needle), "{needle}: {e}");
    }
    assert!(!nodir.exists(), "the experiment directory was made");
}

/// Runs the tasks `0..n` of the array script `script` at once, as Slurm would, each set up
/// by `setup` (its directory, its environment); every task must succeed.
fn run_array_at_once(script: &Path, n: usize, setup: impl Fn(&mut Command)) {
    run_all_at_once((0..n).map(|k| {
        let mut c = Command::new("bash");
        c.arg(script);
        setup(&mut c);
        c.env("SLURM_ARRAY_TASK_ID", k.to_string());
        c
    }));
}

/// Starts every command at once with its output captured, then waits for each; every one
/// must succeed.
fn run_all_at_once(commands: impl IntoIterator<Item = Command>) {
    let children: Vec<_> = commands
        .into_iter()
        .map(|mut c| {
            c.stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        ok(&c.wait_with_output().unwrap());
    }
}
