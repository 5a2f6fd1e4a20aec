//! The report of a replication from its run summaries alone (issue 12): `swarmtrace
//! report data/replication --out docs/replication/`.
//!
//! A replication directory holds one run summary per completed run
//! (`<task>/<treatment>/run-<i>.parquet`, written by `swarmtrace summarise`) and an index,
//! [`INDEX_FILE`], naming the pipeline files whose runs they summarise (paths relative to
//! the index):
//!
//! ```toml
//! pipelines = ["../../pipelines/paper/resource-sharing.toml", "../../pipelines/paper/aggregation.toml"]
//! ```
//!
//! The pipelines give the design (tasks, generations, treatments, runs); the summaries give
//! every number. No trace, genome or run directory is read. A summary whose pipeline hash is
//! not the pipeline file's is *stale* (the pipeline changed after the run): it is listed and
//! left out of the numbers. A summary no pipeline names, or one whose metadata contradicts
//! its path, is refused.
//!
//! [`write_replication_report`] writes into the output directory: the paper's Figure 2 per
//! task (`figure2-<task>.svg`, boxplots at the paper's generations), the fitness curves
//! (`curves-<task>.svg`), the Figure 3 state-count curves (`figure3-<task>-<treatment>.svg`),
//! the report's CSV files ([`super::csv::CSV_NAMES`], every task in one file) plus
//! `claims.csv` and `summaries.csv`, and `tables.md` with every Markdown table. When the
//! Markdown file beside the output directory (`docs/replication.md` for
//! `docs/replication/`) exists, each block in it between `<!-- report:NAME -->` and
//! `<!-- /report:NAME -->` is replaced with the table of that name, so that the document's
//! tables are always what the summaries say.
//!
//! The paper's claims (a)–(g) are checked by fixed rules ([`claims`]): each gets the
//! evidence (n, medians, Mann-Whitney p-values, counts) and a verdict, *not yet testable*
//! while a treatment it needs has too few runs for a Mann-Whitney test at these sample sizes
//! to reach p < 0.05 even with complete separation (4 runs each, with this test). Beside
//! each verdict stand two robustness readings (issue 31 item 5): the verdict with every
//! between-treatment test a paired Wilcoxon signed-rank test over run indices (run i of
//! every treatment starts from the same initial population), and the verdict reading the
//! champions' arithmetic post-evaluation mean instead of the harmonic one.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::ReportError;
use super::analysis::{ALPHA, Analysis, PostStatistic, TaskAnalysis, analyse, analyse_with};
use super::csv::{CSV_NAMES, csv_files};
use super::html::{boxplot_svg, curve_svg, fmt_p, state_count_svg, task_title};
use super::load::{ExperimentData, PostRow, RunData, StateCountRow, short};
use super::stats::{Summary, mann_whitney_u, wilcoxon_signed_rank};
use super::svg::standalone;
use crate::characterise::Measure;
use crate::model::task::Task;
use crate::pipeline::{Pipeline, runs};

/// The index file of a replication directory.
pub const INDEX_FILE: &str = "replication.toml";

/// The contents of [`INDEX_FILE`].
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Index {
    /// Pipeline files, relative to the index file.
    pipelines: Vec<PathBuf>,
}

/// Whether `dir` is a replication directory (it holds [`INDEX_FILE`]).
pub fn is_replication(dir: &Path) -> bool {
    dir.join(INDEX_FILE).is_file()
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

fn read_err(path: &Path, what: String) -> ReportError {
    ReportError::Read {
        path: path.to_path_buf(),
        what,
    }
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

/// Reads the replication in `dir`: its index, pipelines and summaries.
pub fn load(dir: &Path) -> Result<Replication, ReportError> {
    let index_path = dir.join(INDEX_FILE);
    let text = crate::store::read_text(&index_path).map_err(|source| ReportError::Io {
        path: index_path.clone(),
        source,
    })?;
    let index: Index = toml::from_str(&text).map_err(|e| read_err(&index_path, e.to_string()))?;
    if index.pipelines.is_empty() {
        return Err(read_err(&index_path, "`pipelines` is empty".into()));
    }
    let mut experiments = Vec::new();
    let mut files = Vec::new();
    let mut named = BTreeSet::new();
    let mut tasks_seen = BTreeSet::new();
    for p in &index.pipelines {
        let path = dir.join(p);
        let pipeline = Pipeline::read(&path).map_err(|e| {
            read_err(
                &index_path,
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
                    &index_path,
                    format!(
                        "`pipelines`: task {} appears in more than one pipeline; summaries are \
                         kept per task, so each task belongs to one pipeline",
                        plan.task.name()
                    ),
                ));
            }
        }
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
        experiments.push(ExperimentData {
            name: pipeline.name.clone(),
            pipeline_hash: hash,
            software: crate::trace::created_by(),
            manifest_blake3: None,
            pipeline,
            runs: data,
        });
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

/// Reads one run's summary (if it exists) into the report's [`RunData`].
fn load_one(
    dir: &Path,
    rel: &str,
    pipeline: &Pipeline,
    hash: &str,
    spec: &crate::evolve::spec::RunSpec,
) -> Result<(Option<SummaryFile>, RunData), ReportError> {
    let path = dir.join(rel);
    let mut run = RunData {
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
        missing: Vec::new(),
    };
    if !path.exists() {
        run.missing.push("no summary yet".into());
        return Ok((None, run));
    }
    let s = crate::report::summary::read(&path).map_err(|e| read_err(&path, e.to_string()))?;
    let md = &s.metadata;
    let bad = |what: String| {
        read_err(
            &path,
            format!("metadata `{}`: {what}", crate::report::summary::META_KEY),
        )
    };
    let q = |s: &str| format!("\"{s}\"");
    let want = [
        ("task", q(&md.task), q(spec.task.name())),
        ("treatment", q(&md.treatment), q(&spec.treatment.name)),
        ("run", md.run.to_string(), spec.run.to_string()),
    ];
    for (k, have, v) in &want {
        if have != v {
            return Err(bad(format!(
                "`{k}` is {have}, but the file's path says {v}: a summary sits at \
                 <task>/<treatment>/run-<i>.parquet of its own run"
            )));
        }
    }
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
        return Err(bad(format!(
            "{} generations, but the pipeline asks for {}",
            s.rows.len(),
            spec.generations
        )));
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
    if matches!(spec.treatment.measure, Some(Measure::StateCount(_))) {
        let mut archive_at_start = 0;
        for r in &s.rows {
            let (Some(states), Some(sp), Some(sa)) =
                (r.sc_states, r.sc_shared_population, r.sc_shared_archive)
            else {
                return Err(read_err(
                    &path,
                    format!(
                        "generation {}: the state-count columns are null, but treatment {} is a \
                         state count",
                        r.generation, spec.treatment.name
                    ),
                ));
            };
            run.state_counts.push(StateCountRow {
                individuals: pipeline.neat.population,
                archive: archive_at_start,
                states,
                shared_population: sp,
                shared_archive: sa,
            });
            archive_at_start = r.archive_size.unwrap_or(0);
        }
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

/// A verdict on one of the paper's claims.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The summaries agree with the claim.
    Replicated,
    /// The summaries contradict it.
    NotReplicated,
    /// A treatment it needs has too few runs.
    NotYetTestable,
}

impl Verdict {
    /// Its words in the tables.
    pub fn words(self) -> &'static str {
        match self {
            Verdict::Replicated => "replicated",
            Verdict::NotReplicated => "not replicated",
            Verdict::NotYetTestable => "not yet testable",
        }
    }
}

/// One of the paper's claims, checked.
#[derive(Clone, Debug)]
pub struct Claim {
    /// Its label: `a` … `g`, with the task for claims checked per task.
    pub id: String,
    /// The claim, as the paper makes it.
    pub claim: String,
    /// The rule applied.
    pub rule: String,
    /// The numbers the verdict rests on.
    pub evidence: String,
    /// The verdict.
    pub verdict: Verdict,
    /// The verdict with every between-treatment test a paired Wilcoxon signed-rank test
    /// over run indices (run i of every treatment starts from the same population), where
    /// the claim rests on such tests.
    pub paired: Option<Verdict>,
    /// The verdict reading the champions' arithmetic post-evaluation mean instead of the
    /// harmonic one, where the claim reads post-evaluated fitness.
    pub arithmetic: Option<Verdict>,
}

/// Runs per treatment a claim needs before it is testable: the smallest n for which the
/// two-sided Mann-Whitney test of [`mann_whitney_u`] can reach p < [`ALPHA`] between two
/// samples of n runs (complete separation). It is 4.
pub fn min_runs() -> usize {
    (1..=20)
        .find(|&n| separable(n, n))
        .expect("some n below 20 separates")
}

/// Whether samples of `na` and `nb` values can differ at p < [`ALPHA`] at all.
pub fn separable(na: usize, nb: usize) -> bool {
    super::stats::smallest_p(na, nb) < ALPHA
}

/// A task's numbers at one sampled generation, by treatment name.
struct At<'a> {
    t: &'a TaskAnalysis,
    k: usize,
    /// Tests pair the runs by index (Wilcoxon signed-rank) rather than compare the two
    /// samples (Mann-Whitney).
    paired: bool,
}

/// The outcome of one between-treatment test.
struct PairResult {
    p: f64,
    /// Whether the first treatment is the higher one.
    a_higher: bool,
}

impl<'a> At<'a> {
    fn new(t: &'a TaskAnalysis, g: u32, paired: bool) -> Option<At<'a>> {
        t.samples
            .iter()
            .position(|&s| s == g)
            .map(|k| At { t, k, paired })
    }

    fn pairs(&self, name: &str) -> Vec<(u32, f64)> {
        self.index(name)
            .map(|i| self.t.treatments[i].samples[self.k].values.clone())
            .unwrap_or_default()
    }

    fn g(&self) -> u32 {
        self.t.samples[self.k]
    }

    fn index(&self, name: &str) -> Option<usize> {
        self.t.treatments.iter().position(|tr| tr.name == name)
    }

    fn values(&self, name: &str) -> Vec<f64> {
        self.index(name)
            .map(|i| {
                self.t.treatments[i].samples[self.k]
                    .values
                    .iter()
                    .map(|&(_, v)| v)
                    .collect()
            })
            .unwrap_or_default()
    }

    fn summary(&self, name: &str) -> Option<&Summary> {
        self.index(name)
            .and_then(|i| self.t.treatments[i].samples[self.k].summary.as_ref())
    }

    fn n(&self, name: &str) -> usize {
        self.values(name).len()
    }

    /// The test of `a` against `b`: Mann-Whitney of the two samples, or (paired) the
    /// Wilcoxon signed-rank test of the runs both have, matched by run index.
    fn test(&self, a: &str, b: &str) -> Option<PairResult> {
        if self.paired {
            let (pa, pb) = (self.pairs(a), self.pairs(b));
            let (mut x, mut y) = (Vec::new(), Vec::new());
            for &(run, v) in &pa {
                if let Some(&(_, w)) = pb.iter().find(|&&(r, _)| r == run) {
                    x.push(v);
                    y.push(w);
                }
            }
            wilcoxon_signed_rank(&x, &y).map(|r| PairResult {
                p: r.p,
                a_higher: r.w_plus > r.n as f64 * (r.n as f64 + 1.0) / 4.0,
            })
        } else {
            let (va, vb) = (self.values(a), self.values(b));
            mann_whitney_u(&va, &vb).map(|r| PairResult {
                p: r.p,
                a_higher: r.u > va.len() as f64 * vb.len() as f64 / 2.0,
            })
        }
    }

    /// Whether `a` is significantly higher than `b`.
    fn beats(&self, a: &str, b: &str) -> bool {
        self.test(a, b).is_some_and(|r| r.p < ALPHA && r.a_higher)
    }

    fn testable(&self, names: &[&str]) -> bool {
        let m = min_runs();
        names.iter().all(|n| self.n(n) >= m)
    }

    /// "`a` vs `b`: p = …" with the direction.
    fn pair_text(&self, a: &str, b: &str) -> String {
        match self.test(a, b) {
            None => format!("{a} vs {b}: –"),
            Some(r) => {
                let dir = if r.p < ALPHA {
                    if r.a_higher {
                        format!(" ({a} higher)")
                    } else {
                        format!(" ({b} higher)")
                    }
                } else {
                    String::new()
                };
                format!(
                    "{a} vs {b}: p = {}{dir}{}",
                    fmt_p(r.p),
                    self.effect_text(a, b)
                )
            }
        }
    }

    /// ", Â12 …, Holm p = …" of `a` over `b` from the report's table of tests (Holm over the
    /// generation's pairs), for the unpaired reading; empty for the paired one.
    fn effect_text(&self, a: &str, b: &str) -> String {
        if self.paired {
            return String::new();
        }
        let (Some(ia), Some(ib)) = (self.index(a), self.index(b)) else {
            return String::new();
        };
        let g = self.g();
        let found = self
            .t
            .tests
            .iter()
            .find(|p| p.generation == g && ((p.a, p.b) == (ia, ib) || (p.a, p.b) == (ib, ia)));
        match found {
            Some(p) => match (p.a12(), p.p_holm) {
                (Some(a12), Some(ph)) => {
                    let a12 = if p.a == ia { a12 } else { 1.0 - a12 };
                    format!(
                        ", Â12 {a12:.2} {}, Holm p = {}",
                        super::stats::a12_magnitude(a12),
                        fmt_p(ph)
                    )
                }
                _ => String::new(),
            },
            None => String::new(),
        }
    }

    fn median_text(&self, names: &[&str]) -> String {
        names
            .iter()
            .map(|n| match self.summary(n) {
                Some(s) => format!("{n} {:.3} (n {})", s.median, s.n),
                None => format!("{n} – (n 0)"),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Fitness-only's name, and the novelty treatments, in the paper's design.
const FIT: &str = "Fit";
const NOVELTY: [&str; 5] = ["SC", "AS-1", "AS-10", "AS-50", "DD"];
const GENERIC: [&str; 4] = ["SC", "AS-1", "AS-10", "AS-50"];

/// Bands of claim (a): "around 0.04" is at most [`NEAR_004`]; "around 0.38" lies in
/// [`NEAR_038`].
pub const NEAR_004: f64 = 0.1;
/// See [`NEAR_004`].
pub const NEAR_038: (f64, f64) = (0.3, 0.46);
/// "Almost all" runs of claim (a): at least this share.
pub const ALMOST_ALL: f64 = 0.7;
/// Claim (d) reports which treatments' medians at the last sampled generation are below
/// this share of the highest (its verdict is the paper's finding: DD above SC, no other
/// significant pair).
pub const GOOD_SHARE: f64 = 0.9;

fn not_testable(at: &At, names: &[&str]) -> String {
    format!(
        "not yet testable at generation {}: {} (needs {} runs each)",
        at.g(),
        names
            .iter()
            .map(|n| format!("{n} n = {}", at.n(n)))
            .collect::<Vec<_>>()
            .join(", "),
        min_runs()
    )
}

fn verdict(testable: bool, holds: bool) -> Verdict {
    match (testable, holds) {
        (false, _) => Verdict::NotYetTestable,
        (true, true) => Verdict::Replicated,
        (true, false) => Verdict::NotReplicated,
    }
}

fn all_beat(at: &At, winners: &[&str], loser: &str) -> (bool, String) {
    let won: Vec<&str> = winners
        .iter()
        .copied()
        .filter(|w| at.beats(w, loser))
        .collect();
    let text = winners
        .iter()
        .map(|w| at.pair_text(w, loser))
        .collect::<Vec<_>>()
        .join("; ");
    (
        won.len() == winners.len(),
        format!(
            "{} of {} higher at p < {ALPHA}: {text}",
            won.len(),
            winners.len()
        ),
    )
}

/// Checks the paper's claims (a)–(g) against the analysis (see the module documentation
/// and `docs/replication.md` for each rule), with the two robustness readings beside each
/// verdict: every test paired by run index, and `arithmetic` (the same experiment analysed
/// with [`PostStatistic::Arithmetic`]). A claim whose task is not in the analysis is left
/// out.
pub fn claims(a: &Analysis, arithmetic: &Analysis) -> Vec<Claim> {
    let mut out = claims_with(a, false);
    let paired = claims_with(a, true);
    let arith = claims_with(arithmetic, false);
    for c in &mut out {
        // (a) reads bands of fitness-only alone and (g) state counts: no between-treatment
        // test; (g) reads no post-evaluated fitness either.
        let tested = !(c.id == "a" || c.id.starts_with("g"));
        let find = |v: &[Claim]| v.iter().find(|x| x.id == c.id).map(|x| x.verdict);
        c.paired = if tested { find(&paired) } else { None };
        c.arithmetic = if c.id.starts_with("g") {
            None
        } else {
            find(&arith)
        };
    }
    out
}

/// The claims under one reading: tests paired by run index or not.
fn claims_with(a: &Analysis, paired: bool) -> Vec<Claim> {
    let task = |t: Task| a.tasks.iter().find(|x| x.task == t);
    let mut out = Vec::new();
    let rs = task(Task::ResourceSharing);
    let ag = task(Task::Aggregation);
    if let Some(rs) = rs {
        // (a) fitness-only stalls near 0.04 or 0.38.
        let early = At::new(rs, 50, paired);
        let last = At::new(rs, *rs.samples.last().unwrap_or(&1), paired);
        if let (Some(early), Some(last)) = (early, last) {
            let count = |at: &At| {
                let v = at.values(FIT);
                let low = v.iter().filter(|&&x| x <= NEAR_004).count();
                let mid = v
                    .iter()
                    .filter(|&&x| (NEAR_038.0..=NEAR_038.1).contains(&x))
                    .count();
                (v.len(), low, mid)
            };
            let (n50, low50, _) = count(&early);
            let (nl, lowl, midl) = count(&last);
            let testable = early.testable(&[FIT]) && last.testable(&[FIT]);
            let holds = low50 as f64 >= ALMOST_ALL * n50 as f64
                && (lowl + midl) as f64 >= ALMOST_ALL * nl as f64;
            let mut ev = format!(
                "generation 50: {low50} of {n50} Fit runs ≤ {NEAR_004}; generation {}: {lowl} of {nl} ≤ {NEAR_004}, {midl} in [{}, {}]",
                last.g(),
                NEAR_038.0,
                NEAR_038.1
            );
            if let Some(s) = early.summary(FIT) {
                let _ = write!(ev, "; Fit median at 50 {:.3}", s.median);
            }
            if !testable {
                ev = format!("{}; {ev}", not_testable(&early, &[FIT]));
            }
            out.push(Claim {
                id: "a".into(),
                claim: "Resource sharing: fitness-only runs stall in two local maxima, robots that never move (≈ 0.04) or one robot that keeps the station (≈ 0.38); at generation 50 almost all are still near 0.04".into(),
                rule: format!("at generation 50 at least {:.0}% of Fit runs ≤ {NEAR_004}, and at the last generation at least {:.0}% ≤ {NEAR_004} or in [{}, {}]", ALMOST_ALL * 100.0, ALMOST_ALL * 100.0, NEAR_038.0, NEAR_038.1),
                evidence: ev,
                verdict: verdict(testable, holds),
                paired: None,
                arithmetic: None,
            });
        }
        // (b) every novelty treatment beats fitness-only at the end.
        if let Some(last) = At::new(rs, 250, paired) {
            let mut names = NOVELTY.to_vec();
            names.push(FIT);
            let testable = last.testable(&names);
            let (holds, text) = all_beat(&last, &NOVELTY, FIT);
            out.push(Claim {
                id: "b".into(),
                claim: "Resource sharing: every novelty treatment is superior to fitness-only at generation 250 (p < 0.05)".into(),
                rule: "each of SC, AS-1, AS-10, AS-50, DD has higher ranks than Fit at generation 250, p < 0.05".into(),
                evidence: prefix(testable, &last, &names, format!("medians {}; {text}", last.median_text(&names))),
                verdict: verdict(testable, holds),
                paired: None,
                arithmetic: None,
            });
        }
    }
    // (c) novelty bootstraps faster early on.
    if let Some(at) = ag.and_then(|t| At::new(t, 20, paired)) {
        let winners = ["AS-1", "AS-10", "AS-50", "DD"];
        let mut names = winners.to_vec();
        names.push(FIT);
        let testable = at.testable(&names);
        let (holds, text) = all_beat(&at, &winners, FIT);
        let sc = at.pair_text("SC", FIT);
        out.push(Claim {
            id: "c, aggregation".into(),
            claim: "Aggregation, generation 20: every measure except SC is superior to fitness-only (p < 0.05)".into(),
            rule: "each of AS-1, AS-10, AS-50, DD has higher ranks than Fit at generation 20, p < 0.05 (SC is reported, not required)".into(),
            evidence: prefix(testable, &at, &names, format!("medians {}; {text}; {sc}", at.median_text(&["SC", "AS-1", "AS-10", "AS-50", "DD", FIT]))),
            verdict: verdict(testable, holds),
            paired: None,
            arithmetic: None,
        });
    }
    if let Some(at) = rs.and_then(|t| At::new(t, 50, paired)) {
        let mut names = NOVELTY.to_vec();
        names.push(FIT);
        let testable = at.testable(&names);
        let (holds, text) = all_beat(&at, &NOVELTY, FIT);
        out.push(Claim {
            id: "c, resource sharing".into(),
            claim: "Resource sharing, generation 50: every novelty treatment has bootstrapped while fitness-only is still stuck".into(),
            rule: "each of SC, AS-1, AS-10, AS-50, DD has higher ranks than Fit at generation 50, p < 0.05".into(),
            evidence: prefix(testable, &at, &names, format!("medians {}; {text}", at.median_text(&names))),
            verdict: verdict(testable, holds),
            paired: None,
            arithmetic: None,
        });
    }
    // (d) aggregation: good solutions under every treatment.
    if let Some(ag) = ag {
        let g = *ag.samples.last().unwrap_or(&1);
        if let Some(at) = At::new(ag, g, paired) {
            let names: Vec<&str> = ag.treatments.iter().map(|t| t.name.as_str()).collect();
            let testable = at.testable(&names);
            let medians: Vec<(String, f64)> = names
                .iter()
                .filter_map(|n| at.summary(n).map(|s| (n.to_string(), s.median)))
                .collect();
            let top = medians
                .iter()
                .map(|m| m.1)
                .fold(f64::NEG_INFINITY, f64::max);
            let low: Vec<&str> = medians
                .iter()
                .filter(|m| m.1 < GOOD_SHARE * top)
                .map(|m| m.0.as_str())
                .collect();
            let mut sig = Vec::new();
            for (i, x) in names.iter().enumerate() {
                for y in &names[i + 1..] {
                    if at.beats(x, y) {
                        sig.push(format!("{x} > {y}"));
                    } else if at.beats(y, x) {
                        sig.push(format!("{y} > {x}"));
                    }
                }
            }
            out.push(Claim {
                id: "d".into(),
                claim: format!("Aggregation, generation {g}: every treatment reaches good solutions (fitness-only almost always does); only DD > SC is significant"),
                rule: format!("the paper's finding at generation {g}: DD higher than SC (p < {ALPHA}) and no other pair of treatments significantly different; each median against {GOOD_SHARE} × the highest is reported"),
                evidence: prefix(testable, &at, &names, if medians.is_empty() {
                    format!("no run reached generation {g}")
                } else {
                    format!(
                        "medians {}; below {GOOD_SHARE} × {top:.3}: {}; significant pairs (p < {ALPHA}): {}",
                        at.median_text(&names),
                        if low.is_empty() { "none".to_string() } else { low.join(", ") },
                        if sig.is_empty() { "none".to_string() } else { sig.join(", ") }
                    )
                }),
                verdict: verdict(testable && !medians.is_empty(), sig == ["DD > SC"]),
                paired: None,
                arithmetic: None,
            });
        }
    }
    if let Some(rs) = rs {
        // (e) AS-50 against AS-1 and the other generic measures.
        if let (Some(mid), Some(last)) = (At::new(rs, 125, paired), At::new(rs, 250, paired)) {
            let names = GENERIC.to_vec();
            let testable = last.testable(&names);
            let holds = last.beats("AS-50", "SC") && last.beats("AS-50", "AS-1");
            let mut mid_sig = Vec::new();
            for (i, x) in GENERIC.iter().enumerate() {
                for y in &GENERIC[i + 1..] {
                    if mid.beats(x, y) || mid.beats(y, x) {
                        mid_sig.push(mid.pair_text(x, y));
                    }
                }
            }
            out.push(Claim {
                id: "e".into(),
                claim: "Resource sharing: no significant differences between the generic measures at generation 125; at 250, AS-50 is superior to SC and AS-1 (p < 0.05)".into(),
                rule: "AS-50 has higher ranks than SC and than AS-1 at generation 250, p < 0.05 (the pairs at 125 are reported)".into(),
                evidence: prefix(testable, &last, &names, format!(
                    "generation 250: medians {}; {}; {}; {}; generation 125, significant generic pairs: {}",
                    last.median_text(&names),
                    last.pair_text("AS-50", "SC"),
                    last.pair_text("AS-50", "AS-1"),
                    last.pair_text("AS-50", "AS-10"),
                    if mid_sig.is_empty() { "none".to_string() } else { mid_sig.join("; ") }
                )),
                verdict: verdict(testable, holds),
                paired: None,
                arithmetic: None,
            });
        }
        // (f) DD stands out by the middle.
        if let Some(mid) = At::new(rs, 125, paired) {
            let losers = [FIT, "SC", "AS-1", "AS-10"];
            let mut names = losers.to_vec();
            names.push("DD");
            let testable = mid.testable(&names);
            let won: Vec<&str> = losers
                .iter()
                .copied()
                .filter(|l| mid.beats("DD", l))
                .collect();
            let text = losers
                .iter()
                .chain(["AS-50"].iter())
                .map(|l| mid.pair_text("DD", l))
                .collect::<Vec<_>>()
                .join("; ");
            out.push(Claim {
                id: "f".into(),
                claim: "Resource sharing, generation 125: DD is superior to every other treatment (p < 0.05) except AS-50".into(),
                rule: "DD has higher ranks than Fit, SC, AS-1 and AS-10 at generation 125, p < 0.05 (DD vs AS-50 is reported)".into(),
                evidence: prefix(testable, &mid, &names, format!(
                    "medians {}; DD higher than {} of 4: {text}",
                    mid.median_text(&["DD", "AS-50", "AS-10", "AS-1", "SC", FIT]),
                    won.len()
                )),
                verdict: verdict(testable, won.len() == losers.len()),
                paired: None,
                arithmetic: None,
            });
        }
    }
    // (g) the shared-state decline of Figure 3, per task.
    for t in [ag, rs].into_iter().flatten() {
        let Some(sc) = t
            .treatments
            .iter()
            .find(|tr| matches!(tr.measure, Some(Measure::StateCount(_))))
        else {
            continue;
        };
        let g = t.generations as usize;
        let first = sc.state_counts.first().copied().flatten();
        let last = sc.state_counts.get(g.saturating_sub(1)).copied().flatten();
        let runs = last.map(|l| l.runs).unwrap_or(0);
        let testable = runs >= min_runs();
        let (holds, ev) = match (first, last) {
            (Some(f), Some(l)) => {
                let (rf, rl) = (
                    f.shared_population / f.states.max(f64::MIN_POSITIVE),
                    l.shared_population / l.states.max(f64::MIN_POSITIVE),
                );
                (
                    l.states > f.states && l.shared_population <= f.shared_population,
                    format!(
                        "runs: {}; generation 1: {:.1} states per individual, {:.1} shared with the population ({:.0}%), {:.1} with the archive; generation {g}: {:.1} states, {:.1} shared ({:.0}%), {:.1} with the archive",
                        runs,
                        f.states,
                        f.shared_population,
                        rf * 100.0,
                        f.shared_archive,
                        l.states,
                        l.shared_population,
                        rl * 100.0,
                        l.shared_archive
                    ),
                )
            }
            _ => (false, format!("no {} run reached generation {g}", sc.name)),
        };
        let ev = if testable {
            ev
        } else {
            format!(
                "not yet testable: runs of {} that reached generation {g}: {} (needs {}); {ev}",
                sc.name,
                runs,
                min_runs()
            )
        };
        out.push(Claim {
            id: format!("g, {}", task_title(t.task).to_lowercase()),
            claim: format!("{}, {} (Figure 3): the states an individual visits grow over evolution, the states it shares with the population and the archive do not follow", task_title(t.task), sc.name),
            rule: format!("mean states per individual higher at generation {g} than at 1, and the mean states shared with the population not higher (they do not follow the growth)"),
            evidence: ev,
            verdict: verdict(testable, holds),
            paired: None,
            arithmetic: None,
        });
    }
    out
}

fn prefix(testable: bool, at: &At, names: &[&str], ev: String) -> String {
    if testable {
        ev
    } else {
        format!("{}; {ev}", not_testable(at, names))
    }
}

/// A Markdown table cell: `|` escaped, newlines as spaces.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

fn md_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "| {} |", header.join(" | "));
    let _ = writeln!(o, "|{}", "---|".repeat(header.len()));
    for r in rows {
        let cells: Vec<String> = r.iter().map(|c| cell(c)).collect();
        let _ = writeln!(o, "| {} |", cells.join(" | "));
    }
    o
}

/// The Markdown tables of the replication, by block name, in document order.
pub fn tables(r: &Replication, a: &Analysis, claims: &[Claim]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    // Runs per task and treatment.
    let mut rows = Vec::new();
    for e in &r.experiments {
        for plan in &e.pipeline.tasks {
            let mut row = vec![plan.task.name().to_string()];
            let (mut have, mut want) = (0, 0);
            for t in &e.pipeline.treatments {
                let n = e
                    .runs
                    .iter()
                    .filter(|x| x.task == plan.task && x.treatment == t.name && x.complete())
                    .count();
                have += n;
                want += e.pipeline.runs as usize;
                row.push(format!("{n}/{}", e.pipeline.runs));
            }
            row.push(format!("{have}/{want}"));
            rows.push(row);
        }
    }
    let treat: Vec<String> = r
        .experiments
        .first()
        .map(|e| {
            e.pipeline
                .treatments
                .iter()
                .map(|t| t.name.clone())
                .collect()
        })
        .unwrap_or_default();
    let mut header = vec!["task".to_string()];
    header.extend(treat);
    header.push("total".into());
    let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut status = md_table(&hdr, &rows);
    let stale: Vec<&SummaryFile> = r.files.iter().filter(|f| f.stale.is_some()).collect();
    let golden: BTreeMap<&str, usize> =
        r.files
            .iter()
            .filter(|f| f.stale.is_none())
            .fold(BTreeMap::new(), |mut m, f| {
                *m.entry(f.golden.as_str()).or_default() += 1;
                m
            });
    let current = crate::report::summary::golden_digest_set().blake3;
    let current = current.as_str();
    let _ = writeln!(
        status,
        "\nComplete runs: the summary covers every generation. Golden digest sets the runs were computed under: {}; this binary's: `{}`.{}",
        if golden.is_empty() {
            "none yet".to_string()
        } else {
            golden
                .iter()
                .map(|(g, n)| format!("`{}` ({n} runs)", short(g)))
                .collect::<Vec<_>>()
                .join(", ")
        },
        short(current),
        if stale.is_empty() {
            String::new()
        } else {
            format!(
                " Stale (left out, to recompute): {}.",
                stale
                    .iter()
                    .map(|f| f.rel.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    out.push(("runs".to_string(), status));
    // Per task: medians at the sampled generations, and the tests.
    for t in &a.tasks {
        let mut header = vec!["treatment".to_string()];
        for g in &t.samples {
            header.push(format!("generation {g}: n, median [Q1, Q3]"));
        }
        let rows: Vec<Vec<String>> = t
            .treatments
            .iter()
            .map(|tr| {
                let mut row = vec![tr.name.clone()];
                for sv in &tr.samples {
                    row.push(match &sv.summary {
                        Some(s) => {
                            format!("{}, {:.3} [{:.3}, {:.3}]", s.n, s.median, s.q1, s.q3)
                        }
                        None => "0, –".into(),
                    });
                }
                row
            })
            .collect();
        let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
        out.push((format!("medians-{}", t.task.name()), md_table(&hdr, &rows)));
        let mut header = vec!["pair".to_string()];
        for g in &t.samples {
            header.push(format!("generation {g}"));
        }
        let k = t.samples.len();
        let pairs = t.tests.len() / k.max(1);
        let mut rows = Vec::new();
        for pi in 0..pairs {
            let first = &t.tests[pi];
            let mut row = vec![format!(
                "{} vs {}",
                t.treatments[first.a].name, t.treatments[first.b].name
            )];
            for si in 0..k {
                let p = &t.tests[si * pairs + pi];
                // p, then the Holm-corrected p over the generation's pairs and the
                // Vargha–Delaney Â12 of the first over the second; bold when the corrected
                // p < α (issue 35 item 7).
                let extra = |p: &super::analysis::PairTest| {
                    format!(
                        "; Holm {}; Â12 {:.2} {}",
                        p.p_holm.map_or("–".to_string(), fmt_p),
                        p.a12().unwrap_or(0.5),
                        p.a12().map_or("", super::stats::a12_magnitude)
                    )
                };
                row.push(match p.result {
                    None => "–".into(),
                    Some(res) if p.significant_holm() => {
                        let mid = p.n.0 as f64 * p.n.1 as f64 / 2.0;
                        let higher = if res.u > mid { p.a } else { p.b };
                        format!(
                            "**{}** ({} higher{})",
                            fmt_p(res.p),
                            t.treatments[higher].name,
                            extra(p)
                        )
                    }
                    Some(res) => format!("{} ({})", fmt_p(res.p), &extra(p)[2..]),
                });
            }
            rows.push(row);
        }
        let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
        out.push((format!("tests-{}", t.task.name()), md_table(&hdr, &rows)));
        // Figure 3 at the sampled generations.
        for tr in t
            .treatments
            .iter()
            .filter(|tr| matches!(tr.measure, Some(Measure::StateCount(_))))
        {
            let mut gens = vec![1];
            gens.extend(t.samples.iter().copied());
            gens.dedup();
            let rows: Vec<Vec<String>> = gens
                .iter()
                .map(
                    |&g| match tr.state_counts.get(g as usize - 1).copied().flatten() {
                        Some(s) => vec![
                            g.to_string(),
                            s.runs.to_string(),
                            format!("{:.2}", s.states),
                            format!("{:.2}", s.shared_population),
                            format!("{:.2}", s.shared_archive),
                        ],
                        None => vec![
                            g.to_string(),
                            "0".into(),
                            "–".into(),
                            "–".into(),
                            "–".into(),
                        ],
                    },
                )
                .collect();
            out.push((
                format!("figure3-{}-{}", t.task.name(), tr.name),
                md_table(
                    &[
                        "generation",
                        "runs",
                        "states per individual",
                        "shared with population",
                        "shared with archive",
                    ],
                    &rows,
                ),
            ));
        }
    }
    let rows: Vec<Vec<String>> = claims
        .iter()
        .map(|c| {
            vec![
                format!("({})", c.id),
                c.claim.clone(),
                c.evidence.clone(),
                format!("**{}**", c.verdict.words()),
                c.paired.map_or("–", Verdict::words).to_string(),
                c.arithmetic.map_or("–", Verdict::words).to_string(),
            ]
        })
        .collect();
    out.push((
        "claims".into(),
        md_table(
            &[
                "claim",
                "the paper",
                "here",
                "verdict",
                "paired Wilcoxon",
                "arithmetic mean",
            ],
            &rows,
        ),
    ));
    let rows: Vec<Vec<String>> = claims
        .iter()
        .map(|c| vec![format!("({})", c.id), c.rule.clone()])
        .collect();
    out.push(("rules".into(), md_table(&["claim", "rule"], &rows)));
    out
}

/// Replaces every `<!-- report:NAME -->` … `<!-- /report:NAME -->` block of `doc` (markers
/// at the start of a line) with the table of that name. A block naming no table, or an unclosed block, is an error (the
/// message names it).
pub fn fill_blocks(doc: &str, tables: &[(String, String)]) -> Result<String, String> {
    let mut out = String::with_capacity(doc.len());
    let mut rest = doc;
    while let Some(i) = rest.find("<!-- report:") {
        // Only a marker that starts a line opens a block (one quoted in prose does not).
        let at_line_start = if i > 0 {
            rest[..i].ends_with('\n')
        } else {
            out.is_empty() || out.ends_with('\n')
        };
        if !at_line_start {
            let skip = i + "<!-- report:".len();
            out.push_str(&rest[..skip]);
            rest = &rest[skip..];
            continue;
        }
        let after = &rest[i + "<!-- report:".len()..];
        let end = after
            .find(" -->")
            .ok_or_else(|| "a `<!-- report:` marker is not closed by ` -->`".to_string())?;
        let name = &after[..end];
        let close = format!("<!-- /report:{name} -->");
        let body_start = i + "<!-- report:".len() + end + " -->".len();
        let j = rest[body_start..]
            .find(&close)
            .ok_or_else(|| format!("block `{name}` has no closing `{close}`"))?;
        let table = tables.iter().find(|(n, _)| n == name).ok_or_else(|| {
            format!(
                "block `{name}` names no table of the report (tables: {})",
                tables
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
        out.push_str(&rest[..body_start]);
        out.push('\n');
        out.push_str(&table.1);
        out.push_str(&close);
        rest = &rest[body_start + j + close.len()..];
    }
    out.push_str(rest);
    Ok(out)
}

/// What [`write_replication_report`] wrote.
#[derive(Clone, Debug)]
pub struct ReplicationReport {
    /// Every file written into the output directory, in order.
    pub files: Vec<PathBuf>,
    /// The Markdown document whose blocks were filled, if any.
    pub doc: Option<PathBuf>,
    /// Complete runs, and runs the pipelines have.
    pub runs: (usize, usize),
    /// The claims with their verdicts.
    pub claims: Vec<Claim>,
}

/// The Markdown document beside an output directory: `docs/replication.md` for
/// `docs/replication/`.
pub fn doc_beside(out: &Path) -> Option<PathBuf> {
    let name = out.file_name()?.to_str()?;
    Some(out.with_file_name(format!("{name}.md")))
}

/// Reads the replication in `dir` and writes its figures, CSV files and tables into `out`,
/// and fills the blocks of the Markdown document beside `out` when it exists.
pub fn write_replication_report(dir: &Path, out: &Path) -> Result<ReplicationReport, ReportError> {
    super::check_report_dir(dir, out)?;
    let r = load(dir)?;
    let analyses: Vec<Analysis> = r.experiments.iter().map(analyse).collect();
    let all = Analysis {
        tasks: analyses.iter().flat_map(|a| a.tasks.clone()).collect(),
    };
    let arithmetic = Analysis {
        tasks: r
            .experiments
            .iter()
            .flat_map(|e| analyse_with(e, PostStatistic::Arithmetic).tasks)
            .collect(),
    };
    let claims = claims(&all, &arithmetic);
    std::fs::create_dir_all(out).map_err(|source| ReportError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let mut files = Vec::new();
    let mut put = |name: String, text: &str| -> Result<(), ReportError> {
        let path = out.join(name);
        super::write_file(&path, text)?;
        files.push(path);
        Ok(())
    };
    for t in &all.tasks {
        let task = t.task.name();
        put(format!("figure2-{task}.svg"), &standalone(&boxplot_svg(t)))?;
        put(format!("curves-{task}.svg"), &standalone(&curve_svg(t)))?;
        for tr in t
            .treatments
            .iter()
            .filter(|tr| matches!(tr.measure, Some(Measure::StateCount(_))))
        {
            put(
                format!("figure3-{task}-{}.svg", tr.name),
                &standalone(&state_count_svg(t, tr)),
            )?;
        }
    }
    // One CSV per kind: every experiment's rows under one header.
    let mut csv: Vec<String> = vec![String::new(); CSV_NAMES.len()];
    for (e, a) in r.experiments.iter().zip(&analyses) {
        for (k, f) in csv_files(e, a).into_iter().enumerate() {
            if csv[k].is_empty() {
                csv[k] = f.text;
            } else {
                let body = f.text.split_once('\n').map(|x| x.1).unwrap_or("");
                csv[k].push_str(body);
            }
        }
    }
    for (name, text) in CSV_NAMES.iter().zip(&csv) {
        put(name.to_string(), text)?;
    }
    let mut c =
        String::from("claim,verdict,paired_wilcoxon,arithmetic_mean,claim_text,rule,evidence\n");
    for cl in &claims {
        let f = |s: &str| {
            if s.contains([',', '"', '\n']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.to_string()
            }
        };
        let _ = writeln!(
            c,
            "{},{},{},{},{},{},{}",
            f(&cl.id),
            cl.verdict.words(),
            cl.paired.map_or("", Verdict::words),
            cl.arithmetic.map_or("", Verdict::words),
            f(&cl.claim),
            f(&cl.rule),
            f(&cl.evidence)
        );
    }
    put("claims.csv".into(), &c)?;
    let mut s = String::from(
        "task,treatment,run,file,blake3,manifest_blake3,golden_blake3,run_software,complete,stale\n",
    );
    for f in &r.files {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{}",
            f.task.name(),
            f.treatment,
            f.run,
            f.rel,
            f.blake3,
            f.manifest_blake3,
            f.golden,
            f.run_software,
            f.complete,
            f.stale.as_deref().unwrap_or("")
        );
    }
    put("summaries.csv".into(), &s)?;
    let tables = tables(&r, &all, &claims);
    let mut md = String::from(
        "# Replication tables\n\nWritten by `swarmtrace report` from the run summaries; `docs/replication.md` shows the same tables between `<!-- report:NAME -->` markers.\n",
    );
    for (name, t) in &tables {
        let _ = write!(md, "\n## {name}\n\n{t}");
    }
    put("tables.md".into(), &md)?;
    let doc = doc_beside(out).filter(|d| d.is_file());
    if let Some(d) = &doc {
        let text = crate::store::read_text(d).map_err(|source| ReportError::Io {
            path: d.clone(),
            source,
        })?;
        let filled = fill_blocks(&text, &tables).map_err(|what| read_err(d, what))?;
        if filled != text {
            super::write_file(d, &filled)?;
        }
    }
    let runs = r
        .experiments
        .iter()
        .flat_map(|e| &e.runs)
        .fold((0, 0), |(c, n), x| (c + usize::from(x.complete()), n + 1));
    Ok(ReplicationReport {
        files,
        doc,
        runs,
        claims,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_runs_each_are_the_least_a_test_can_separate() {
        assert!(!separable(3, 3));
        assert!(separable(4, 4));
        assert_eq!(min_runs(), 4);
        assert!(!separable(1, 10));
    }

    #[test]
    fn blocks_are_filled_and_bad_blocks_named() {
        let t = vec![("runs".to_string(), "| a |\n|---|\n| 1 |\n".to_string())];
        let doc = "intro\n<!-- report:runs -->\nold\n<!-- /report:runs -->\nend\n";
        let filled = fill_blocks(doc, &t).unwrap();
        assert_eq!(
            filled,
            "intro\n<!-- report:runs -->\n| a |\n|---|\n| 1 |\n<!-- /report:runs -->\nend\n"
        );
        assert_eq!(fill_blocks(&filled, &t).unwrap(), filled, "idempotent");
        let e = fill_blocks("<!-- report:nope -->\n<!-- /report:nope -->", &t).unwrap_err();
        assert!(e.contains("`nope`") && e.contains("runs"), "{e}");
        let quoted = "see `<!-- report:NAME -->` blocks\n";
        assert_eq!(
            fill_blocks(quoted, &t).unwrap(),
            quoted,
            "a quoted marker is prose"
        );
        let e = fill_blocks("<!-- report:runs -->\n", &t).unwrap_err();
        assert!(e.contains("no closing"), "{e}");
    }

    #[test]
    fn markdown_cells_escape_pipes() {
        assert_eq!(cell("a|b\nc"), "a\\|b c");
    }
}
