//! `swarmtrace run PIPELINE` and `swarmtrace verify DIR`: an experiment run into its
//! directory, its report written after, and its manifest checked ([`crate::experiment`]).
//!
//! `run` shows an overall bar (run k of N, ETA) above the bar of the run in progress on a
//! terminal, and plain lines (one per run, one per generation) otherwise.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use crate::cli::{Outcome, note, say};
use crate::evolve::progress::ConsoleProgress;
use crate::evolve::spec::RunSpec;
use crate::evolve::{self, GenerationSummary, Progress};
use crate::experiment::*;
use crate::pipeline::Pipeline;
use anyhow::Result;
use serde_json::json;

/// Arguments of `swarmtrace run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The pipeline file.
    pub pipeline: PathBuf,
    /// Experiment directory (default: out/<pipeline name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Only these runs: treatment=NAME[,run=I][,task=T].
    #[arg(long)]
    pub only: Option<String>,
    /// Print the report as JSON on standard output: `dir`, `manifest`, `report`,
    /// `computed`, `current`, `runs` (per run: `run`, `action` ran|resumed|skipped,
    /// `generations`) and `incomplete` (per run: `run`, `what`).
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `swarmtrace verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    /// Experiment directory.
    pub dir: PathBuf,
    /// Also re-simulate this many sampled (individual, simulation) pairs.
    #[arg(long)]
    pub replay: Option<usize>,
    /// Print the report as JSON on standard output: `dir`, `artefacts` (checked),
    /// `mismatches` (per artefact: `path`, `what`), `replays` (per pair: `path`,
    /// `row_group`, `individual`, `sim`, `problem` or null) and `ok`.
    #[arg(long)]
    pub json: bool,
}

/// The console progress of `run`: an overall bar above each run's bar on a terminal,
/// plain lines otherwise.
struct RunBars {
    /// The bars, on a terminal.
    multi: Option<(indicatif::MultiProgress, indicatif::ProgressBar)>,
    /// The run in progress.
    current: Option<ConsoleProgress>,
    /// Its index and the number of runs.
    k: usize,
    n: usize,
    /// Generations of the selected runs: those left before the current run started, and
    /// those computed (with their wall time) by this invocation.
    started: Instant,
    computed: u64,
    left: u64,
}

impl RunBars {
    fn new() -> Self {
        let multi = std::io::stderr().is_terminal().then(|| {
            let m = indicatif::MultiProgress::new();
            let overall = m.add(indicatif::ProgressBar::new(0));
            overall.set_style(
                indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {msg}")
                    .expect("template")
                    .progress_chars("=> "),
            );
            overall.set_prefix("experiment");
            (m, overall)
        });
        RunBars {
            multi,
            current: None,
            k: 0,
            n: 0,
            started: Instant::now(),
            computed: 0,
            left: 0,
        }
    }

    /// "eta …" from the mean wall time of the generations computed so far, assuming every
    /// run still to come needs all its generations; empty before the first one.
    fn eta(&self) -> String {
        if self.computed == 0 {
            return String::new();
        }
        let per = self.started.elapsed().as_secs_f64() / self.computed as f64;
        let s = (per * self.left as f64) as u64;
        format!(", eta {}h{:02}m{:02}s", s / 3600, s / 60 % 60, s % 60)
    }

    fn overall(&self, what: &str) {
        if let Some((_, bar)) = &self.multi {
            bar.set_length(self.n as u64);
            bar.set_position(self.k as u64);
            let what = if what.is_empty() {
                String::new()
            } else {
                format!(" {what}")
            };
            bar.set_message(format!(
                "run {} of {}{what}{}",
                (self.k + 1).min(self.n),
                self.n,
                self.eta()
            ));
        }
    }

    fn line(&self, text: &str) {
        match &self.multi {
            Some((m, _)) => {
                let _ = m.println(text);
            }
            None => crate::errln!("{text}"),
        }
    }
}

impl RunsProgress for RunBars {
    fn run_started(
        &mut self,
        k: usize,
        n: usize,
        run: &RunRef,
        status: RunStatus,
    ) -> &mut dyn Progress {
        (self.k, self.n) = (k, n);
        // Every generation of this run and of the runs after it (an upper bound).
        self.left = run.spec.generations as u64 * (n - k) as u64;
        let what = if status == RunStatus::Partial {
            "resuming"
        } else {
            "starting"
        };
        if self.multi.is_none() {
            self.line(&format!(
                "run {} of {n}: {} {what}{}",
                k + 1,
                run.rel,
                self.eta()
            ));
        }
        self.overall(&run.rel);
        let multi = self.multi.as_ref().map(|(m, _)| m);
        self.current = Some(ConsoleProgress::in_multi(&run.spec, 0, multi));
        self
    }

    fn run_done(&mut self, k: usize, n: usize, entry: &StageLogEntry) {
        (self.k, self.n) = (k + 1, n);
        let best = self.current.take().map(|c| c.best_post());
        let text = match (entry.action.as_str(), best) {
            ("skipped", _) => format!("run {} of {n}: {} complete, skipped", k + 1, entry.run),
            (action, Some(b)) if b.is_finite() => format!(
                "run {} of {n}: {} {action}, {} generation(s), best post-evaluation {b:.4}",
                k + 1,
                entry.run,
                entry.generations
            ),
            (action, _) => format!(
                "run {} of {n}: {} {action}, {} generation(s)",
                k + 1,
                entry.run,
                entry.generations
            ),
        };
        self.line(&text);
        self.overall("");
    }
}

impl Progress for RunBars {
    fn resumed(&mut self, spec: &RunSpec, done: u32, best_post: Option<f64>) {
        if let Some(c) = &mut self.current {
            c.resumed(spec, done, best_post);
        }
    }

    fn generation(&mut self, spec: &RunSpec, s: &GenerationSummary) {
        self.computed += 1;
        // Generations left: the rest of this run and all of the runs after it.
        let rest = spec.generations.saturating_sub(s.generation + 1) as u64;
        self.left = rest + spec.generations as u64 * (self.n - self.k - 1) as u64;
        if let Some(c) = &mut self.current {
            c.generation(spec, s);
        }
        let rel = format!("{}/{}/run-{}", spec.task, spec.treatment.name, spec.run);
        self.overall(&rel);
    }
}

impl Drop for RunBars {
    fn drop(&mut self) {
        self.current = None;
        if let Some((_, bar)) = &self.multi {
            bar.finish_and_clear();
        }
    }
}

/// `swarmtrace run`.
pub fn run_cli(a: RunArgs) -> Result<()> {
    let p = Pipeline::read(&a.pipeline)?;
    let only = match &a.only {
        Some(s) => Only::parse(s)?,
        None => Only::default(),
    };
    let dir = a.out.clone().unwrap_or_else(|| default_out(&p));
    let log = if crate::cli::quiet() {
        run_experiment(&p, &a.pipeline, &dir, &only, &mut evolve::Quiet)?
    } else {
        let mut bars = RunBars::new();
        run_experiment(&p, &a.pipeline, &dir, &only, &mut bars)?
    };
    let ran = log.iter().filter(|e| e.action != "skipped").count();
    note!(
        "{}: {} run(s) computed, {} already current; manifest {}",
        dir.display(),
        ran,
        log.len() - ran,
        dir.join("manifest.json").display()
    );
    let report = crate::report::write_report(&dir, &crate::report::default_out(&dir))?;
    // Runs that have not started are the expected state of a `--only` invocation (and of
    // an experiment run piecewise): one line counts them; a started but unfinished run is
    // named with what it is missing.
    let not_started = report
        .incomplete
        .iter()
        .filter(|(_, what)| what.contains("no run directory"))
        .count();
    for (run, what) in &report.incomplete {
        if !what.contains("no run directory") {
            note!("incomplete run {run}: {what}");
        }
    }
    if not_started > 0 {
        note!(
            "{not_started} run(s) of the pipeline not started yet{}; the report holds the runs present",
            if a.only.is_some() {
                " (outside --only)"
            } else {
                ""
            }
        );
    }
    note!("report: {}", report.index.display());
    if a.json {
        let j = json!({
            "dir": dir.display().to_string(),
            "manifest": dir.join("manifest.json").display().to_string(),
            "report": report.index.display().to_string(),
            "computed": ran,
            "current": log.len() - ran,
            "runs": log,
            "incomplete": report
                .incomplete
                .iter()
                .map(|(run, what)| json!({"run": run, "what": what}))
                .collect::<Vec<_>>(),
        });
        crate::outln!("{}", serde_json::to_string_pretty(&j)?);
    }
    Ok(())
}

/// `swarmtrace verify`: exit status 1 when an artefact or a replay does not match.
pub fn verify_cli(a: VerifyArgs) -> Result<Outcome> {
    if let Some(k) = a.replay {
        crate::model::bounds::check(
            "--replay",
            k as u64,
            crate::model::bounds::MAX_REPLAYS,
            "each replay re-simulates one simulation and is reported",
        )?;
    }
    let (n, bad) = verify(&a.dir)?;
    for b in &bad {
        crate::errln!("MISMATCH {}: {}", b.path, b.what);
    }
    let mut failed = !bad.is_empty();
    if !a.json {
        say!(
            "{}: {n} artefacts checked, {} mismatch(es)",
            a.dir.display(),
            bad.len()
        );
    }
    let reps = match a.replay {
        Some(k) => replay(&a.dir, k)?,
        None => Vec::new(),
    };
    for r in &reps {
        match &r.problem {
            None => {
                if !a.json {
                    say!(
                        "replay {} row group {} (individual {}, sim {}): identical",
                        r.path,
                        r.row_group,
                        r.individual,
                        r.sim
                    );
                }
            }
            Some(p) => {
                failed = true;
                crate::errln!(
                    "REPLAY MISMATCH {} row group {} (individual {}, sim {}): {p}",
                    r.path,
                    r.row_group,
                    r.individual,
                    r.sim
                );
            }
        }
    }
    if a.json {
        let j = json!({
            "dir": a.dir.display().to_string(),
            "artefacts": n,
            "mismatches": bad
                .iter()
                .map(|b| json!({"path": b.path, "what": b.what}))
                .collect::<Vec<_>>(),
            "replays": reps
                .iter()
                .map(|r| json!({
                    "path": r.path,
                    "row_group": r.row_group,
                    "individual": r.individual,
                    "sim": r.sim,
                    "problem": r.problem,
                }))
                .collect::<Vec<_>>(),
            "ok": !failed,
        });
        crate::outln!("{}", serde_json::to_string_pretty(&j)?);
    }
    if failed {
        crate::errln!("verification failed");
        return Ok(Outcome::Problems);
    }
    Ok(Outcome::Clean)
}
