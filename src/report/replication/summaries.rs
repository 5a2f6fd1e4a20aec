//! Reading a replication: its index, its pipelines, and one run summary per run of the
//! design, into one [`ExperimentData`] per pipeline.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{INDEX_FILE, read_err};
use crate::characterise::Measure;
use crate::evolve::spec::RunSpec;
use crate::model::task::Task;
use crate::pipeline::{Pipeline, runs};
use crate::report::ReportError;
use crate::report::load::{EvolutionRow, ExperimentData, PostRow, RunData, StateCountRow, short};
use crate::report::summary::{META_KEY, Summary, SummaryMetadata};

/// The contents of [`INDEX_FILE`].
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Index {
    /// Pipeline files, relative to the index file.
    pipelines: Vec<PathBuf>,
    /// Treatments of another replication to report beside this one's (a study that adds
    /// treatments to an existing replication, as the combinations study does).
    #[serde(default)]
    baseline: Option<Baseline>,
}

/// `[baseline]` of an index: another replication's directory (relative to the index
/// file) and the treatments of it that join this one's, task by task.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Baseline {
    /// The other replication's directory.
    dir: PathBuf,
    /// Its treatments to join, in this order, before this replication's own.
    treatments: Vec<String>,
}

/// The first top-level key in which two pipelines differ, leaving out what may differ
/// between a study and its baseline: the name, the treatments and which traces are kept.
fn differing_key(a: &Pipeline, b: &Pipeline) -> Option<String> {
    let strip = |p: &Pipeline| {
        let mut v = serde_json::to_value(p).unwrap_or_default();
        if let Some(m) = v.as_object_mut() {
            for k in ["name", "treatments", "traces", "post_traces"] {
                m.remove(k);
            }
        }
        v
    };
    let (va, vb) = (strip(a), strip(b));
    let (Some(ma), Some(mb)) = (va.as_object(), vb.as_object()) else {
        return (va != vb).then(|| "the pipeline".to_string());
    };
    ma.keys()
        .chain(mb.keys())
        .find(|k| ma.get(*k) != mb.get(*k))
        .cloned()
}

/// Puts the `b.treatments` of the baseline replication `base` before the treatments of
/// each experiment of `experiments` with the same task, refusing a treatment the
/// baseline lacks, a name both have, or a baseline of another seed or run count (its runs
/// would not pair with these).
fn join_baseline(
    index_path: &Path,
    b: &Baseline,
    base: Replication,
    experiments: &mut [ExperimentData],
    files: &mut Vec<SummaryFile>,
) -> Result<(), ReportError> {
    let bad = |what: String| read_err(index_path, format!("`baseline`: {what}"));
    for e in experiments.iter_mut() {
        let tasks: Vec<Task> = e.pipeline.tasks.iter().map(|t| t.task).collect();
        let Some(be) = base
            .experiments
            .iter()
            .find(|x| x.pipeline.tasks.iter().any(|t| tasks.contains(&t.task)))
        else {
            return Err(bad(format!(
                "{} has no experiment of task {}",
                b.dir.display(),
                tasks[0].name()
            )));
        };
        if let Some(key) = differing_key(&be.pipeline, &e.pipeline) {
            return Err(bad(format!(
                "{}'s pipeline differs from this replication's in `{key}`: its runs would \
                 not be comparable with these",
                b.dir.display()
            )));
        }
        if (be.pipeline.seed, be.pipeline.runs) != (e.pipeline.seed, e.pipeline.runs) {
            return Err(bad(format!(
                "{} has seed {} and {} runs, this replication seed {} and {} runs: its runs \
                 do not pair with these",
                b.dir.display(),
                be.pipeline.seed,
                be.pipeline.runs,
                e.pipeline.seed,
                e.pipeline.runs
            )));
        }
        let mut joined = Vec::new();
        let mut runs = Vec::new();
        for name in &b.treatments {
            let t = be
                .pipeline
                .treatments
                .iter()
                .find(|t| &t.name == name)
                .ok_or_else(|| bad(format!("{} has no treatment {name}", b.dir.display())))?;
            if e.pipeline.treatments.iter().any(|x| &x.name == name) {
                return Err(bad(format!("treatment {name} is in both replications")));
            }
            joined.push(t.clone());
            runs.extend(
                be.runs
                    .iter()
                    .filter(|r| &r.treatment == name && tasks.contains(&r.task))
                    .cloned(),
            );
        }
        joined.append(&mut e.pipeline.treatments);
        e.pipeline.treatments = joined;
        runs.append(&mut e.runs);
        e.runs = runs;
    }
    files.extend(
        base.files
            .into_iter()
            .filter(|f| b.treatments.contains(&f.treatment))
            .map(|mut f| {
                f.rel = format!("{}/{}", b.dir.display(), f.rel);
                f
            }),
    );
    Ok(())
}

/// One summary file as found: its place in the design and its provenance.
#[derive(Clone, Debug)]
pub struct SummaryFile {
    /// Path relative to the replication directory.
    pub rel: String,
    /// Task.
    pub task: Task,
    /// Treatment.
    pub treatment: String,
    /// Run index.
    pub run: u32,
    /// blake3 (hex) of the file.
    pub blake3: String,
    /// blake3 of the run's manifest, from the metadata.
    pub manifest_blake3: String,
    /// The golden digest set the summarising binary was built with (its `blake3`).
    pub golden: String,
    /// The software that ran the run.
    pub run_software: String,
    /// Whether the summary covers every generation.
    pub complete: bool,
    /// `None`, or why the summary is left out (a stale pipeline hash).
    pub stale: Option<String>,
}

/// A replication as read: one experiment per pipeline, built from the summaries.
#[derive(Clone, Debug)]
pub struct Replication {
    /// The replication directory.
    pub dir: PathBuf,
    /// One experiment per pipeline of the index, in index order.
    pub experiments: Vec<ExperimentData>,
    /// Every summary file found, in design order.
    pub files: Vec<SummaryFile>,
}

/// Every `*.parquet` file under `dir`, relative, sorted. A subdirectory holding its own
/// [`INDEX_FILE`] is another replication (e.g. `data/replication/resource-sharing-deceptive/`
/// inside `data/replication/`) and is not entered.
fn parquet_files(dir: &Path) -> Vec<String> {
    // Links are followed once each and the depth is bounded (`store::walk`); a tree that
    // cannot be walked holds no summaries the report can use.
    let found = crate::store::walk::files(
        dir,
        |d| !d.join(INDEX_FILE).is_file(),
        |p| p.extension().is_some_and(|x| x == "parquet"),
    )
    .unwrap_or_default();
    let mut out: Vec<String> = found
        .iter()
        .map(|p| {
            let rel = p.strip_prefix(dir).unwrap_or(p);
            rel.to_string_lossy().replace('\\', "/")
        })
        .collect();
    out.sort();
    out
}

/// Reads the index file at `index_path`; its `pipelines` may not be empty.
fn read_index(index_path: &Path) -> Result<Index, ReportError> {
    let text = crate::store::read_text(index_path).map_err(|source| ReportError::Io {
        path: index_path.to_path_buf(),
        source,
    })?;
    let index: Index = toml::from_str(&text).map_err(|e| read_err(index_path, e.to_string()))?;
    if index.pipelines.is_empty() {
        return Err(read_err(index_path, "`pipelines` is empty".into()));
    }
    Ok(index)
}

/// Reads the pipeline file `p` of the index (relative to `dir`), refusing a task that an
/// earlier pipeline already has (`tasks_seen`, updated).
fn read_pipeline(
    dir: &Path,
    index_path: &Path,
    p: &Path,
    tasks_seen: &mut BTreeSet<Task>,
) -> Result<Pipeline, ReportError> {
    let path = dir.join(p);
    let pipeline = Pipeline::read(&path).map_err(|e| {
        read_err(
            index_path,
            format!(
                "`pipelines`: {} (resolved {}): {e}",
                p.display(),
                path.display()
            ),
        )
    })?;
    for plan in &pipeline.tasks {
        if !tasks_seen.insert(plan.task) {
            return Err(read_err(
                index_path,
                format!(
                    "`pipelines`: task {} appears in more than one pipeline; summaries are \
                     kept per task, so each task belongs to one pipeline",
                    plan.task.name()
                ),
            ));
        }
    }
    Ok(pipeline)
}

/// The experiment of one pipeline: every run of its design read from its summary (the
/// summary files found pushed onto `files`, their paths onto `named`).
fn read_experiment(
    dir: &Path,
    pipeline: Pipeline,
    files: &mut Vec<SummaryFile>,
    named: &mut BTreeSet<String>,
) -> Result<ExperimentData, ReportError> {
    let hash = pipeline.hash();
    let mut data = Vec::new();
    for r in runs(&pipeline) {
        let spec = &r.spec;
        let rel = format!(
            "{}/{}/run-{}.parquet",
            spec.task.name(),
            spec.treatment.name,
            spec.run
        );
        named.insert(rel.clone());
        let (file, run) = load_one(dir, &rel, &pipeline, &hash, spec)?;
        if let Some(f) = file {
            files.push(f);
        }
        data.push(run);
    }
    Ok(ExperimentData {
        name: pipeline.name.clone(),
        pipeline_hash: hash,
        software: crate::trace::created_by(),
        manifest_blake3: None,
        pipeline,
        runs: data,
        explorers: Default::default(),
    })
}

/// Reads the replication in `dir`: its index, pipelines and summaries.
pub fn load(dir: &Path) -> Result<Replication, ReportError> {
    let index_path = dir.join(INDEX_FILE);
    let index = read_index(&index_path)?;
    let mut experiments = Vec::new();
    let mut files = Vec::new();
    let mut named = BTreeSet::new();
    let mut tasks_seen = BTreeSet::new();
    for p in &index.pipelines {
        let pipeline = read_pipeline(dir, &index_path, p, &mut tasks_seen)?;
        experiments.push(read_experiment(dir, pipeline, &mut files, &mut named)?);
    }
    if let Some(b) = &index.baseline {
        let base = load(&dir.join(&b.dir))?;
        join_baseline(&index_path, b, base, &mut experiments, &mut files)?;
    }
    let foreign: Vec<String> = parquet_files(dir)
        .into_iter()
        .filter(|f| !named.contains(f))
        .collect();
    if !foreign.is_empty() {
        return Err(ReportError::NotAnExperiment {
            dir: dir.to_path_buf(),
            what: format!(
                "holds Parquet files no pipeline of {INDEX_FILE} names a run for: {}; move \
                 them out, or add their pipeline to {INDEX_FILE}",
                foreign.join(", ")
            ),
        });
    }
    Ok(Replication {
        dir: dir.to_path_buf(),
        experiments,
        files,
    })
}

/// The report's record of a run before its summary is read: nothing read yet.
fn empty_run(rel: &str, spec: &RunSpec) -> RunData {
    RunData {
        rel: rel.to_string(),
        task: spec.task,
        treatment: spec.treatment.name.clone(),
        measure: spec.treatment.measure,
        run: spec.run,
        seed: None,
        software: None,
        expected: spec.generations,
        post: Vec::new(),
        state_counts: Vec::new(),
        evolution: Vec::new(),
        missing: Vec::new(),
    }
}

/// An error in the summary's metadata ([`META_KEY`]).
fn meta_err(path: &Path, what: String) -> ReportError {
    read_err(path, format!("metadata `{META_KEY}`: {what}"))
}

/// Refuses a summary whose metadata names another task, treatment or run than its path.
fn check_place(path: &Path, md: &SummaryMetadata, spec: &RunSpec) -> Result<(), ReportError> {
    let q = |s: &str| format!("\"{s}\"");
    let want = [
        ("task", q(&md.task), q(spec.task.name())),
        ("treatment", q(&md.treatment), q(&spec.treatment.name)),
        ("run", md.run.to_string(), spec.run.to_string()),
    ];
    for (k, have, v) in &want {
        if have != v {
            return Err(meta_err(
                path,
                format!(
                    "`{k}` is {have}, but the file's path says {v}: a summary sits at \
                     <task>/<treatment>/run-<i>.parquet of its own run"
                ),
            ));
        }
    }
    Ok(())
}

/// The summary's state-count rows (a state-count treatment's): each generation's
/// statistics, with the archive size at the generation's start. Null columns are an error.
fn state_count_rows(
    path: &Path,
    s: &Summary,
    spec: &RunSpec,
    pipeline: &Pipeline,
) -> Result<Vec<StateCountRow>, ReportError> {
    let mut out = Vec::new();
    let mut archive_at_start = 0;
    for r in &s.rows {
        let (Some(states), Some(sp), Some(sa)) =
            (r.sc_states, r.sc_shared_population, r.sc_shared_archive)
        else {
            return Err(read_err(
                path,
                format!(
                    "generation {}: the state-count columns are null, but treatment {} is a \
                     state count",
                    r.generation, spec.treatment.name
                ),
            ));
        };
        out.push(StateCountRow {
            individuals: pipeline.neat.population,
            archive: archive_at_start,
            states,
            shared_population: sp,
            shared_archive: sa,
        });
        archive_at_start = r.archive_size.unwrap_or(0);
    }
    Ok(out)
}

/// Reads one run's summary (if it exists) into the report's [`RunData`].
fn load_one(
    dir: &Path,
    rel: &str,
    pipeline: &Pipeline,
    hash: &str,
    spec: &RunSpec,
) -> Result<(Option<SummaryFile>, RunData), ReportError> {
    let path = dir.join(rel);
    let mut run = empty_run(rel, spec);
    if !path.exists() {
        run.missing.push("no summary yet".into());
        return Ok((None, run));
    }
    let s = crate::report::summary::read(&path).map_err(|e| read_err(&path, e.to_string()))?;
    let md = &s.metadata;
    check_place(&path, md, spec)?;
    let bytes = crate::store::read_input(&path, u64::MAX).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    let their_hash = md.pipeline_hash.clone();
    let complete = md.complete;
    let stale = (their_hash != hash).then(|| {
        format!(
            "stale: computed for pipeline hash {}, the pipeline file now has {}; recompute it",
            short(&their_hash),
            short(hash)
        )
    });
    let file = SummaryFile {
        rel: rel.to_string(),
        task: spec.task,
        treatment: spec.treatment.name.clone(),
        run: spec.run,
        blake3: blake3::hash(&bytes).to_hex().to_string(),
        manifest_blake3: md.manifest_blake3.clone(),
        golden: md.golden.blake3.clone(),
        run_software: md.run_software.clone(),
        complete,
        stale: stale.clone(),
    };
    if let Some(why) = stale {
        run.missing.push(why);
        return Ok((Some(file), run));
    }
    if s.rows.len() > spec.generations as usize {
        return Err(meta_err(
            &path,
            format!(
                "{} generations, but the pipeline asks for {}",
                s.rows.len(),
                spec.generations
            ),
        ));
    }
    run.seed = Some(md.seed);
    run.software = Some(md.run_software.clone());
    run.post = s
        .rows
        .iter()
        .map(|r| PostRow {
            genome_id: r.best_genome_id,
            harmonic_mean: r.post_harmonic_mean,
            arithmetic_mean: r.post_arithmetic_mean,
        })
        .collect();
    run.evolution = s
        .rows
        .iter()
        .map(|r| EvolutionRow {
            novelty_min: r.novelty_min,
            novelty_mean: r.novelty_mean,
            novelty_max: r.novelty_max,
            archive_size: r.archive_size,
            species: r.species,
        })
        .collect();
    if matches!(spec.treatment.measure, Some(Measure::StateCount(_))) {
        run.state_counts = state_count_rows(&path, &s, spec, pipeline)?;
    }
    if !complete {
        run.missing.push(format!(
            "partial summary: {} of {} generations",
            s.rows.len(),
            spec.generations
        ));
    }
    Ok((Some(file), run))
}
