//! `swarmtrace recharacterise`: new characterisations and distances over a run's kept
//! traces ([`crate::experiment::recharacterise`]), of one measure or of a sweep of
//! settings ([`crate::pipeline::sweep`]).

use crate::characterise::Measure;
use crate::cli::characterise::{FilterStageName, measure_parser, with_flags};
use crate::cli::{note, say};
use crate::experiment::recharacterise::*;
use crate::pipeline::Pipeline;
use crate::pipeline::sweep::{Sweep, Treatments, names_a_measure, parse_spec_in, settings};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// `--sweep`'s long help, its keys and names from the table of measures.
fn sweep_help() -> String {
    let names: Vec<String> = Measure::defaults()
        .iter()
        .map(|m| m.setting_name())
        .collect();
    format!(
        "A sweep: a measure ({}), or an external treatment (below), followed by key=v1,v2,… \
         lists; every combination of the lists is one setting. Repeat --sweep for several measures (one measure per --sweep). \
         Keys, with the default a key not given takes: {}. Each setting's characterisations \
         and distances go to OUT/sweep/NAME/gen-NNNN/{{characterisations,distances}}.parquet, \
         NAME as in {} (the defaults' names; -per-sim appended for that filter stage); \
         OUT/sweep.json lists them. Each trace is read once for all settings; what is \
         current is skipped.\n\nAn external treatment of the pipeline (--pipeline's, else the \
         run's experiment pipeline.toml) is swept over its command's options: 'GRID \
         cells=5,10,20' replaces the value after --cells in GRID's command, one setting per \
         value (a key the command does not have is an error); 'GRID' alone is its command as \
         it is. Its settings are named external-GRID-cells-5 and so on (the treatment, then \
         the arguments but the program and its files).\n\nExample: --sweep 'state-count \
         k=2,3,4 filter=0.005,0.01,0.02' --sweep 'average-state windows=1,5,10,25,50' \
         --sweep 'GRID cells=5,10'",
        Measure::names().join(", "),
        crate::pipeline::sweep::keys_help(),
        names.join(", ")
    )
}

/// Arguments of `swarmtrace recharacterise`.
#[derive(Debug, clap::Args)]
pub struct RecharacteriseArgs {
    /// A run directory (as written by `evolve` or `run`) with kept traces.
    pub run_dir: PathBuf,
    /// The measure (one setting into OUT/gen-NNNN/). Without --measure, --sweep or
    /// --pipeline, the `[sweep]` table of the run's experiment pipeline
    /// (RUN/../../../pipeline.toml) is swept.
    #[arg(long, value_parser = measure_parser(), conflicts_with_all = ["sweep", "pipeline"])]
    pub measure: Option<Measure>,
    /// State count: discretisation levels K, 2..=255 [default: 3].
    #[arg(long, requires = "measure")]
    pub k: Option<u32>,
    /// State count: filter threshold T in [0, 1) [default: 0.01].
    #[arg(long, requires = "measure")]
    pub filter: Option<f64>,
    /// State count: where the filter applies [default: merged].
    #[arg(long, value_enum, requires = "measure")]
    pub filter_stage: Option<FilterStageName>,
    /// Average state: number of time windows W, dividing the steps [default: 10].
    #[arg(long, requires = "measure")]
    pub windows: Option<u32>,
    /// Smoothed state count: radius R of the state similarity, 1..=3 [default: 2].
    #[arg(long, requires = "measure")]
    pub radius: Option<u32>,
    /// Hamming: binarisation threshold in [0, 1) [default: 0.5].
    #[arg(long, requires = "measure")]
    pub threshold: Option<f64>,
    /// Hamming: sampling stride in control steps, ≥ 1 [default: 10].
    #[arg(long, requires = "measure")]
    pub stride: Option<u32>,
    /// A sweep of settings of one measure or external treatment (repeatable), e.g.
    /// 'state-count k=2,3 filter=0.01,0.02' or 'GRID cells=5,10'.
    #[arg(long, value_name = "SPEC", long_help = sweep_help())]
    pub sweep: Vec<String>,
    /// Sweep the `[sweep]` table of this pipeline file (same meaning as --sweep); with
    /// --sweep, the pipeline whose external treatments the specs may name; with
    /// --treatment, recharacterise with one of its treatments.
    #[arg(long, value_name = "FILE")]
    pub pipeline: Option<PathBuf>,
    /// With --pipeline: recharacterise with this treatment of the pipeline file, its
    /// built-in measure and parameters or its external measure (the program is handed each
    /// kept trace as `evolve` hands it a generation's; docs/external-measures.md).
    #[arg(long, value_name = "NAME", requires = "pipeline", conflicts_with_all = ["measure", "sweep"])]
    pub treatment: Option<String>,
    /// Output directory (one gen-NNNN/ per generation with kept traces; a sweep's under
    /// sweep/NAME/).
    #[arg(long)]
    pub out: PathBuf,
}

/// The sweeps of a pipeline file's `[sweep]` table.
fn pipeline_sweeps(path: &Path) -> Result<Vec<Sweep>> {
    let p = Pipeline::read(path)?;
    let t = p
        .sweep
        .as_ref()
        .with_context(|| format!("pipeline file {}: no [sweep] table", path.display()))?;
    let of = Treatments {
        file: Some(path),
        list: &p.treatments,
    };
    t.sweeps(&of)
        .with_context(|| format!("pipeline file {}", path.display()))
}

/// The run's experiment pipeline (`RUN/../../../pipeline.toml`), if it exists.
fn experiment_pipeline(run_dir: &Path) -> Option<PathBuf> {
    run_dir
        .ancestors()
        .nth(3)
        .map(|d| d.join("pipeline.toml"))
        .filter(|p| p.exists())
}

/// The sweeps of `recharacterise` without --measure or --treatment: the --sweep specs (an
/// external treatment's looked up in --pipeline, else in the run's experiment pipeline,
/// read only when a spec names no measure), else the `[sweep]` table of --pipeline, else
/// of the run's experiment pipeline.
fn sweeps(a: &RecharacteriseArgs) -> Result<Vec<Sweep>> {
    if !a.sweep.is_empty() {
        let file = match &a.pipeline {
            Some(p) => Some(p.clone()),
            None if a.sweep.iter().any(|s| !names_a_measure(s)) => experiment_pipeline(&a.run_dir),
            None => None,
        };
        let p = file.as_deref().map(Pipeline::read).transpose()?;
        let of = Treatments {
            file: file.as_deref(),
            list: p.as_ref().map_or(&[], |p| p.treatments.as_slice()),
        };
        return Ok(a
            .sweep
            .iter()
            .map(|s| parse_spec_in(s, &of))
            .collect::<Result<_, _>>()?);
    }
    let path = match &a.pipeline {
        Some(p) => p.clone(),
        None => experiment_pipeline(&a.run_dir).with_context(|| {
            format!(
                "{}: give --measure, --sweep or --pipeline (the run has no experiment \
                 pipeline.toml three levels up)",
                a.run_dir.display()
            )
        })?,
    };
    pipeline_sweeps(&path)
}

/// The records of `recharacterise --pipeline P --treatment NAME`: NAME's built-in or
/// external measure over the run's kept traces.
fn treatment_records(a: &RecharacteriseArgs, name: &str) -> Result<Vec<StageRecord>> {
    let path = a.pipeline.as_deref().expect("clap requires --pipeline");
    let p = Pipeline::read(path)?;
    // `Pipeline::treatment_in` would word the error as a key of the file; this command
    // keeps its own wording, `no treatment `NAME``.
    let t = p.treatment(name).with_context(|| {
        let names: Vec<&str> = p.treatments.iter().map(|t| t.name.as_str()).collect();
        format!(
            "pipeline file {}: no treatment `{name}` (it has {})",
            path.display(),
            names.join(", ")
        )
    })?;
    Ok(match (&t.measure, &t.external) {
        (Some(m), _) => recharacterise(&a.run_dir, m, &a.out)?,
        (None, Some(x)) => recharacterise_external(&a.run_dir, name, x, &a.out)?,
        (None, None) => anyhow::bail!(
            "pipeline file {}: treatment `{name}` is fitness-only: nothing to characterise",
            path.display()
        ),
    })
}

/// `swarmtrace recharacterise`.
pub fn cli(a: RecharacteriseArgs) -> Result<()> {
    let recs = if let Some(name) = &a.treatment {
        let recs = treatment_records(&a, name)?;
        for r in &recs {
            say!("{:<12} {:<8} {}", r.stage, r.action, r.output);
        }
        recs
    } else if let Some(measure) = a.measure {
        let keys = crate::characterise::ParamKeys {
            k: a.k,
            filter: a.filter,
            filter_stage: a.filter_stage.map(crate::characterise::FilterStage::from),
            windows: a.windows,
            radius: a.radius,
            threshold: a.threshold,
            stride: a.stride,
        };
        let measure = with_flags(measure, &keys)?;
        recharacterise(&a.run_dir, &measure, &a.out)?
    } else {
        let sweeps = sweeps(&a)?;
        let settings = settings(&sweeps)?;
        let (recs, idx) = sweep(&a.run_dir, &settings, &a.out)?;
        for r in &recs {
            say!("{:<12} {:<8} {}", r.stage, r.action, r.output);
        }
        note!(
            "{}: sweep of {} setting(s) over {} kept generation(s); index sweep.json",
            a.out.display(),
            idx.settings.len(),
            idx.settings[0].generations.len()
        );
        recs
    };
    if a.measure.is_some() {
        for r in &recs {
            say!("{:<12} {:<8} {}", r.stage, r.action, r.output);
        }
    }
    let ran = recs.iter().filter(|r| r.action == "ran").count();
    note!(
        "{}: {ran} output(s) computed, {} current; no simulation run",
        a.out.display(),
        recs.len() - ran
    );
    Ok(())
}
