//! Issue 38: a treatment's combination of novelty and fitness (`combine`): every method
//! runs end to end (with `report`), its scores recompute from the stored columns alone in
//! Python (`tests/python/combine_check.py`), the result is byte-identical at any thread
//! count and after a kill -9 and a resume, and bad keys are refused naming the key.

mod common;

use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use arrow_array::{Array, Float64Array, UInt32Array};
use common::{Tmp, command, python, root, run_fails, run_ok, text};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

/// Every method, with and without a measure where it applies, and the blend beside them.
const PIPELINE: &str = r#"
name = "combine-test"
seed = 5
runs = 1
traces = "none"

[tasks.aggregation]
generations = 5

[evaluation]
sims = 2
steps = 300
post_sims = 2

[neat]
population = 12

[novelty]
k = 3

[treatments.PMCNS]
measure = "state-count"
combine = "pmcns"
percentile = 0.5
smoothing = 1.0

[treatments.PB]
measure = "average-state"
windows = 10
combine = "progressive-blend"
percentile = 0.75
smoothing = 0.8

[treatments.NSGA]
measure = "state-count"
combine = "nsga2"

[treatments.NSGA-G]
measure = "average-state"
windows = 10
combine = "nsga2"
diversity = "genotypic"

[treatments.NSGA-FG]
measure = "fitness"
combine = "nsga2"
diversity = "genotypic"

[treatments.Random]
measure = "fitness"
combine = "random"

[treatments.Random-SC]
measure = "state-count"
combine = "random"

[treatments.SC]
measure = "state-count"

[treatments.Fit]
measure = "fitness"
"#;

const TREATMENTS: [&str; 9] = [
    "PMCNS",
    "PB",
    "NSGA",
    "NSGA-G",
    "NSGA-FG",
    "Random",
    "Random-SC",
    "SC",
    "Fit",
];

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// Every file under `dir` with its bytes, by relative path.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else if p.file_name().unwrap() != ".lock" {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn assert_same(a: &BTreeMap<String, Vec<u8>>, b: &BTreeMap<String, Vec<u8>>, what: &str) {
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "{what}: files"
    );
    for (k, v) in a {
        assert!(v == &b[k], "{what}: {k} differs");
    }
}

fn run_dir(out: &Path, t: &str) -> PathBuf {
    out.join("aggregation").join(t).join("run-0")
}

/// A population.parquet's batches.
fn population(path: &Path) -> Vec<arrow_array::RecordBatch> {
    let f = std::fs::File::open(path).unwrap();
    ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect()
}

fn f64s(b: &[arrow_array::RecordBatch], name: &str) -> Vec<f64> {
    b.iter()
        .flat_map(|rb| {
            let a = rb.column_by_name(name).unwrap();
            let a = a.as_any().downcast_ref::<Float64Array>().unwrap();
            a.values().to_vec()
        })
        .collect()
}

#[test]
fn every_combination_runs_recomputes_from_its_columns_and_is_thread_count_independent() {
    let dir = Tmp::new("combine");
    let p = dir.path("combine.toml");
    std::fs::write(&p, PIPELINE).unwrap();
    let one = dir.path("j1");
    let two = dir.path("j2");
    run_ok(&["run", &s(&p), "--out", &s(&one), "-q"], Some("1"));
    run_ok(
        &["run", &s(&p), "--out", &s(&two), "-q", "-j", "2"],
        Some("2"),
    );
    assert_same(&snapshot(&one), &snapshot(&two), "-j 1 vs -j 2");
    assert!(
        one.join("report/index.html").exists(),
        "the report is written"
    );

    // The schema of every treatment's population.parquet is the code's.
    let pipeline = swarmtrace::pipeline::Pipeline::read(&p).unwrap();
    for t in &pipeline.treatments {
        let b = population(&run_dir(&one, &t.name).join("gen-0003/population.parquet"));
        let want = swarmtrace::evolve::population_schema_for(&t.combine);
        let names = |s: &arrow_schema::Schema| -> Vec<(String, bool)> {
            s.fields()
                .iter()
                .map(|f| (f.name().clone(), f.is_nullable()))
                .collect()
        };
        assert_eq!(names(&b[0].schema()), names(&want), "{}", t.name);
    }

    // The random baseline's scores are its own stream's draws.
    for t in ["Random", "Random-SC"] {
        for g in 0..5u32 {
            let b = population(&run_dir(&one, t).join(format!("gen-000{g}/population.parquet")));
            let score = f64s(&b, "score");
            let task = swarmtrace::model::task::Task::Aggregation as u64;
            let want = swarmtrace::evolve::combine::random_scores(5, task, 0, g, score.len());
            assert_eq!(score, want, "{t} generation {g}");
        }
    }
    // NSGA-II's species: null exactly where the score is 0 (not kept).
    let b = population(&run_dir(&one, "NSGA").join("gen-0002/population.parquet"));
    let species = b[0].column_by_name("species").unwrap();
    let species = species.as_any().downcast_ref::<UInt32Array>().unwrap();
    let score = f64s(&b, "score");
    for (i, sc) in score.iter().enumerate() {
        assert_eq!(species.is_null(i), *sc == 0.0, "NSGA individual {i}");
    }

    // Python recomputes every score, criterion, front and crowding distance exactly.
    let py = python(&["pyarrow"]);
    let dirs: Vec<String> = TREATMENTS.iter().map(|t| s(&run_dir(&one, t))).collect();
    let o = Command::new(&py)
        .arg(root().join("tests/python/combine_check.py"))
        .args(&dirs)
        .output()
        .unwrap();
    let out = text(&o.stdout);
    println!("{out}");
    assert!(o.status.success(), "{out}\n{}", text(&o.stderr));
    assert_eq!(out.lines().count(), TREATMENTS.len(), "{out}");
    // The runs exercised each branch: individuals below the criterion, offspring NSGA-II
    // did not keep, parents it kept again.
    let field = |t: &str, key: &str| -> u64 {
        let line = out
            .lines()
            .find(|l| l.contains(&format!("/{t}/run-0:")))
            .unwrap();
        let v = line.split(&format!("{key}=")).nth(1).unwrap();
        v.split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(field("PMCNS", "below") > 0, "{out}");
    assert!(field("PB", "below") > 0, "{out}");
    for t in ["NSGA", "NSGA-G", "NSGA-FG"] {
        assert!(
            field(t, "not_kept") > 0 && field(t, "parents_kept") > 0,
            "{out}"
        );
    }
}

/// Kills `evolve` of `treatment` once `gen-0002` is complete, resumes it, and compares
/// with an uninterrupted run: the criterion and NSGA-II's parents travel in state.json.
fn kill_and_resume(treatment: &str) {
    let dir = Tmp::new("combine-resume");
    let p = dir.path("combine.toml");
    std::fs::write(&p, PIPELINE.replace("generations = 5", "generations = 8")).unwrap();
    let args = |out: &Path| -> Vec<String> {
        [
            "evolve",
            "--pipeline",
            &s(&p),
            "--task",
            "aggregation",
            "--treatment",
            treatment,
            "--run",
            "0",
            "--out",
            &s(out),
        ]
        .iter()
        .map(|x| x.to_string())
        .collect()
    };
    let reference = dir.path("reference");
    run_ok(&args(&reference), Some("2"));
    let killed = dir.path("killed");
    let mut child = command(&args(&killed), Some("2"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !killed.join("gen-0002").exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "{treatment}: ended early"
        );
        assert!(
            t.elapsed() < Duration::from_secs(300),
            "{treatment}: timed out"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.signal(), Some(9), "{treatment}: killed part-way");
    assert!(
        !killed.join("gen-0007").exists(),
        "{treatment}: the kill came after the end"
    );
    let mut resume = args(&killed);
    resume.push("--resume".into());
    run_ok(&resume, Some("1"));
    assert_same(
        &snapshot(&reference),
        &snapshot(&killed),
        &format!("{treatment}: resumed vs uninterrupted"),
    );
}

#[test]
fn a_killed_pmcns_run_resumes_to_the_same_bytes() {
    kill_and_resume("PMCNS");
}

#[test]
fn a_killed_nsga2_run_resumes_to_the_same_bytes() {
    kill_and_resume("NSGA-G");
}

#[test]
fn bad_combinations_are_refused_with_the_file_and_key() {
    let dir = Tmp::new("combine-bad");
    let cases = [
        ("combine = \"nsga3\"", "combine"),
        (
            "combine = \"pmcns\"\npercentile = 2\nsmoothing = 0.5",
            "percentile",
        ),
        ("diversity = \"genotypic\"", "diversity"),
        ("combine = \"pmcns\"\npercentile = 0.5", "smoothing"),
    ];
    for (i, (keys, key)) in cases.iter().enumerate() {
        let p = dir.path(&format!("bad-{i}.toml"));
        let text = PIPELINE.replace(
            "[treatments.SC]\nmeasure = \"state-count\"",
            &format!("[treatments.SC]\nmeasure = \"state-count\"\n{keys}"),
        );
        std::fs::write(&p, text).unwrap();
        let out = dir.path(&format!("out-{i}"));
        run_fails(
            &["run", &s(&p), "--out", &s(&out)],
            &[&format!("bad-{i}.toml"), &format!("treatments.SC.{key}")],
        );
    }
}

/// The study's pipeline is the deceptive replication's but for its name and treatments:
/// run i of each of its treatments has the replication's seed, setting, evaluation, NEAT
/// and novelty parameters, generations and post-evaluation (so the same initial population
/// and conditions as run i of Fit, SC and AS-50 there).
#[test]
fn the_study_pipeline_is_the_deceptive_replication_but_for_its_treatments() {
    use swarmtrace::evolve::combine::Combine;
    use swarmtrace::model::task::Task;
    use swarmtrace::pipeline::Pipeline;
    let study =
        Pipeline::read(&root().join("pipelines/combinations/resource-sharing-deceptive.toml"))
            .unwrap();
    let deceptive =
        Pipeline::read(&root().join("pipelines/paper-deceptive/resource-sharing.toml")).unwrap();
    let names: Vec<&str> = study.treatments.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "PMCNS-SC",
            "PMCNS-AS-50",
            "NSGA2-SC",
            "NSGA2-AS-50",
            "Random"
        ]
    );
    assert_eq!(study.runs, 10);
    for t in &study.treatments {
        let method = t.combine.name();
        assert!(t.name.to_lowercase().starts_with(method), "{}", t.name);
        assert!(matches!(
            t.combine,
            Combine::Pmcns(_) | Combine::Nsga2(_) | Combine::Random
        ));
        let same_measure = match t.name.rsplit_once('-').map(|(_, m)| m) {
            Some("SC") => "SC",
            Some("50") => "AS-50",
            _ => "Fit",
        };
        assert_eq!(
            t.measure,
            deceptive.treatment(same_measure).unwrap().measure,
            "{}",
            t.name
        );
        for r in 0..study.runs {
            let a = study.run_spec(Task::ResourceSharing, &t.name, r).unwrap();
            let b = deceptive
                .run_spec(Task::ResourceSharing, same_measure, r)
                .unwrap();
            assert_eq!(
                (a.seed, a.run, a.generations, a.traces, a.post_traces),
                (b.seed, b.run, b.generations, b.traces, b.post_traces)
            );
            assert_eq!(a.evaluation, b.evaluation);
            assert_eq!(
                (a.neat, a.novelty, a.setting),
                (b.neat, b.novelty, b.setting)
            );
        }
    }
}

/// A cut-down copy of the study's pipeline (10 individuals, 3 generations) through
/// `scripts/replicate.sh` (every run summarised) and `report` of its experiment.
#[test]
fn a_cut_down_study_runs_through_the_replication_script_and_the_report() {
    let dir = Tmp::new("combine-study");
    let toml = std::fs::read_to_string(
        root().join("pipelines/combinations/resource-sharing-deceptive.toml"),
    )
    .unwrap()
    .replace("runs = 10", "runs = 1")
    .replace("generations = 250", "generations = 3")
    .replace("sims = 10", "sims = 2")
    .replace("steps = 2500", "steps = 200")
    .replace("post_sims = 50", "post_sims = 2")
    .replace("population = 200", "population = 10");
    let p = dir.path("study.toml");
    std::fs::write(&p, toml).unwrap();
    let (data, out) = (dir.path("data"), dir.path("out"));
    let o = Command::new("bash")
        .arg(root().join("scripts/replicate.sh"))
        .env("SWARMTRACE_BIN", common::BIN)
        .env("REPLICATION_PIPELINES", &p)
        .env("REPLICATION_DATA", &data)
        .env("REPLICATION_OUT", &out)
        .env("REPLICATION_REPORT", "none")
        .env("REPLICATION_MIN_FREE_MB", "0")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        text(&o.stdout),
        text(&o.stderr)
    );
    for t in [
        "PMCNS-SC",
        "PMCNS-AS-50",
        "NSGA2-SC",
        "NSGA2-AS-50",
        "Random",
    ] {
        let summary = data.join(format!("resource-sharing/{t}/run-0.parquet"));
        assert!(summary.exists(), "{t}: no summary");
    }
    let experiment = out.join("resource-sharing");
    let report = dir.path("report");
    run_ok(
        &["report", &s(&experiment), "--out", &s(&report)],
        Some("2"),
    );
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    for t in ["PMCNS-SC", "NSGA2-AS-50", "Random"] {
        assert!(html.contains(t), "the report names {t}");
    }
}
