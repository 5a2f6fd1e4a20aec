//! `swarmtrace characterise`: the flags of one batch characterisation pass, validated into a
//! [`CharacteriseConfig`] (flags of another measure are refused), run by
//! [`crate::characterise::batch`].

use crate::characterise::batch::*;
use crate::characterise::io::{CharacteriseError, check_output_path};
use crate::characterise::{
    AverageStateParams, FilterStage, HammingParams, Measure, SmoothedStateCountParams,
    StateCountParams,
};
use crate::cli::note;
use anyhow::Result;
use std::path::PathBuf;

/// The `--measure` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MeasureName {
    /// Combined state count (flags --k, --filter, --filter-stage); Bray-Curtis distance.
    StateCount,
    /// Average state over time windows (flag --windows); Manhattan distance.
    AverageState,
    /// The task's domain measures; Euclidean distance.
    Domain,
    /// State count smoothed by a state similarity within L1 distance < R (flags --k,
    /// --filter, --filter-stage, --radius); Bray-Curtis over the smoothed maps.
    SmoothedStateCount,
    /// Binarised sensor-effector sequence (flags --threshold, --stride); Hamming distance.
    Hamming,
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
    #[arg(long, value_enum)]
    pub measure: MeasureName,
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

/// The measures that take `--k`, `--filter` and `--filter-stage`, as an error names them.
const STATE_COUNTS: &str = "state-count or smoothed-state-count";

impl CharacteriseArgs {
    /// Turns the flags into a validated configuration; flags of another measure are
    /// refused rather than ignored.
    pub fn config(&self) -> Result<CharacteriseConfig, CharacteriseError> {
        let misuse = |flag: &'static str, measure: &'static str| {
            Err(CharacteriseError::Param(
                crate::characterise::ParamError::NotApplicable {
                    name: flag,
                    measure,
                },
            ))
        };
        if self.radius.is_some() && self.measure != MeasureName::SmoothedStateCount {
            return misuse("--radius", "smoothed-state-count");
        }
        if self.measure != MeasureName::Hamming {
            for (flag, given) in [
                ("--threshold", self.threshold.is_some()),
                ("--stride", self.stride.is_some()),
            ] {
                if given {
                    return misuse(flag, "hamming");
                }
            }
        }
        let measure = match self.measure {
            MeasureName::SmoothedStateCount => {
                if self.windows.is_some() {
                    return misuse("--windows", "average-state");
                }
                let d = SmoothedStateCountParams::default();
                Measure::SmoothedStateCount(SmoothedStateCountParams {
                    k: self.k.unwrap_or(d.k),
                    filter: self.filter.unwrap_or(d.filter),
                    filter_stage: self.filter_stage.map_or(d.filter_stage, FilterStage::from),
                    radius: self.radius.unwrap_or(d.radius),
                })
            }
            MeasureName::Hamming => {
                for (flag, given, measure) in [
                    ("--k", self.k.is_some(), STATE_COUNTS),
                    ("--filter", self.filter.is_some(), STATE_COUNTS),
                    ("--filter-stage", self.filter_stage.is_some(), STATE_COUNTS),
                    ("--windows", self.windows.is_some(), "average-state"),
                ] {
                    if given {
                        return misuse(flag, measure);
                    }
                }
                let d = HammingParams::default();
                Measure::Hamming(HammingParams {
                    threshold: self.threshold.unwrap_or(d.threshold),
                    stride: self.stride.unwrap_or(d.stride),
                })
            }
            MeasureName::StateCount => {
                if self.windows.is_some() {
                    return misuse("--windows", "average-state");
                }
                let d = StateCountParams::default();
                Measure::StateCount(StateCountParams {
                    k: self.k.unwrap_or(d.k),
                    filter: self.filter.unwrap_or(d.filter),
                    filter_stage: self.filter_stage.map_or(d.filter_stage, FilterStage::from),
                })
            }
            MeasureName::AverageState | MeasureName::Domain => {
                for (flag, given) in [
                    ("--k", self.k.is_some()),
                    ("--filter", self.filter.is_some()),
                    ("--filter-stage", self.filter_stage.is_some()),
                ] {
                    if given {
                        return misuse(flag, STATE_COUNTS);
                    }
                }
                if self.measure == MeasureName::Domain {
                    if self.windows.is_some() {
                        return misuse("--windows", "average-state");
                    }
                    Measure::Domain
                } else {
                    Measure::AverageState(AverageStateParams {
                        windows: self
                            .windows
                            .unwrap_or(AverageStateParams::default().windows),
                    })
                }
            }
        };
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
