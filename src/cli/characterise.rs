//! `swarmtrace characterise`: the flags of one batch characterisation pass, validated into a
//! [`CharacteriseConfig`] (flags of another measure are refused), run by
//! [`crate::characterise::batch`].

use crate::characterise::batch::*;
use crate::characterise::io::{CharacteriseError, check_output_path};
use crate::characterise::{AverageStateParams, FilterStage, Measure, StateCountParams};
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `swarmtrace characterise`.
#[derive(Debug, clap::Args)]
pub struct CharacteriseArgs {
    /// The trace (Parquet, as written by `simulate`).
    #[arg(long)]
    pub traces: PathBuf,
    /// The measure: state-count, average-state or domain.
    #[arg(long)]
    pub measure: String,
    /// State count: discretisation levels K, 2..=255 [default: 3].
    #[arg(long, allow_negative_numbers = true)]
    pub k: Option<u32>,
    /// State count: filter threshold T in [0, 1) [default: 0.01].
    #[arg(long, allow_negative_numbers = true)]
    pub filter: Option<f64>,
    /// State count: where the filter applies, merged or per-sim [default: merged].
    #[arg(long)]
    pub filter_stage: Option<String>,
    /// Average state: number of time windows W, dividing the steps [default: 10].
    #[arg(long)]
    pub windows: Option<u32>,
    /// Output Parquet file.
    #[arg(long)]
    pub out: PathBuf,
}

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
        let measure = match self.measure.as_str() {
            "state-count" => {
                if self.windows.is_some() {
                    return misuse("--windows", "average-state");
                }
                let d = StateCountParams::default();
                let filter_stage = match self.filter_stage.as_deref() {
                    None | Some("merged") => FilterStage::Merged,
                    Some("per-sim") => FilterStage::PerSim,
                    Some(_) => {
                        return Err(CharacteriseError::Param(
                            crate::characterise::ParamError::Range {
                                name: "filter-stage",
                                value: self.filter_stage.clone().unwrap_or_default(),
                                expected: "merged or per-sim",
                            },
                        ));
                    }
                };
                Measure::StateCount(StateCountParams {
                    k: self.k.unwrap_or(d.k),
                    filter: self.filter.unwrap_or(d.filter),
                    filter_stage,
                })
            }
            "average-state" | "domain" => {
                for (flag, given) in [
                    ("--k", self.k.is_some()),
                    ("--filter", self.filter.is_some()),
                    ("--filter-stage", self.filter_stage.is_some()),
                ] {
                    if given {
                        return misuse(flag, "state-count");
                    }
                }
                if self.measure == "domain" {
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
            other => {
                return Err(CharacteriseError::Param(
                    crate::characterise::ParamError::Range {
                        name: "measure",
                        value: other.to_string(),
                        expected: "state-count, average-state or domain",
                    },
                ));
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
    eprintln!(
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
