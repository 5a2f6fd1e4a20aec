//! `swarmtrace characterise`: the flags of one batch characterisation pass, validated into a
//! [`CharacteriseConfig`] (flags of another measure are refused), run by
//! [`crate::characterise::batch`]; or a pipeline file's treatment (`--pipeline P
//! --treatment NAME`): its built-in measure the same way, or its external measure through
//! [`crate::characterise::external::trace_file`].

use crate::characterise::batch::*;
use crate::characterise::io::{CharacteriseError, check_output_path};
use crate::characterise::{FilterStage, Measure, ParamKeys};
use crate::cli::note;
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// The `--measure` values: every measure of the table in [`crate::characterise`], in its
/// order, each with its one-line help; parsed to the measure with its default parameters.
pub fn measure_parser() -> impl clap::builder::TypedValueParser<Value = Measure> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    PossibleValuesParser::new(
        Measure::defaults()
            .iter()
            .map(|m| PossibleValue::new(m.name()).help(m.help())),
    )
    .map(|name| Measure::by_name(&name).expect("a possible value names a measure"))
}

/// The `--filter-stage` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FilterStageName {
    /// On the merged map of all simulations (the authors' code).
    Merged,
    /// On each simulation's map before merging (a reading of the paper's Algorithm 1).
    PerSim,
}

impl From<FilterStageName> for FilterStage {
    fn from(f: FilterStageName) -> FilterStage {
        match f {
            FilterStageName::Merged => FilterStage::Merged,
            FilterStageName::PerSim => FilterStage::PerSim,
        }
    }
}

/// Arguments of `swarmtrace characterise`.
#[derive(Debug, clap::Args)]
pub struct CharacteriseArgs {
    /// The trace (Parquet, as written by `simulate`).
    #[arg(long)]
    pub traces: PathBuf,
    /// The measure (or --pipeline and --treatment).
    #[arg(long, value_parser = measure_parser(), required_unless_present = "treatment")]
    pub measure: Option<Measure>,
    /// State count: discretisation levels K, 2..=255 [default: 3].
    #[arg(long, allow_negative_numbers = true)]
    pub k: Option<u32>,
    /// State count: filter threshold T in [0, 1) [default: 0.01].
    #[arg(long, allow_negative_numbers = true)]
    pub filter: Option<f64>,
    /// State count: where the filter applies [default: merged].
    #[arg(long, value_enum)]
    pub filter_stage: Option<FilterStageName>,
    /// Average state: number of time windows W, dividing the steps [default: 10].
    #[arg(long)]
    pub windows: Option<u32>,
    /// Smoothed state count: radius R of the state similarity, 1..=3 (1 = the plain state
    /// count) [default: 2].
    #[arg(long, allow_negative_numbers = true)]
    pub radius: Option<u32>,
    /// Hamming: binarisation threshold on the normalised value, in [0, 1) [default: 0.5].
    #[arg(long, allow_negative_numbers = true)]
    pub threshold: Option<f64>,
    /// Hamming: sampling stride in control steps, ≥ 1 [default: 10].
    #[arg(long)]
    pub stride: Option<u32>,
    /// Output Parquet file.
    #[arg(long)]
    pub out: PathBuf,
}

impl CharacteriseArgs {
    /// The measure's parameter flags as given.
    pub fn keys(&self) -> ParamKeys {
        ParamKeys {
            k: self.k,
            filter: self.filter,
            filter_stage: self.filter_stage.map(FilterStage::from),
            windows: self.windows,
            radius: self.radius,
            threshold: self.threshold,
            stride: self.stride,
        }
    }

    /// Turns the flags into a validated configuration of `measure` (`--measure`'s, or a
    /// treatment's); flags of another measure are refused rather than ignored
    /// ([`Measure::check_keys`]).
    pub fn config(&self, measure: Measure) -> Result<CharacteriseConfig, CharacteriseError> {
        let measure = with_flags(measure, &self.keys())?;
        check_output_path(&self.out)?;
        Ok(CharacteriseConfig {
            traces: self.traces.clone(),
            measure,
            out: self.out.clone(),
        })
    }
}

/// `measure` with the parameter flags `keys` (those not given keep its defaults),
/// validated; flags of another measure are refused rather than ignored
/// ([`Measure::check_keys`]).
pub fn with_flags(measure: Measure, keys: &ParamKeys) -> Result<Measure, CharacteriseError> {
    measure.check_keys(keys)?;
    let measure = measure.with_keys(keys);
    measure.validate()?;
    Ok(measure)
}

/// Arguments of `swarmtrace characterise`: a measure's flags, or a pipeline file's
/// treatment.
#[derive(Debug, clap::Args)]
pub struct CharacteriseCommand {
    /// The trace, the measure and its parameters, the output.
    #[command(flatten)]
    pub args: CharacteriseArgs,
    /// With --treatment: the pipeline file that holds it (an external measure's relative
    /// paths resolve in the current directory, as in `run`).
    #[arg(long, value_name = "FILE", requires = "treatment")]
    pub pipeline: Option<PathBuf>,
    /// Characterise with this treatment of --pipeline instead of --measure: its built-in
    /// measure and parameters, or its external measure (the program is handed the trace's
    /// simulations as `evolve` hands it a generation's, and its characterisations are
    /// written in its output's schema; docs/external-measures.md).
    #[arg(long, value_name = "NAME", requires = "pipeline", conflicts_with_all = [
        "measure", "k", "filter", "filter_stage", "windows", "radius", "threshold", "stride",
    ])]
    pub treatment: Option<String>,
}

/// `swarmtrace characterise`: validate, run, print a summary.
pub fn cli(c: CharacteriseCommand) -> Result<()> {
    match (&c.pipeline, &c.treatment) {
        (Some(p), Some(name)) => treatment_cli(&c.args, p, name),
        _ => {
            // clap requires --measure without --treatment.
            let m = c.args.measure.ok_or_else(|| {
                anyhow::anyhow!("--measure (or --pipeline and --treatment) is required")
            })?;
            builtin_cli(c.args, m)
        }
    }
}

/// `characterise --pipeline P --treatment NAME`: the treatment's built-in measure as
/// `--measure` with its parameters, or its external measure.
fn treatment_cli(a: &CharacteriseArgs, path: &Path, name: &str) -> Result<()> {
    let p = crate::pipeline::Pipeline::read(path)?;
    let t = p.treatment_in(path, name)?;
    let x = match (&t.measure, &t.external) {
        (Some(m), _) => {
            return builtin_cli(
                CharacteriseArgs {
                    measure: None,
                    k: None,
                    filter: None,
                    filter_stage: None,
                    windows: None,
                    radius: None,
                    threshold: None,
                    stride: None,
                    traces: a.traces.clone(),
                    out: a.out.clone(),
                },
                *m,
            );
        }
        (None, Some(x)) => x,
        (None, None) => bail!(
            "pipeline file {}: treatment `{name}` is fitness-only: nothing to characterise",
            path.display()
        ),
    };
    let t0 = std::time::Instant::now();
    let w = crate::characterise::external::trace_file::write_characterisations(
        x, &a.traces, &a.out, name, &p.name,
    )?;
    note!(
        "characterised {} individuals by treatment {name}'s external measure `{}` in {:.3} s; \
         wrote {} ({} rows, {} bytes)",
        w.individuals,
        x.command.join(" "),
        t0.elapsed().as_secs_f64(),
        a.out.display(),
        w.rows,
        w.bytes
    );
    Ok(())
}

/// `characterise --measure M` (or a treatment's built-in measure `m`, the flags of `a`):
/// validate, run, print a summary.
fn builtin_cli(a: CharacteriseArgs, m: Measure) -> Result<()> {
    let cfg = a.config(m)?;
    let t = std::time::Instant::now();
    let r = run(&cfg)?;
    let s = t.elapsed().as_secs_f64();
    note!(
        "characterised {} individuals ({} simulations, {} robot-steps) by {} in {s:.3} s; \
         wrote {} ({} rows, {} bytes)",
        r.individuals,
        r.sims,
        r.trace_rows,
        cfg.measure.name(),
        cfg.out.display(),
        r.rows,
        r.bytes
    );
    Ok(())
}
