//! `swarmtrace characterise`: the flags of one batch characterisation pass, validated into a
//! [`CharacteriseConfig`] (flags of another measure are refused), run by
//! [`crate::characterise::batch`].

use crate::characterise::batch::*;
use crate::characterise::io::{CharacteriseError, check_output_path};
use crate::characterise::{FilterStage, Measure, ParamKeys};
use crate::cli::note;
use anyhow::Result;
use std::path::PathBuf;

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
    /// The measure.
    #[arg(long, value_parser = measure_parser())]
    pub measure: Measure,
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

    /// Turns the flags into a validated configuration; flags of another measure are
    /// refused rather than ignored ([`Measure::check_keys`]).
    pub fn config(&self) -> Result<CharacteriseConfig, CharacteriseError> {
        let keys = self.keys();
        self.measure.check_keys(&keys)?;
        let measure = self.measure.with_keys(&keys);
        measure.validate()?;
        check_output_path(&self.out)?;
        Ok(CharacteriseConfig {
            traces: self.traces.clone(),
            measure,
            out: self.out.clone(),
        })
    }
}

/// `swarmtrace characterise`: validate, run, print a summary.
pub fn cli(a: CharacteriseArgs) -> Result<()> {
    let cfg = a.config()?;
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
