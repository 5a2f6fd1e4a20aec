//! The explorer of a run (issue 37): one self-contained HTML page that shows the behaviour
//! space novelty search moved in. For every complete generation, a 2-D classical MDS map
//! of the population built from the run's own stored distances ([`mds`]), the archive
//! placed by the same projection, consecutive maps aligned by Procrustes on the archive
//! members they share; behind each point, the robots' paths of its simulations, recorded
//! ([`traj`]) or re-simulated from its genome where its generation's traces were not kept.
//! With an experiment, every treatment's run of one index side by side, and the
//! populations of the generations with kept traces characterised under each pair of
//! measures, with the Spearman agreement of their distances ([`measures`]).
//!
//! The top of the stage layer: reads runs through [`crate::report::load`]'s readers,
//! traces, distances and genomes; changes no artefact. The page ([`page`]) is a function
//! of its inputs: the same run gives the same bytes.

pub mod load;
pub mod mds;
pub mod measures;
pub mod page;
pub mod traj;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use load::{Generation, Run};
use mds::Transform;
use traj::{Paths, Source};

/// What can go wrong while exploring.
#[derive(Debug, thiserror::Error)]
pub enum ExploreError {
    /// An input file is missing, unreadable or not what it should be.
    #[error("{}: {what}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The directory is not a run the explorer can map.
    #[error("{}: {what}", dir.display())]
    NotARun {
        /// The directory.
        dir: PathBuf,
        /// Why.
        what: String,
    },
    /// The experiment or the run asked for is not there.
    #[error("{0}")]
    Experiment(String),
    /// The output is refused.
    #[error(transparent)]
    Output(#[from] crate::store::OutputError),
    /// Writing failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// How much to re-simulate where a generation's traces were not kept.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resimulate {
    /// The `n` fittest and the `n` most novel individuals of each such generation.
    Top(u32),
    /// Every individual (as slow as the run's own simulations).
    All,
}

/// One generation's map.
#[derive(Clone, Debug)]
pub struct GenMap {
    /// The generation.
    pub g: u32,
    /// The MDS of its population.
    pub map: mds::Map,
    /// The alignment onto the previous generation's aligned map (identity for the first,
    /// or when too few archive members are shared).
    pub transform: Transform,
    /// Archive members the alignment was fitted on (0: not aligned).
    pub shared: usize,
    /// The archive members at the start of the generation (the distances' extra
    /// columns), with their raw (unaligned) coordinates.
    pub archive: Vec<(u32, [f64; 2])>,
}

/// A run made ready for the page.
#[derive(Clone, Debug)]
pub struct RunView {
    /// The run as read.
    pub run: Run,
    /// One map per generation (none for fitness-only).
    pub maps: Vec<GenMap>,
    /// The paths of the individuals that have them, by genome id.
    pub paths: BTreeMap<u32, Paths>,
}

/// The maps of every generation of `run`, each aligned onto the one before.
pub fn maps(run: &Run) -> Vec<GenMap> {
    let mut out: Vec<GenMap> = Vec::with_capacity(run.generations.len());
    for gn in &run.generations {
        let Some(d) = &gn.dist else { continue };
        let (n, cols) = (d.meta.rows as usize, d.meta.cols as usize);
        let mut block = vec![0.0; n * n];
        for i in 0..n {
            block[i * n..(i + 1) * n].copy_from_slice(&d.values[i * cols..i * cols + n]);
        }
        let map = mds::classical(&block, n);
        let archive: Vec<(u32, [f64; 2])> = (n..cols)
            .map(|c| {
                let col: Vec<f64> = (0..n).map(|i| d.values[i * cols + c]).collect();
                (d.meta.col_individuals[c], map.project(&col))
            })
            .collect();
        let (transform, shared) = match out.last() {
            Some(prev) => align(prev, &archive),
            None => (Transform::IDENTITY, 0),
        };
        out.push(GenMap {
            g: gn.g,
            map,
            transform,
            shared,
            archive,
        });
    }
    out
}

/// The Procrustes fit of this generation's raw archive coordinates onto the previous
/// generation's aligned ones, over the members both hold.
fn align(prev: &GenMap, archive: &[(u32, [f64; 2])]) -> (Transform, usize) {
    let before: BTreeMap<u32, [f64; 2]> = prev
        .archive
        .iter()
        .map(|&(id, p)| (id, prev.transform.apply(p)))
        .collect();
    let (mut from, mut to) = (Vec::new(), Vec::new());
    for (id, p) in archive {
        if let Some(q) = before.get(id) {
            from.push(*p);
            to.push(*q);
        }
    }
    match mds::procrustes(&from, &to) {
        Some(t) => (t, from.len()),
        None => (Transform::IDENTITY, 0),
    }
}

/// The population rows (indices) of `gn` whose paths are re-simulated under `policy`.
fn chosen(gn: &Generation, policy: Resimulate) -> Vec<usize> {
    let n = gn.pop.len();
    let top = match policy {
        Resimulate::All => return (0..n).collect(),
        Resimulate::Top(k) => k as usize,
    };
    let mut by_fit: Vec<usize> = (0..n).collect();
    by_fit.sort_by(|&a, &b| gn.pop[b].fitness.total_cmp(&gn.pop[a].fitness));
    let mut by_nov: Vec<usize> = (0..n).filter(|&i| gn.pop[i].novelty.is_some()).collect();
    by_nov.sort_by(|&a, &b| {
        let (x, y) = (gn.pop[a].novelty, gn.pop[b].novelty);
        y.unwrap_or(0.0).total_cmp(&x.unwrap_or(0.0))
    });
    let mut rows: Vec<usize> = by_fit.into_iter().take(top).collect();
    rows.extend(by_nov.into_iter().take(top));
    rows.sort_unstable();
    rows.dedup();
    rows
}

/// The paths of `run`: every individual of the generations with kept traces, and those
/// `policy` picks in the others, re-simulated.
pub fn paths(run: &Run, policy: Resimulate) -> Result<BTreeMap<u32, Paths>, ExploreError> {
    let mut out = BTreeMap::new();
    for gn in &run.generations {
        let ids: Vec<u32> = gn.pop.iter().map(|i| i.id).collect();
        let got = match &gn.traces {
            Some(t) => {
                let all: Vec<usize> = (0..ids.len()).collect();
                traj::recorded(t, &run.spec, gn.g, &ids, &all)?
            }
            None => {
                let rows = chosen(gn, policy);
                let want: Vec<u32> = rows.iter().map(|&i| ids[i]).collect();
                let gd = run.dir.join(crate::evolve::generation_dir(gn.g));
                let genomes = traj::genomes(&gd, &want)?;
                traj::resimulated(&run.spec, gn.g, &want, &genomes)
            }
        };
        for p in got {
            out.insert(p.id, p);
        }
    }
    Ok(out)
}

/// Reads `dir` and makes its maps and paths.
pub fn view(dir: &Path, policy: Resimulate) -> Result<RunView, ExploreError> {
    let run = load::read_run(dir)?;
    let maps = maps(&run);
    let paths = paths(&run, policy)?;
    Ok(RunView { run, maps, paths })
}

/// What an explorer run wrote.
#[derive(Clone, Debug)]
pub struct ExploreReport {
    /// The page.
    pub index: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
    /// Generations mapped (over all runs of the page).
    pub generations: usize,
    /// Individuals with recorded paths.
    pub recorded: usize,
    /// Individuals with re-simulated paths.
    pub resimulated: usize,
}

/// The mark of an explorer directory (beside `index.html`).
pub const EXPLORE_MARK: &str = "explore.json";

/// Whether `dir` holds an explorer and nothing else.
fn is_explore_dir(dir: &Path) -> bool {
    dir.join(EXPLORE_MARK).is_file()
        && crate::store::output::entries(dir)
            .is_ok_and(|names| names.iter().all(|n| n == "index.html" || n == EXPLORE_MARK))
}

/// The explorer of a run directory: refuses an output inside the run or inside another
/// command's directory, writes `out/index.html` and its mark.
pub fn explore_run(
    dir: &Path,
    out: &Path,
    policy: Resimulate,
) -> Result<ExploreReport, ExploreError> {
    check_out(out, &[dir], None)?;
    let run = load::read_run(dir)?;
    if run.spec.treatment.measure.is_none() && run.spec.treatment.external.is_none() {
        return Err(ExploreError::NotARun {
            dir: dir.to_path_buf(),
            what: format!(
                "treatment {} is fitness-only: it stores no distance matrices to map (explore a \
                 novelty treatment's run, or the experiment with --experiment, which maps this \
                 run's kept traces under the novelty measures)",
                run.spec.treatment.name
            ),
        });
    }
    let v = RunView {
        maps: maps(&run),
        paths: paths(&run, policy)?,
        run,
    };
    let title = run_label(&v.run);
    let html = page::page(&title, std::slice::from_ref(&v), None);
    write(out, &html, &[&v])
}

/// `task/treatment/run-i` of a run.
pub fn run_label(run: &Run) -> String {
    format!(
        "{} / {} / run {}",
        run.spec.task.name(),
        run.spec.treatment.name,
        run.spec.run
    )
}

/// Checks the output directory.
fn check_out(out: &Path, inputs: &[&Path], allowed: Option<&Path>) -> Result<(), ExploreError> {
    crate::store::check_output_dir(
        out,
        inputs,
        allowed,
        &[],
        "an explorer directory (index.html and explore.json)",
        is_explore_dir,
    )?;
    Ok(())
}

/// Writes the page and the mark.
fn write(out: &Path, html: &str, views: &[&RunView]) -> Result<ExploreReport, ExploreError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ExploreError::Io { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let runs: Vec<String> = views.iter().map(|v| run_label(&v.run)).collect();
    let mark = serde_json::json!({
        "runs": runs,
        "software": crate::trace::created_by(),
        "what": "swarmtrace explore",
    });
    let mark_path = out.join(EXPLORE_MARK);
    crate::store::write_atomic(&mark_path, format!("{mark:#}\n").as_bytes())
        .map_err(io(&mark_path))?;
    let index = out.join("index.html");
    crate::store::write_atomic(&index, html.as_bytes()).map_err(io(&index))?;
    let count = |s: Source| {
        views
            .iter()
            .flat_map(|v| v.paths.values())
            .filter(|p| p.source == s)
            .count()
    };
    Ok(ExploreReport {
        index,
        bytes: html.len() as u64,
        generations: views.iter().map(|v| v.maps.len()).sum(),
        recorded: count(Source::Recorded),
        resimulated: count(Source::Resimulated),
    })
}

/// Where `--experiment EXP --task T --run I` writes by default:
/// `EXP/explore/<task>/run-<i>` (the experiment report links it).
pub fn default_experiment_out(exp: &Path, task: crate::model::task::Task, run: u32) -> PathBuf {
    exp.join(crate::store::layout::explorer_rel(task.name(), run))
}

/// The explorer of every treatment's run `index` of `task` in the experiment `exp`, side
/// by side, with the measures compared on the populations of the generations with kept
/// traces.
pub fn explore_experiment(
    exp: &Path,
    task: crate::model::task::Task,
    index: u32,
    out: &Path,
    policy: Resimulate,
) -> Result<ExploreReport, ExploreError> {
    let default = default_experiment_out(exp, task, index);
    check_out(out, &[exp], Some(&default))?;
    let pipeline_path = exp.join("pipeline.toml");
    if !exp.join("experiment.json").is_file() || !pipeline_path.is_file() {
        return Err(ExploreError::Experiment(format!(
            "{}: not an experiment directory (no experiment.json and pipeline.toml; made by `swarmtrace run`)",
            exp.display()
        )));
    }
    let pipeline = crate::pipeline::Pipeline::read(&pipeline_path)
        .map_err(|e| ExploreError::Experiment(format!("{}: {e}", pipeline_path.display())))?;
    let mut dirs = Vec::new();
    for r in crate::pipeline::runs(&pipeline) {
        if r.spec.task == task && r.spec.run == index {
            dirs.push(exp.join(&r.rel));
        }
    }
    if dirs.is_empty() {
        return Err(ExploreError::Experiment(format!(
            "{}: the pipeline has no run {index} of task {}",
            exp.display(),
            task.name()
        )));
    }
    let mut views = Vec::new();
    for d in &dirs {
        views.push(view(d, policy)?);
    }
    let cmp = measures::compare(&views, Some(&pipeline))?;
    let title = format!("{} / run {index}: {} treatments", task.name(), views.len());
    let html = page::page(&title, &views, Some(&cmp));
    let refs: Vec<&RunView> = views.iter().collect();
    write(out, &html, &refs)
}
