//! The evolution stage end to end (issue 4 items 5, 6, 7, 8 and 10): resume after a kill
//! gives the bytes of an uninterrupted run, one process per run directory (the lock),
//! byte-identical run directories whatever the thread count, the plain progress lines, a
//! short evolution that improves on the initial population, the artefacts of every
//! generation and the manifest, and bad input refused cleanly without touching a run.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, UInt32Type};
use arrow_array::{Array, RecordBatch};
use arrow_schema::Schema;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::Value;

use swarmtrace::characterise::StateCounts;
use swarmtrace::controller::genome::Genome;
use swarmtrace::evolve::spec::RunSpec;
use swarmtrace::evolve::{self, GenerationSummary, Quiet, RunLock};
use swarmtrace::experiment::pipeline::Pipeline;
use swarmtrace::model::task::Task;
use swarmtrace::trace::TraceReader;

mod common;
use common::{Tmp, command, run_fails, run_ok, text};

// ---------------------------------------------------------------------------------------
// Helpers

/// The knobs of the test pipelines (both tasks, treatments `SC`, `Fit` and `H`, Hamming).
#[derive(Clone, Debug)]
struct Pipe {
    seed: u64,
    generations: u32,
    population: u32,
    sims: u32,
    steps: u32,
    post_sims: u32,
    traces: &'static str,
    k: u32,
    archive_probability: f64,
    archive_max: u32,
}

impl Pipe {
    /// A pipeline of a fraction of a second per run.
    fn small() -> Pipe {
        Pipe {
            seed: 11,
            generations: 3,
            population: 12,
            sims: 3,
            steps: 200,
            post_sims: 3,
            traces: "every:2",
            k: 4,
            archive_probability: 0.3,
            archive_max: 10,
        }
    }

    /// A run long enough to be killed part-way (about 0.1–0.3 s per generation).
    fn long() -> Pipe {
        Pipe {
            generations: 10,
            population: 16,
            steps: 300,
            traces: "every:3",
            ..Pipe::small()
        }
    }

    fn toml(&self) -> String {
        format!(
            r#"# evolve test pipeline
name = "evolve-test"
seed = {seed}
runs = 2
traces = "{traces}"

[tasks.aggregation]
generations = {g}

[tasks.resource-sharing]
generations = {g}

[evaluation]
sims = {sims}
steps = {steps}
post_sims = {post}

[neat]
population = {pop}

[novelty]
k = {k}
archive_probability = {ap:?}
archive_max = {am}

[treatments.SC]
measure = "state-count"
k = 3
filter = 0.01

[treatments.Fit]
measure = "fitness"

[treatments.H]
measure = "hamming"
threshold = 0.5
stride = 10
"#,
            seed = self.seed,
            traces = self.traces,
            g = self.generations,
            sims = self.sims,
            steps = self.steps,
            post = self.post_sims,
            pop = self.population,
            k = self.k,
            ap = self.archive_probability,
            am = self.archive_max,
        )
    }

    fn write(&self, dir: &Tmp, name: &str) -> PathBuf {
        let p = dir.path(name);
        std::fs::write(&p, self.toml()).unwrap();
        p
    }

    fn spec(&self, task: Task, treatment: &str) -> RunSpec {
        Pipeline::parse(&self.toml(), Path::new("test.toml"))
            .unwrap()
            .run_spec(task, treatment, 0)
            .unwrap()
    }
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

fn evolve_args(
    pipeline: &Path,
    treatment: &str,
    task: Task,
    out: &Path,
    resume: bool,
) -> Vec<String> {
    let mut a: Vec<String> = [
        "evolve",
        "--pipeline",
        &s(pipeline),
        "--treatment",
        treatment,
        "--run",
        "0",
        "--task",
        task.name(),
        "--out",
        &s(out),
    ]
    .iter()
    .map(|x| x.to_string())
    .collect();
    if resume {
        a.push("--resume".into());
    }
    a
}

/// Every entry under a directory, by relative path: files with their bytes, directories
/// (path ending in `/`) with `None`. The top-level `.lock` is left out.
type Snapshot = BTreeMap<String, Option<Vec<u8>>>;

fn snapshot(dir: &Path) -> Snapshot {
    fn walk(root: &Path, dir: &Path, out: &mut Snapshot) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
            if p.is_dir() {
                out.insert(format!("{rel}/"), None);
                walk(root, &p, out);
            } else if rel != ".lock" {
                out.insert(rel, Some(std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut out = Snapshot::new();
    walk(dir, dir, &mut out);
    out
}

fn assert_same(a: &Snapshot, b: &Snapshot, what: &str) {
    let ka: BTreeSet<&String> = a.keys().collect();
    let kb: BTreeSet<&String> = b.keys().collect();
    assert!(
        ka == kb,
        "{what}: entries differ; only in the first: {:?}; only in the second: {:?}",
        ka.difference(&kb).collect::<Vec<_>>(),
        kb.difference(&ka).collect::<Vec<_>>()
    );
    for (k, v) in a {
        if v != &b[k] {
            panic!(
                "{what}: {k} differs ({} vs {} bytes)",
                v.as_ref().map_or(0, Vec::len),
                b[k].as_ref().map_or(0, Vec::len)
            );
        }
    }
}

/// Names of the generation directories (complete ones) of a run directory, sorted.
fn generation_dirs(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("gen-") && !n.ends_with(".partial"))
        .collect();
    v.sort();
    v
}

/// Progress lines (`… gen G/N …`) of a stderr text.
/// The highest post-evaluated harmonic mean of generations `0..generations` of a run.
fn best_post(run: &Path, generations: u32) -> f64 {
    (0..generations)
        .map(|g| {
            let path = run
                .join(evolve::generation_dir(g))
                .join("post-evaluation.parquet");
            let f = File::open(&path).unwrap();
            let mut r = ParquetRecordBatchReaderBuilder::try_new(f)
                .unwrap()
                .build()
                .unwrap();
            let b = r.next().unwrap().unwrap();
            b.column_by_name("harmonic_mean")
                .unwrap()
                .as_primitive::<Float64Type>()
                .value(0)
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

fn progress_lines(stderr: &str) -> Vec<&str> {
    stderr
        .lines()
        .filter(|l| l.contains(" gen ") && l.contains("best fitness"))
        .collect()
}

/// The whitespace-separated token after `key` in `line`.
fn token_after<'a>(line: &'a str, key: &str) -> &'a str {
    let at = line
        .find(key)
        .unwrap_or_else(|| panic!("no `{key}` in `{line}`"));
    line[at + key.len()..]
        .split_whitespace()
        .next()
        .unwrap_or_else(|| panic!("nothing after `{key}` in `{line}`"))
}

// Parquet reading.

fn read_parquet(path: &Path) -> (Vec<RecordBatch>, Schema, BTreeMap<String, String>) {
    let f = File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let b = ParquetRecordBatchReaderBuilder::try_new(f).unwrap();
    let schema = b.schema().as_ref().clone();
    let kv: BTreeMap<String, String> = b
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|kv| {
            kv.iter()
                .map(|e| (e.key.clone(), e.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    let batches = b.build().unwrap().collect::<Result<Vec<_>, _>>().unwrap();
    (batches, schema, kv)
}

fn rows(batches: &[RecordBatch]) -> usize {
    batches.iter().map(RecordBatch::num_rows).sum()
}

fn col_u32(batches: &[RecordBatch], name: &str) -> Vec<Option<u32>> {
    let mut out = Vec::new();
    for b in batches {
        let a = b.column_by_name(name).unwrap().as_primitive::<UInt32Type>();
        out.extend((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i))));
    }
    out
}

fn col_u32_req(batches: &[RecordBatch], name: &str) -> Vec<u32> {
    col_u32(batches, name)
        .into_iter()
        .map(|v| v.unwrap_or_else(|| panic!("null in {name}")))
        .collect()
}

fn col_f64(batches: &[RecordBatch], name: &str) -> Vec<Option<f64>> {
    let mut out = Vec::new();
    for b in batches {
        let a = b
            .column_by_name(name)
            .unwrap()
            .as_primitive::<Float64Type>();
        out.extend((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i))));
    }
    out
}

fn col_f64_req(batches: &[RecordBatch], name: &str) -> Vec<f64> {
    col_f64(batches, name)
        .into_iter()
        .map(|v| v.unwrap_or_else(|| panic!("null in {name}")))
        .collect()
}

fn col_str(batches: &[RecordBatch], name: &str) -> Vec<Option<String>> {
    let mut out = Vec::new();
    for b in batches {
        let a = b.column_by_name(name).unwrap().as_string::<i32>();
        out.extend((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i).to_string())));
    }
    out
}

fn col_list_f64(batches: &[RecordBatch], name: &str) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for b in batches {
        let a = b.column_by_name(name).unwrap().as_list::<i32>();
        for i in 0..a.len() {
            let v = a.value(i);
            let v = v.as_primitive::<Float64Type>();
            out.push((0..v.len()).map(|j| v.value(j)).collect());
        }
    }
    out
}

/// Field names, types and nullability (the schema without its metadata).
fn fields(s: &Schema) -> Vec<(String, String, bool)> {
    s.fields()
        .iter()
        .map(|f| {
            (
                f.name().clone(),
                format!("{:?}", f.data_type()),
                f.is_nullable(),
            )
        })
        .collect()
}

/// Harmonic mean with each value floored at 1e-4 (DESIGN section 9), computed here.
fn harmonic(values: &[f64]) -> f64 {
    values.len() as f64 / values.iter().map(|f| 1.0 / f.max(1e-4)).sum::<f64>()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

// ---------------------------------------------------------------------------------------
// Item 6: determinism

#[test]
fn same_command_gives_byte_identical_run_directories_whatever_the_thread_count() {
    let dir = Tmp::new("determinism");
    let pipe = Pipe::small();
    let p = pipe.write(&dir, "p.toml");
    for task in Task::ALL {
        for treatment in ["SC", "Fit", "H"] {
            let mut snaps = Vec::new();
            for (k, threads) in [None, None, Some("1"), Some("2")].into_iter().enumerate() {
                let out = dir.path(&format!("{task}-{treatment}-{k}"));
                run_ok(&evolve_args(&p, treatment, task, &out, false), threads);
                snaps.push(snapshot(&out));
            }
            let first = &snaps[0];
            // Not vacuous: every generation with its traces where kept.
            for g in 0..pipe.generations {
                let gd = evolve::generation_dir(g);
                assert!(
                    first.contains_key(&format!("{gd}/population.parquet")),
                    "{gd}"
                );
                assert_eq!(
                    first.contains_key(&format!("{gd}/traces.parquet")),
                    g % 2 == 0,
                    "{task} {treatment} {gd}: traces kept every 2 generations"
                );
                assert_eq!(
                    first.contains_key(&format!("{gd}/distances.parquet")),
                    treatment != "Fit"
                );
            }
            for (k, snap) in snaps.iter().enumerate().skip(1) {
                assert_same(
                    first,
                    snap,
                    &format!(
                        "{task} {treatment}: run {k} vs run 0 (threads default, default, 1, 2)"
                    ),
                );
            }
        }
    }
    // Not vacuous: another run index gives other bytes.
    let a = dir.path("aggregation-SC-0");
    let out = dir.path("run1");
    let mut args = evolve_args(&p, "SC", Task::Aggregation, &out, false);
    args[6] = "1".into();
    run_ok(&args, None);
    assert_ne!(
        std::fs::read(a.join("gen-0000/population.parquet")).unwrap(),
        std::fs::read(out.join("gen-0000/population.parquet")).unwrap()
    );
}

// ---------------------------------------------------------------------------------------
// Item 5: resume after a kill, and the lock

/// Waits until `ready(dir)` holds, then SIGKILLs the child; panics if the child ends first
/// or nothing happens within a generous timeout.
fn kill_when(child: &mut Child, dir: &Path, what: &str, ready: &dyn Fn(&Path) -> bool) {
    let t = Instant::now();
    while !ready(dir) {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before {what}");
        }
        assert!(
            t.elapsed() < Duration::from_secs(300),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert_eq!(
        status.signal(),
        Some(libc::SIGKILL),
        "the run was not killed part-way at {what} ({status}): it had already finished"
    );
}

fn spawn(args: &[String]) -> Child {
    command(args, None)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Checks a killed run directory: every complete generation directory equals the
/// reference's byte for byte, `state.json` names only complete generations, nothing else
/// but leftovers of the interrupted generation. Returns the generations complete.
fn check_interrupted(dir: &Path, reference: &Path, what: &str) -> u32 {
    for e in std::fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        match name.as_str() {
            ".lock" | "state.json" | "manifest.json" => {}
            "run.json" => assert_eq!(
                std::fs::read(dir.join(&name)).unwrap(),
                std::fs::read(reference.join(&name)).unwrap(),
                "{what}: run.json"
            ),
            n if n.ends_with(".partial") => {}
            n if n.starts_with("gen-") => assert_same(
                &snapshot(&dir.join(n)),
                &snapshot(&reference.join(n)),
                &format!("{what}: complete generation {n} after the kill"),
            ),
            other => panic!("{what}: unexpected {other} in a killed run"),
        }
    }
    let state = dir.join("state.json");
    if !state.exists() {
        return 0;
    }
    let next = read_json(&state)["next_generation"].as_u64().unwrap() as u32;
    let complete = generation_dirs(dir);
    for g in 0..next {
        assert!(
            complete.contains(&evolve::generation_dir(g)),
            "{what}: state.json says {next} generations are complete, {complete:?} found"
        );
    }
    next
}

/// A kill point: its description and the condition on the run directory.
type KillPoint<'a> = (&'a str, &'a dyn Fn(&Path) -> bool);

/// Kills a run at each kill point, resumes it, and compares with an uninterrupted run.
fn kill_and_resume(task: Task, treatment: &str, points: &[KillPoint]) {
    let dir = Tmp::new("resume");
    let pipe = Pipe::long();
    let p = pipe.write(&dir, "p.toml");
    let reference = dir.path("reference");
    let ref_stderr =
        text(&run_ok(&evolve_args(&p, treatment, task, &reference, false), None).stderr);
    let want = snapshot(&reference);
    assert_eq!(generation_dirs(&reference).len(), pipe.generations as usize);
    // "best so far" of the last progress line: the best post-evaluation of the whole run.
    let best_so_far = |stderr: &str| -> String {
        let last = *progress_lines(stderr).last().expect("progress lines");
        token_after(last, "(best so far")
            .trim_end_matches(')')
            .to_string()
    };
    assert_eq!(
        best_so_far(&ref_stderr),
        format!("{:.4}", best_post(&reference, pipe.generations)),
        "the uninterrupted run's best so far"
    );
    for (k, (what, ready)) in points.iter().enumerate() {
        let what = format!("{task} {treatment}, killed when {what}");
        let out = dir.path(&format!("killed-{k}"));
        let mut child = spawn(&evolve_args(&p, treatment, task, &out, false));
        kill_when(&mut child, &out, &what, ready);
        let complete = check_interrupted(&out, &reference, &what);
        assert!(
            complete < pipe.generations,
            "{what}: nothing left to resume"
        );

        let o = run_ok(&evolve_args(&p, treatment, task, &out, true), None);
        let stderr = text(&o.stderr);
        let lines = progress_lines(&stderr);
        assert_eq!(
            lines.len(),
            (pipe.generations - complete) as usize,
            "{what}: the resume runs only the generations not complete ({complete}):\n{stderr}"
        );
        assert!(
            lines[0].contains(&format!(
                " gen {complete} ({} of {})",
                complete + 1,
                pipe.generations
            )),
            "{what}: the resume starts after the last complete generation {complete}:\n{stderr}"
        );
        assert_same(
            &want,
            &snapshot(&out),
            &format!("{what}: resumed vs uninterrupted"),
        );
        assert_eq!(
            best_so_far(&stderr),
            best_so_far(&ref_stderr),
            "{what}: the resumed run's best so far covers the generations before the kill"
        );
    }
    // --resume on a complete run does nothing.
    let o = run_ok(&evolve_args(&p, treatment, task, &reference, true), None);
    assert!(
        progress_lines(&text(&o.stderr)).is_empty(),
        "{}",
        text(&o.stderr)
    );
    assert_same(&want, &snapshot(&reference), "--resume on a complete run");

    // Running again without --resume is refused and changes nothing.
    run_fails(
        &evolve_args(&p, treatment, task, &reference, false),
        &["--resume"],
    );
    assert_same(
        &want,
        &snapshot(&reference),
        "a second run without --resume",
    );
}

fn has(name: &'static str) -> impl Fn(&Path) -> bool {
    move |d: &Path| d.join(name).exists()
}

/// `name` exists, or `then` does: a moment the poll may miss is followed by one it cannot
/// (the kill then lands a little later, still part-way).
fn has_or(name: &'static str, then: &'static str) -> impl Fn(&Path) -> bool {
    move |d: &Path| d.join(name).exists() || d.join(then).exists()
}

#[test]
fn a_run_killed_early_resumes_to_the_bytes_of_an_uninterrupted_run() {
    let state = has("state.json");
    let gen1 = has("gen-0001");
    kill_and_resume(
        Task::Aggregation,
        "SC",
        &[
            ("state.json first appears", &state),
            ("gen-0001 appears", &gen1),
        ],
    );
}

#[test]
fn a_run_killed_later_or_mid_generation_resumes_to_the_same_bytes() {
    let gen3 = has("gen-0003");
    let partial = has_or("gen-0005.partial/population.parquet", "gen-0005");
    let traces = has_or("gen-0006.partial/.traces.parquet.partial", "gen-0006");
    kill_and_resume(
        Task::Aggregation,
        "SC",
        &[
            ("gen-0003 appears", &gen3),
            ("gen-0005.partial has its population", &partial),
            ("gen-0006.partial is writing its traces", &traces),
        ],
    );
}

#[test]
fn a_killed_fitness_only_resource_sharing_run_resumes_to_the_same_bytes() {
    let gen2 = has("gen-0002");
    kill_and_resume(Task::ResourceSharing, "Fit", &[("gen-0002 appears", &gen2)]);
}

#[test]
fn a_killed_hamming_resource_sharing_run_resumes_to_the_same_bytes() {
    // The archive's bit sequences travel through state.json as hex.
    let gen2 = has("gen-0002");
    let partial = has_or("gen-0005.partial/population.parquet", "gen-0005");
    kill_and_resume(
        Task::ResourceSharing,
        "H",
        &[
            ("gen-0002 appears", &gen2),
            ("gen-0005.partial has its population", &partial),
        ],
    );
}

#[test]
fn a_run_killed_before_run_json_resumes() {
    // A kill right after the lock is taken leaves `.lock` (and perhaps a partial
    // run.json): `--resume` starts the run, which ends as an uninterrupted one.
    let dir = Tmp::new("resume-start");
    let pipe = Pipe::small();
    let p = pipe.write(&dir, "p.toml");
    let reference = dir.path("reference");
    run_ok(
        &evolve_args(&p, "SC", Task::Aggregation, &reference, false),
        None,
    );
    let out = dir.path("killed");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join(".lock"), b"").unwrap();
    std::fs::write(out.join(".run.json.partial"), b"{\"spec_h").unwrap();
    run_ok(&evolve_args(&p, "SC", Task::Aggregation, &out, true), None);
    assert_same(
        &snapshot(&reference),
        &snapshot(&out),
        "resumed from nothing",
    );
}

#[test]
fn a_second_process_is_locked_out_of_a_running_run() {
    let dir = Tmp::new("lock");
    let pipe = Pipe::long();
    let p = pipe.write(&dir, "p.toml");
    let reference = dir.path("reference");
    run_ok(
        &evolve_args(&p, "SC", Task::Aggregation, &reference, false),
        None,
    );

    let out = dir.path("busy");
    let args = evolve_args(&p, "SC", Task::Aggregation, &out, false);
    let mut first = command(&args, None)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // run.json is written under the lock: from then on the lock is held.
    let t = Instant::now();
    while !out.join("run.json").exists() {
        assert!(
            first.try_wait().unwrap().is_none(),
            "the first run ended early"
        );
        assert!(t.elapsed() < Duration::from_secs(300), "no run.json");
        std::thread::sleep(Duration::from_millis(1));
    }
    for resume in [false, true] {
        run_fails(
            &evolve_args(&p, "SC", Task::Aggregation, &out, resume),
            &["lock", &s(&out)],
        );
    }
    // Another treatment on the same directory is locked out too.
    run_fails(
        &evolve_args(&p, "Fit", Task::Aggregation, &out, true),
        &["lock"],
    );
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first run finished before the second tried: the test proves nothing"
    );
    let o = first.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(
        progress_lines(&text(&o.stderr)).len(),
        pipe.generations as usize
    );
    assert_same(
        &snapshot(&reference),
        &snapshot(&out),
        "the locked-out attempts disturbed the run",
    );
}

#[test]
fn a_lock_held_in_process_keeps_the_binary_out() {
    let dir = Tmp::new("lock-in-process");
    let p = Pipe::small().write(&dir, "p.toml");
    let out = dir.path("run");
    std::fs::create_dir(&out).unwrap();
    let lock = RunLock::take(&out).unwrap();
    let e = RunLock::take(&out).err().expect("the lock is exclusive");
    assert!(e.to_string().contains("lock"), "{e}");
    for resume in [false, true] {
        run_fails(
            &evolve_args(&p, "Fit", Task::ResourceSharing, &out, resume),
            &["lock"],
        );
    }
    assert!(
        snapshot(&out).is_empty(),
        "files written under a held lock: {:?}",
        snapshot(&out).keys().collect::<Vec<_>>()
    );
    drop(lock);
    run_ok(
        &evolve_args(&p, "Fit", Task::ResourceSharing, &out, false),
        None,
    );
    assert_eq!(generation_dirs(&out).len(), 3);
}

// ---------------------------------------------------------------------------------------
// Item 7: progress off a terminal

#[test]
fn progress_is_one_plain_line_per_generation_off_a_terminal() {
    let dir = Tmp::new("progress");
    let pipe = Pipe::small();
    let p = pipe.write(&dir, "p.toml");
    let out = dir.path("run");
    let o = run_ok(&evolve_args(&p, "SC", Task::Aggregation, &out, false), None);
    let stderr = text(&o.stderr);
    assert!(
        !stderr.contains('\r') && !stderr.contains('\x1b'),
        "terminal control characters off a terminal: {stderr:?}"
    );
    let lines = progress_lines(&stderr);
    assert_eq!(
        lines.len(),
        pipe.generations as usize,
        "one line per generation:\n{stderr}"
    );
    for (g, line) in lines.iter().enumerate() {
        assert!(
            line.contains(&format!("gen {g} ({} of {})", g + 1, pipe.generations)),
            "{line}"
        );
        let gd = out.join(evolve::generation_dir(g as u32));
        let (pop, _, _) = read_parquet(&gd.join("population.parquet"));
        let best = col_f64_req(&pop, "fitness")
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(
            token_after(line, "best fitness"),
            format!("{best:.4}"),
            "{line}"
        );
        let (archive, _, _) = read_parquet(&gd.join("archive.parquet"));
        assert_eq!(
            token_after(line, "archive"),
            rows(&archive).to_string(),
            "{line}"
        );
        let (post, _, _) = read_parquet(&gd.join("post-evaluation.parquet"));
        let post = col_f64_req(&post, "harmonic_mean")[0];
        assert_eq!(token_after(line, "post"), format!("{post:.4}"), "{line}");
    }
    // The stage prints nothing on stdout.
    assert!(o.stdout.is_empty(), "{}", text(&o.stdout));
}

// ---------------------------------------------------------------------------------------
// Item 8: a short evolution improves on the initial population

#[test]
fn a_short_evolution_on_aggregation_beats_the_initial_population() {
    // Fitness-only, 50 individuals × 3 simulations of 600 steps, 15 generations, the best
    // of each generation post-evaluated on 10 fixed conditions. Checked by hand over seeds
    // 1–10: the best post-evaluated fitness of generations 1–14 beat generation 0's in
    // every one (by 0.003 to 0.13); seeds 4 and 6 by about 0.07 and 0.13.
    let dir = Tmp::new("improve");
    for seed in [4, 6] {
        let pipe = Pipe {
            seed,
            generations: 15,
            population: 50,
            sims: 3,
            steps: 600,
            post_sims: 10,
            traces: "none",
            ..Pipe::small()
        };
        let spec = pipe.spec(Task::Aggregation, "Fit");
        let out = dir.path(&format!("seed-{seed}"));
        let summaries = evolve::run(&spec, &out, false, &mut Quiet).unwrap();
        assert_eq!(summaries.len(), 15);
        let initial = summaries[0].post_fitness;
        let later = summaries[1..]
            .iter()
            .map(|s| s.post_fitness)
            .fold(f64::NEG_INFINITY, f64::max);
        let posts: Vec<String> = summaries
            .iter()
            .map(|s| format!("{:.4}", s.post_fitness))
            .collect();
        assert!(
            later > initial,
            "seed {seed}: best post-evaluated fitness {later} of generations 1–14 is not above \
             generation 0's {initial}: {posts:?}"
        );
        // The summaries are the post-evaluation files' values.
        for s in [&summaries[0], &summaries[14]] {
            let (post, _, _) = read_parquet(
                &out.join(evolve::generation_dir(s.generation))
                    .join("post-evaluation.parquet"),
            );
            assert_eq!(col_f64_req(&post, "harmonic_mean"), vec![s.post_fitness]);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Item 4/8: the artefacts of every generation and the manifest

/// Checks every generation directory and the manifest of a complete run.
fn check_artefacts(dir: &Path, spec: &RunSpec, summaries: &[GenerationSummary]) {
    let task = spec.task;
    let n = spec.neat.population as usize;
    let sims = spec.evaluation.sims as usize;
    let measure = spec.treatment.measure.is_some();
    let what = format!("{} {}", task, spec.treatment.name);
    assert_eq!(summaries.len() as u32, spec.generations);
    let mut prev_ids: Vec<u32> = Vec::new();
    let mut prev_archive: Vec<(u32, u32)> = Vec::new(); // (genome id, joined)
    let mut archive_sizes = Vec::new();
    for (g, summary) in (0..spec.generations).zip(summaries) {
        let gd = dir.join(evolve::generation_dir(g));
        let what = format!("{what} gen {g}");
        assert_eq!(summary.generation, g);

        // The files, exactly.
        let mut expected: BTreeSet<&str> = [
            "population.parquet",
            "genomes.parquet",
            "champion.json",
            "post-evaluation.parquet",
            "post-evaluation-traces.parquet",
        ]
        .into();
        if spec.traces.keeps(g) {
            expected.insert("traces.parquet");
        }
        if measure {
            expected.extend([
                "characterisations.parquet",
                "distances.parquet",
                "archive.parquet",
            ]);
        }
        let found: BTreeSet<String> = std::fs::read_dir(&gd)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        let expected: BTreeSet<String> = expected.into_iter().map(String::from).collect();
        assert_eq!(found, expected, "{what}: files");

        // Population: one row per individual, by the schema.
        let (pop, schema, _) = read_parquet(&gd.join("population.parquet"));
        assert_eq!(
            fields(&schema),
            fields(&evolve::population_schema()),
            "{what}"
        );
        assert_eq!(rows(&pop), n, "{what}: one row per individual");
        assert!(col_u32_req(&pop, "generation").iter().all(|&x| x == g));
        let ids = col_u32_req(&pop, "genome_id");
        assert_eq!(
            ids.iter().collect::<BTreeSet<_>>().len(),
            n,
            "{what}: ids unique"
        );
        assert!(
            ids.iter().all(|id| !prev_ids.contains(id)),
            "{what}: fresh ids"
        );
        let origin = col_str(&pop, "origin");
        let parent = col_u32(&pop, "parent");
        let mate = col_u32(&pop, "mate");
        for i in 0..n {
            if g == 0 {
                assert!(origin[i].is_none() && parent[i].is_none() && mate[i].is_none());
            } else {
                assert!(origin[i].is_some(), "{what}: origin of a child");
                let p = parent[i].expect("a child has a parent");
                assert!(
                    prev_ids.contains(&p),
                    "{what}: parent {p} not in the last generation"
                );
                if let Some(m) = mate[i] {
                    assert!(prev_ids.contains(&m), "{what}: mate {m}");
                }
            }
        }
        let fitness_sims = col_list_f64(&pop, "fitness_sims");
        let fitness = col_f64_req(&pop, "fitness");
        for i in 0..n {
            assert_eq!(fitness_sims[i].len(), sims, "{what}");
            assert!(fitness_sims[i].iter().all(|f| (0.0..=1.0).contains(f)));
            assert!(
                close(fitness[i], harmonic(&fitness_sims[i])),
                "{what}: fitness {} is not the floored harmonic mean of {:?}",
                fitness[i],
                fitness_sims[i]
            );
        }
        let novelty = col_f64(&pop, "novelty");
        let score = col_f64_req(&pop, "score");
        if measure {
            assert!(
                novelty
                    .iter()
                    .all(|v| v.is_some_and(|v| v.is_finite() && v >= 0.0))
            );
            assert!(
                score.iter().all(|v| (0.0..=1.0).contains(v)),
                "{what}: {score:?}"
            );
        } else {
            assert!(
                novelty.iter().all(Option::is_none),
                "{what}: novelty of fitness-only"
            );
            assert_eq!(score, fitness, "{what}: fitness-only score");
        }

        // Genomes, in population order, valid for the task.
        let (genomes, schema, _) = read_parquet(&gd.join("genomes.parquet"));
        assert_eq!(fields(&schema), fields(&evolve::genomes_schema()));
        assert_eq!(col_u32_req(&genomes, "genome_id"), ids, "{what}");
        let texts: Vec<String> = col_str(&genomes, "genome")
            .into_iter()
            .map(Option::unwrap)
            .collect();
        for (id, t) in ids.iter().zip(&texts) {
            let gnm = Genome::from_json(t, &format!("genome {id}")).unwrap();
            gnm.validate(task, &format!("genome {id}")).unwrap();
        }

        // The champion: the highest fitness, first on ties.
        let best = (0..n).fold(0, |b, i| if fitness[i] > fitness[b] { i } else { b });
        assert_eq!(summary.best_fitness, fitness[best], "{what}");
        let champion = std::fs::read_to_string(gd.join("champion.json")).unwrap();
        assert_eq!(champion.trim_end(), texts[best], "{what}: champion.json");
        Genome::from_json(&champion, "champion.json")
            .unwrap()
            .validate(task, "champion.json")
            .unwrap();

        // Its post-evaluation, and the traces of it.
        let (post, schema, _) = read_parquet(&gd.join("post-evaluation.parquet"));
        assert_eq!(fields(&schema), fields(&evolve::post_schema()));
        assert_eq!(rows(&post), 1);
        assert_eq!(col_u32_req(&post, "genome_id"), vec![ids[best]]);
        let post_sims = &col_list_f64(&post, "fitness_sims")[0];
        assert_eq!(post_sims.len(), spec.evaluation.post_sims as usize);
        let hm = col_f64_req(&post, "harmonic_mean")[0];
        let am = col_f64_req(&post, "arithmetic_mean")[0];
        assert!(close(hm, harmonic(post_sims)), "{what}");
        assert!(close(
            am,
            post_sims.iter().sum::<f64>() / post_sims.len() as f64
        ));
        assert_eq!(summary.post_fitness, hm);
        let tr = TraceReader::open(&gd.join("post-evaluation-traces.parquet")).unwrap();
        assert_eq!(tr.num_row_groups(), post_sims.len(), "{what}");
        for (k, f) in post_sims.iter().enumerate() {
            let b = tr.read_row_group(k).unwrap();
            assert_eq!(b.individual[0], ids[best]);
            assert_eq!(
                swarmtrace::sim::fitness::fitness(task, &b),
                *f,
                "{what}: post-evaluation sim {k}"
            );
        }

        // The population's traces where kept: one row group per (individual, simulation).
        if spec.traces.keeps(g) {
            let tr = TraceReader::open(&gd.join("traces.parquet")).unwrap();
            assert_eq!(tr.num_row_groups(), n * sims, "{what}: traces");
            for (i, fs) in fitness_sims.iter().enumerate() {
                for (k, f) in fs.iter().enumerate() {
                    let b = tr.read_row_group(i * sims + k).unwrap();
                    assert_eq!((b.individual[0], b.sim[0]), (ids[i], k as u32), "{what}");
                    assert_eq!(
                        swarmtrace::sim::fitness::fitness(task, &b),
                        *f,
                        "{what}: sim {i}/{k}"
                    );
                }
            }
        }

        if measure {
            // Characterisations (state counts here).
            let (chars, _, kv) = read_parquet(&gd.join("characterisations.parquet"));
            let mut maps: BTreeMap<u32, Vec<(u32, f64)>> = BTreeMap::new();
            for ((i, st), c) in col_u32_req(&chars, "individual")
                .into_iter()
                .zip(col_u32_req(&chars, "state"))
                .zip(col_f64_req(&chars, "count"))
            {
                assert!(ids.contains(&i), "{what}: characterisation of {i}");
                maps.entry(i).or_default().push((st, c));
            }
            assert!(!kv.is_empty(), "{what}: characterisation metadata");
            let pop_maps: Vec<StateCounts> = ids
                .iter()
                .map(|id| StateCounts {
                    states: maps.get(id).cloned().unwrap_or_default(),
                })
                .collect();

            // Distances: population × (population + archive before the update).
            let (dist, schema, kv) = read_parquet(&gd.join("distances.parquet"));
            assert_eq!(
                fields(&schema),
                fields(&swarmtrace::distance::batch::distances_schema())
            );
            let cols = n + prev_archive.len();
            assert_eq!(rows(&dist), n * cols, "{what}: distance cells");
            let r = col_u32_req(&dist, "row");
            let c = col_u32_req(&dist, "col");
            for (x, (&ri, &ci)) in r.iter().zip(&c).enumerate() {
                assert_eq!((ri as usize, ci as usize), (x / cols, x % cols), "{what}");
            }
            let d = col_f64_req(&dist, "distance");
            let meta: Value = serde_json::from_str(&kv["swarmtrace.distances"]).unwrap();
            let col_ids: Vec<u32> = ids
                .iter()
                .copied()
                .chain(prev_archive.iter().map(|a| a.0))
                .collect();
            assert_eq!(
                meta["col_individuals"],
                serde_json::json!(col_ids),
                "{what}"
            );
            // The population block is the Bray-Curtis matrix of the stored counts.
            let block = swarmtrace::distance::state_count_matrix(&pop_maps, &[]);
            for i in 0..n {
                assert_eq!(
                    &d[i * cols..i * cols + n],
                    &block[i * n..(i + 1) * n],
                    "{what}: row {i}"
                );
            }
            // Novelty: the mean of the k smallest distances to the others.
            let k = spec.novelty.k as usize;
            let mut nov = Vec::new();
            for i in 0..n {
                let mut row: Vec<f64> = (0..cols)
                    .filter(|&j| j != i)
                    .map(|j| d[i * cols + j])
                    .collect();
                row.sort_by(f64::total_cmp);
                row.truncate(k);
                let v = row.iter().sum::<f64>() / row.len() as f64;
                assert!(
                    close(novelty[i].unwrap(), v),
                    "{what}: novelty of {i}: {} vs {v}",
                    novelty[i].unwrap()
                );
                nov.push(v);
            }
            // Score: (1 − ρ)·norm(fitness) + ρ·norm(novelty).
            let norm = |v: &[f64]| -> Vec<f64> {
                let (lo, hi) = v
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                        (a.min(x), b.max(x))
                    });
                v.iter()
                    .map(|&x| if hi > lo { (x - lo) / (hi - lo) } else { 0.0 })
                    .collect()
            };
            let (nf, nn) = (norm(&fitness), norm(&nov));
            let rho = spec.novelty.rho;
            for i in 0..n {
                let want = (1.0 - rho) * nf[i] + rho * nn[i];
                assert!(
                    (score[i] - want).abs() <= 1e-9,
                    "{what}: score of {i}: {} vs {want}",
                    score[i]
                );
            }

            // Archive after the update: bounded, old members kept in order or evicted,
            // new ones from this generation.
            let (arch, schema, _) = read_parquet(&gd.join("archive.parquet"));
            assert_eq!(fields(&schema), fields(&evolve::archive_schema()));
            let pos = col_u32_req(&arch, "position");
            assert_eq!(pos, (0..pos.len() as u32).collect::<Vec<_>>());
            let members: Vec<(u32, u32)> = col_u32_req(&arch, "genome_id")
                .into_iter()
                .zip(col_u32_req(&arch, "joined"))
                .collect();
            assert!(members.len() <= spec.novelty.archive_max as usize, "{what}");
            for m in &members {
                if m.1 == g {
                    assert!(ids.contains(&m.0), "{what}: new member {m:?}");
                } else {
                    assert!(m.1 < g && prev_archive.contains(m), "{what}: member {m:?}");
                }
            }
            assert_eq!(summary.archive, members.len());
            archive_sizes.push(members.len());
            prev_archive = members;
        } else {
            assert_eq!(summary.archive, 0);
        }
        prev_ids = ids;
    }
    if measure {
        assert!(
            archive_sizes.iter().any(|&a| a > 0),
            "{what}: the archive never grew: {archive_sizes:?}"
        );
    }

    // The manifest: every file but .lock, state.json and manifest.json, with its hash.
    let manifest = read_json(&dir.join("manifest.json"));
    let run_json = read_json(&dir.join("run.json"));
    assert_eq!(manifest["run_spec_hash"], run_json["spec_hash"]);
    assert_eq!(manifest["generations_complete"], spec.generations);
    assert_eq!(run_json["spec_hash"].as_str(), Some(spec.hash().as_str()));
    let entries = manifest["artefacts"].as_array().unwrap();
    let listed: Vec<String> = entries
        .iter()
        .map(|e| e["path"].as_str().unwrap().to_string())
        .collect();
    let mut sorted = listed.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(listed, sorted, "{what}: manifest sorted by path, each once");
    let on_disk: Vec<String> = snapshot(dir)
        .into_iter()
        .filter(|(p, b)| b.is_some() && p != "state.json" && p != "manifest.json")
        .map(|(p, _)| p)
        .collect();
    assert_eq!(listed, on_disk, "{what}: manifest vs files on disk");
    for e in entries {
        let path = e["path"].as_str().unwrap();
        let bytes = std::fs::read(dir.join(path)).unwrap();
        assert_eq!(
            e["blake3"].as_str().unwrap(),
            blake3::hash(&bytes).to_hex().as_str(),
            "{what}: hash of {path}"
        );
        assert_eq!(e["bytes"].as_u64().unwrap(), bytes.len() as u64, "{path}");
        let kind = e["kind"].as_str().unwrap();
        assert!(!kind.is_empty(), "{path}");
        let gen_of = path
            .strip_prefix("gen-")
            .and_then(|r| r.split('/').next())
            .map(|g| g.parse::<u64>().unwrap());
        assert_eq!(e["generation"].as_u64(), gen_of, "{path}");
        if let Some(file) = path.split('/').nth(1) {
            assert_eq!(
                kind,
                file.trim_end_matches(".parquet").trim_end_matches(".json")
            );
        }
    }
    assert_eq!(
        read_json(&dir.join("state.json"))["next_generation"],
        spec.generations
    );
}

#[test]
fn every_generation_holds_its_artefacts_and_the_manifest_lists_them() {
    let dir = Tmp::new("artefacts");
    // State count on aggregation, with archive evictions (0.5 × 12 joins a generation,
    // at most 8 kept) and traces every other generation.
    let sc = Pipe {
        generations: 4,
        archive_probability: 0.5,
        archive_max: 8,
        ..Pipe::small()
    };
    // Fitness-only on resource sharing, every trace kept.
    let fit = Pipe {
        traces: "all",
        generations: 2,
        ..Pipe::small()
    };
    for (pipe, task, treatment) in [
        (sc, Task::Aggregation, "SC"),
        (fit, Task::ResourceSharing, "Fit"),
    ] {
        let spec = pipe.spec(task, treatment);
        let out = dir.path(&format!("{task}-{treatment}"));
        let summaries = evolve::run(&spec, &out, false, &mut Quiet).unwrap();
        check_artefacts(&out, &spec, &summaries);
    }
}

// ---------------------------------------------------------------------------------------
// Item 10: bad input

#[test]
fn bad_pipeline_text_is_refused_with_its_position_or_key() {
    let good = Pipe::small().toml();
    let parse = |t: &str| Pipeline::parse(t, Path::new("bad.toml")).map(|_| ());
    assert!(parse(&good).is_ok());

    // A syntax error names its line and column.
    let bad = good.replace("population = 12", "population = = 12");
    let line = bad
        .lines()
        .position(|l| l.starts_with("population"))
        .unwrap()
        + 1;
    let e = parse(&bad).unwrap_err().to_string();
    assert!(
        e.contains("bad.toml") && e.contains(&format!("line {line}")) && e.contains("column 14"),
        "{e}"
    );
    let cases = [
        (
            good.replace("population = 12", "populaton = 12"),
            vec!["populaton"],
        ),
        (good.replace("k = 4", "k = 4\nkk = 1"), vec!["kk"]),
        (
            good.replace("k = 4", "k = 4\nrho = 1.5"),
            vec!["rho", "1.5"],
        ),
        (
            good.replace("k = 4", "k = 4\nrho = -0.1"),
            vec!["rho", "-0.1"],
        ),
        (good.replace("k = 4", "k = 0"), vec!["novelty", "k"]),
        (
            good.replace("population = 12", "population = 1"),
            vec!["population"],
        ),
        (
            good.replace("population = 12", "population = 0"),
            vec!["population"],
        ),
        (
            good.replace("\"state-count\"", "\"states\""),
            vec!["states", "measure"],
        ),
    ];
    for (text, needles) in cases {
        let e = parse(&text).unwrap_err().to_string();
        for n in needles {
            assert!(e.contains("bad.toml") && e.contains(n), "{n}: {e}");
        }
    }
}

#[test]
fn bad_input_fails_cleanly_and_leaves_an_existing_run_intact() {
    let dir = Tmp::new("bad-input");
    let pipe = Pipe {
        generations: 2,
        population: 6,
        ..Pipe::small()
    };
    let p = pipe.write(&dir, "p.toml");
    let existing = dir.path("existing");
    run_ok(
        &evolve_args(&p, "SC", Task::Aggregation, &existing, false),
        None,
    );
    let before = snapshot(&existing);
    let fresh = dir.path("fresh");

    let good = pipe.toml();
    let write = |name: &str, text: String| -> PathBuf {
        let f = dir.path(name);
        std::fs::write(&f, text).unwrap();
        f
    };
    let bad_line = good
        .lines()
        .position(|l| l.starts_with("population"))
        .unwrap()
        + 1;
    let line_mention = format!("line {bad_line}");
    let malformed = write(
        "malformed.toml",
        good.replace("population = 6", "population = = 6"),
    );
    let unknown_key = write(
        "unknown.toml",
        good.replace("population = 6", "populaton = 6"),
    );
    let rho_high = write("rho-high.toml", good.replace("k = 4", "k = 4\nrho = 1.5"));
    let rho_low = write("rho-low.toml", good.replace("k = 4", "k = 4\nrho = -0.5"));
    let k0 = write("k0.toml", good.replace("k = 4", "k = 0"));
    let pop1 = write(
        "pop1.toml",
        good.replace("population = 6", "population = 1"),
    );
    let missing = dir.path("no-such-pipeline.toml");

    // (pipeline, treatment, task, run, mentions)
    type Case<'a> = (PathBuf, &'a str, Option<&'a str>, &'a str, Vec<&'a str>);
    let cases: Vec<Case> = vec![
        (
            malformed.clone(),
            "SC",
            Some("aggregation"),
            "0",
            vec!["malformed.toml", line_mention.as_str(), "column"],
        ),
        (
            unknown_key.clone(),
            "SC",
            Some("aggregation"),
            "0",
            vec!["unknown.toml", "populaton"],
        ),
        (
            p.clone(),
            "XX",
            Some("aggregation"),
            "0",
            vec!["unknown treatment", "XX", "SC", "Fit"],
        ),
        (
            rho_high.clone(),
            "SC",
            Some("aggregation"),
            "0",
            vec!["rho-high.toml", "rho", "1.5"],
        ),
        (
            rho_low.clone(),
            "SC",
            Some("aggregation"),
            "0",
            vec!["rho", "-0.5"],
        ),
        (
            k0.clone(),
            "SC",
            Some("aggregation"),
            "0",
            vec!["k0.toml", "k"],
        ),
        (
            pop1.clone(),
            "SC",
            Some("aggregation"),
            "0",
            vec!["pop1.toml", "population"],
        ),
        (
            p.clone(),
            "SC",
            None,
            "0",
            vec!["--task", "aggregation", "resource-sharing"],
        ),
        (p.clone(), "SC", Some("foraging"), "0", vec!["foraging"]),
        (
            p.clone(),
            "SC",
            Some("aggregation"),
            "7",
            vec!["run 7", "out of range"],
        ),
        (
            missing.clone(),
            "SC",
            Some("aggregation"),
            "0",
            vec!["no-such-pipeline.toml"],
        ),
    ];
    for (pipeline, treatment, task, run, mentions) in &cases {
        for out in [&existing, &fresh] {
            for resume in [false, true] {
                let mut args: Vec<String> = vec![
                    "evolve".into(),
                    "--pipeline".into(),
                    s(pipeline),
                    "--treatment".into(),
                    treatment.to_string(),
                    "--run".into(),
                    run.to_string(),
                    "--out".into(),
                    s(out),
                ];
                if let Some(t) = task {
                    args.extend(["--task".into(), t.to_string()]);
                }
                if resume {
                    args.push("--resume".into());
                }
                run_fails(&args, mentions);
                assert_same(&before, &snapshot(&existing), &format!("after {args:?}"));
                assert!(!fresh.exists(), "{args:?} created {}", fresh.display());
            }
        }
    }

    // The same pipeline again without --resume: refused, pointing at --resume.
    run_fails(
        &evolve_args(&p, "SC", Task::Aggregation, &existing, false),
        &["--resume"],
    );
    assert_same(&before, &snapshot(&existing), "rerun without --resume");

    // Another pipeline (another seed) on the run, with or without --resume.
    let other = Pipe {
        seed: pipe.seed + 1,
        ..pipe.clone()
    }
    .write(&dir, "other-seed.toml");
    for resume in [false, true] {
        run_fails(
            &evolve_args(&other, "SC", Task::Aggregation, &existing, resume),
            &["another pipeline", &s(&existing)],
        );
        assert_same(&before, &snapshot(&existing), "another pipeline's run");
    }
    // Another treatment of the same pipeline is another run too.
    run_fails(
        &evolve_args(&p, "Fit", Task::Aggregation, &existing, true),
        &["another"],
    );
    assert_same(&before, &snapshot(&existing), "another treatment");

    // --resume on a directory that is not a run.
    let not_run = dir.path("not-a-run");
    std::fs::create_dir_all(not_run.join("sub")).unwrap();
    std::fs::write(not_run.join("notes.txt"), b"my notes").unwrap();
    std::fs::write(not_run.join("sub/data.csv"), b"1,2\n").unwrap();
    let not_run_before = snapshot(&not_run);
    run_fails(
        &evolve_args(&p, "SC", Task::Aggregation, &not_run, true),
        &["not a run", &s(&not_run)],
    );
    assert_same(
        &not_run_before,
        &snapshot(&not_run),
        "a directory that is not a run",
    );

    // --out naming a regular file.
    let file = dir.path("plain-file");
    std::fs::write(&file, b"keep me").unwrap();
    for resume in [false, true] {
        run_fails(
            &evolve_args(&p, "SC", Task::Aggregation, &file, resume),
            &["not a directory"],
        );
        assert_eq!(std::fs::read(&file).unwrap(), b"keep me");
    }

    // The run itself is still good: --resume completes nothing and changes nothing.
    run_ok(
        &evolve_args(&p, "SC", Task::Aggregation, &existing, true),
        None,
    );
    assert_same(
        &before,
        &snapshot(&existing),
        "resume after all the refusals",
    );
}

#[test]
fn post_traces_keeps_the_generations_it_names_and_always_the_last() {
    // Issue 33 item 5: the demo keeps fewer post-evaluation traces; the key is honoured,
    // the last generation's are kept whatever it says, and a bad value names the key.
    let dir = Tmp::new("post-traces");
    let p = Pipe {
        generations: 4,
        ..Pipe::small()
    };
    let path = dir.path("p.toml");
    std::fs::write(
        &path,
        p.toml().replace(
            "traces = \"every:2\"",
            "traces = \"none\"\npost_traces = \"every:3\"",
        ),
    )
    .unwrap();
    let out = dir.path("run");
    run_ok(
        &evolve_args(&path, "Fit", Task::Aggregation, &out, false),
        Some("2"),
    );
    let kept: Vec<String> = generation_dirs(&out)
        .into_iter()
        .filter(|g| out.join(g).join("post-evaluation-traces.parquet").is_file())
        .collect();
    assert_eq!(
        kept,
        ["gen-0000", "gen-0003"],
        "kept post-evaluation traces"
    );
    for g in generation_dirs(&out) {
        assert!(
            out.join(&g).join("post-evaluation.parquet").is_file(),
            "{g}"
        );
        assert!(!out.join(&g).join("traces.parquet").exists(), "{g}");
    }
    // `every:3` with 4 generations: 0 and 3 by the rule, and 3 is also the last. With
    // `none`, only the last.
    std::fs::write(
        &path,
        p.toml()
            .replace("traces = \"every:2\"", "post_traces = \"none\""),
    )
    .unwrap();
    let out2 = dir.path("run2");
    run_ok(
        &evolve_args(&path, "Fit", Task::Aggregation, &out2, false),
        Some("2"),
    );
    let kept: Vec<String> = generation_dirs(&out2)
        .into_iter()
        .filter(|g| {
            out2.join(g)
                .join("post-evaluation-traces.parquet")
                .is_file()
        })
        .collect();
    assert_eq!(kept, ["gen-0003"]);
    // The default keeps every generation's, and a pipeline without the key hashes as
    // one that says `all`.
    let a = Pipeline::parse(&p.toml(), Path::new("a.toml")).unwrap();
    let b = Pipeline::parse(
        &p.toml()
            .replace("runs = 2", "runs = 2\npost_traces = \"all\""),
        Path::new("b.toml"),
    )
    .unwrap();
    assert_eq!(a.hash(), b.hash());
    std::fs::write(
        &path,
        p.toml()
            .replace("runs = 2", "runs = 2\npost_traces = \"often\""),
    )
    .unwrap();
    run_fails(
        &evolve_args(&path, "Fit", Task::Aggregation, &dir.path("run3"), false),
        &["post_traces", "often", "every:N"],
    );
}
