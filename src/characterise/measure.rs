//! What every measure shares: the [`Measure`] enum and what it forwards to each measure
//! (name, parameters, distance, element names), the errors of parameters
//! ([`ParamError`]), the distances ([`DistanceKind`]), and the per-simulation partials and
//! characterisations of any measure ([`sim_partials`], [`merge_partials`],
//! [`characterise`]).

use serde::{Deserialize, Serialize};

use super::canonical::{Canonical, canonical_names};
use super::input::InputError;
use super::{
    AverageStateParams, BitSeq, HammingParams, SimBits, SimStateCount, SimStateLevels,
    SmoothedStateCountParams, StateCountParams, StateCounts, average_state, domain, domain_names,
    hamming, hamming_bit_names, merge_bits, merge_state_counts, merge_state_levels,
    sim_average_states, sim_bits, sim_domain_vectors, sim_state_counts, sim_state_levels,
    smoothed_state_count, state_count,
};
use crate::model::task::Task;
use crate::trace::TraceBatch;

/// Errors of measure parameters; each names the parameter (the pipeline key, which is also
/// the command-line flag) and the accepted range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A parameter is out of its range.
    #[error("{name} = {value} is out of range: expected {expected}")]
    Range {
        /// Parameter name.
        name: &'static str,
        /// The value given.
        value: String,
        /// The accepted range.
        expected: &'static str,
    },
    /// A parameter was given to a measure that does not use it.
    #[error("{name} applies only to --measure {measure}")]
    NotApplicable {
        /// Parameter (flag) name.
        name: &'static str,
        /// The measure that uses it.
        measure: &'static str,
    },
}

/// A distance between characterisations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DistanceKind {
    /// Bray-Curtis dissimilarity of state-count maps.
    BrayCurtis,
    /// Manhattan (L1) distance of vectors.
    Manhattan,
    /// Euclidean (L2) distance of vectors.
    Euclidean,
    /// Normalised Hamming distance of bit sequences: the fraction of bits that differ.
    Hamming,
}

impl DistanceKind {
    /// The name used in file metadata.
    pub fn name(self) -> &'static str {
        match self {
            DistanceKind::BrayCurtis => "bray-curtis",
            DistanceKind::Manhattan => "manhattan",
            DistanceKind::Euclidean => "euclidean",
            DistanceKind::Hamming => "hamming",
        }
    }
}

/// A measure with its parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "measure", content = "params", rename_all = "kebab-case")]
pub enum Measure {
    /// Combined state count.
    StateCount(StateCountParams),
    /// The combined state count smoothed by a similarity of states
    /// ([`smoothed_state_count`]); Bray-Curtis over the smoothed maps.
    SmoothedStateCount(SmoothedStateCountParams),
    /// Sampled average state.
    AverageState(AverageStateParams),
    /// The task's domain-dependent vector.
    Domain,
    /// Binarised sensor-effector sequence, compared by Hamming distance.
    Hamming(HammingParams),
}

impl Measure {
    /// The measure's name (`state-count`, `smoothed-state-count`, `average-state`,
    /// `domain`, `hamming`).
    pub fn name(&self) -> &'static str {
        match self {
            Measure::StateCount(_) => "state-count",
            Measure::SmoothedStateCount(_) => "smoothed-state-count",
            Measure::AverageState(_) => "average-state",
            Measure::Domain => "domain",
            Measure::Hamming(_) => "hamming",
        }
    }

    /// The measure's parameters as JSON (`{}` for the domain measure).
    pub fn params_json(&self) -> serde_json::Value {
        match self {
            Measure::StateCount(p) => serde_json::to_value(p).expect("params serialise"),
            Measure::SmoothedStateCount(p) => serde_json::to_value(p).expect("params serialise"),
            Measure::AverageState(p) => serde_json::to_value(p).expect("params serialise"),
            Measure::Domain => serde_json::json!({}),
            Measure::Hamming(p) => serde_json::to_value(p).expect("params serialise"),
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            Measure::StateCount(p) => p.validate(),
            Measure::SmoothedStateCount(p) => p.validate(),
            Measure::AverageState(p) => p.validate(),
            Measure::Domain => Ok(()),
            Measure::Hamming(p) => p.validate(),
        }
    }

    /// The distance paired with the measure (DESIGN section 6).
    pub fn distance(&self) -> DistanceKind {
        match self {
            Measure::StateCount(_) | Measure::SmoothedStateCount(_) => DistanceKind::BrayCurtis,
            Measure::AverageState(_) => DistanceKind::Manhattan,
            Measure::Domain => DistanceKind::Euclidean,
            Measure::Hamming(_) => DistanceKind::Hamming,
        }
    }

    /// Element names of the measure's vector (one window's worth for the average state);
    /// the canonical state vector's for the state count; the bits of one robot-step for
    /// the Hamming measure.
    pub fn element_names(&self, task: Task) -> &'static [&'static str] {
        match self {
            Measure::StateCount(_) | Measure::SmoothedStateCount(_) | Measure::AverageState(_) => {
                canonical_names(task)
            }
            Measure::Domain => domain_names(task),
            Measure::Hamming(_) => hamming_bit_names(task),
        }
    }

    /// Length of one characterisation vector (`None` for the state count's maps and for
    /// the Hamming measure's bit sequences, whose length depends on the simulations).
    pub fn vector_len(&self, task: Task) -> Option<usize> {
        match self {
            Measure::StateCount(_) | Measure::SmoothedStateCount(_) | Measure::Hamming(_) => None,
            Measure::AverageState(p) => Some(canonical_names(task).len() * p.windows as usize),
            Measure::Domain => Some(domain_names(task).len()),
        }
    }

    /// Bits per robot-step of the Hamming measure (`None` for the other measures).
    pub fn bits_per_robot_step(&self, task: Task) -> Option<usize> {
        match self {
            Measure::Hamming(_) => Some(hamming_bit_names(task).len()),
            _ => None,
        }
    }
}

/// What a measure's per-simulation partials ([`sim_partials`]) depend on: measures of the
/// same kind share them (the state-count filter applies only when merging).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PartialKind {
    /// State counts at K levels.
    StateCount(u32),
    /// State counts at K levels with each state's level vector (the smoothed state count).
    StateLevels(u32),
    /// Average states over W windows.
    AverageState(u32),
    /// The domain vector.
    Domain,
    /// Hamming bit sequences at a threshold (its f64 bits) and a stride.
    Hamming {
        /// `threshold.to_bits()`.
        threshold: u64,
        /// The stride.
        stride: u32,
    },
}

impl Measure {
    /// The kind of the measure's per-simulation partials.
    pub fn partial_kind(&self) -> PartialKind {
        match self {
            Measure::StateCount(p) => PartialKind::StateCount(p.k),
            Measure::SmoothedStateCount(p) => PartialKind::StateLevels(p.k),
            Measure::AverageState(p) => PartialKind::AverageState(p.windows),
            Measure::Domain => PartialKind::Domain,
            Measure::Hamming(p) => PartialKind::Hamming {
                threshold: p.threshold.to_bits(),
                stride: p.stride,
            },
        }
    }
}

/// One characterisation, of any measure.
#[derive(Clone, Debug, PartialEq)]
pub enum Characterisation {
    /// A state-count map.
    StateCounts(StateCounts),
    /// An average-state or domain vector.
    Vector(Vec<f64>),
    /// A Hamming bit sequence.
    Bits(BitSeq),
}

/// One simulation's characterisation vector before merging.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimVector {
    /// The individual.
    pub individual: u32,
    /// The simulation.
    pub sim: u32,
    /// The vector.
    pub values: Vec<f64>,
}

/// Element-wise mean of one individual's simulation vectors (all of one length).
pub fn merge_vectors(sims: &[SimVector]) -> Vec<f64> {
    let Some(first) = sims.first() else {
        return Vec::new();
    };
    let mut out = vec![0.0; first.values.len()];
    for s in sims {
        for (o, v) in out.iter_mut().zip(&s.values) {
            *o += v;
        }
    }
    let k = sims.len() as f64;
    out.iter_mut().for_each(|o| *o /= k);
    out
}

/// One simulation's partial characterisation, of any measure.
#[derive(Clone, Debug, PartialEq)]
pub enum SimPartial {
    /// A state-count partial.
    States(SimStateCount),
    /// A state-count partial with level vectors (the smoothed state count).
    Levels(SimStateLevels),
    /// A vector partial.
    Vector(SimVector),
    /// A Hamming bit-sequence partial.
    Bits(SimBits),
}

impl SimPartial {
    /// The individual.
    pub fn individual(&self) -> u32 {
        match self {
            SimPartial::States(s) => s.individual,
            SimPartial::Levels(s) => s.count.individual,
            SimPartial::Vector(v) => v.individual,
            SimPartial::Bits(b) => b.individual,
        }
    }

    /// The simulation.
    pub fn sim(&self) -> u32 {
        match self {
            SimPartial::States(s) => s.sim,
            SimPartial::Levels(s) => s.count.sim,
            SimPartial::Vector(v) => v.sim,
            SimPartial::Bits(b) => b.sim,
        }
    }
}

/// Per-simulation partials of `measure` for every simulation in `rows`.
pub fn sim_partials(
    rows: &TraceBatch,
    canon: &Canonical,
    measure: &Measure,
) -> Result<Vec<SimPartial>, InputError> {
    Ok(match measure {
        Measure::StateCount(p) => sim_state_counts(rows, canon, p.k)?
            .into_iter()
            .map(SimPartial::States)
            .collect(),
        Measure::SmoothedStateCount(p) => sim_state_levels(rows, canon, p.k)?
            .into_iter()
            .map(SimPartial::Levels)
            .collect(),
        Measure::AverageState(p) => sim_average_states(rows, canon, p)?
            .into_iter()
            .map(SimPartial::Vector)
            .collect(),
        Measure::Domain => sim_domain_vectors(rows, canon.task)?
            .into_iter()
            .map(SimPartial::Vector)
            .collect(),
        Measure::Hamming(p) => sim_bits(rows, canon, p)?
            .into_iter()
            .map(SimPartial::Bits)
            .collect(),
    })
}

/// Merges one individual's partials (all of `measure`'s kind).
pub fn merge_partials(partials: &[SimPartial], task: Task, measure: &Measure) -> Characterisation {
    match measure {
        Measure::StateCount(p) => {
            let sims: Vec<SimStateCount> = partials
                .iter()
                .filter_map(|s| match s {
                    SimPartial::States(s) => Some(s.clone()),
                    _ => None,
                })
                .collect();
            Characterisation::StateCounts(merge_state_counts(&sims, task.robots(), p))
        }
        Measure::SmoothedStateCount(p) => {
            let sims: Vec<SimStateLevels> = partials
                .iter()
                .filter_map(|s| match s {
                    SimPartial::Levels(s) => Some(s.clone()),
                    _ => None,
                })
                .collect();
            let n = canonical_names(task).len();
            Characterisation::StateCounts(merge_state_levels(&sims, task.robots(), n, p))
        }
        Measure::AverageState(_) | Measure::Domain => {
            let sims: Vec<SimVector> = partials
                .iter()
                .filter_map(|s| match s {
                    SimPartial::Vector(v) => Some(v.clone()),
                    _ => None,
                })
                .collect();
            Characterisation::Vector(merge_vectors(&sims))
        }
        Measure::Hamming(_) => {
            let sims: Vec<&SimBits> = partials
                .iter()
                .filter_map(|s| match s {
                    SimPartial::Bits(b) => Some(b),
                    _ => None,
                })
                .collect();
            Characterisation::Bits(merge_bits(&sims))
        }
    }
}

/// The characterisation of one individual's simulations in `rows` by `measure`.
pub fn characterise(
    rows: &TraceBatch,
    canon: &Canonical,
    measure: &Measure,
) -> Result<Characterisation, InputError> {
    Ok(match measure {
        Measure::StateCount(p) => Characterisation::StateCounts(state_count(rows, canon, p)?),
        Measure::SmoothedStateCount(p) => {
            Characterisation::StateCounts(smoothed_state_count(rows, canon, p)?)
        }
        Measure::AverageState(p) => Characterisation::Vector(average_state(rows, canon, p)?),
        Measure::Domain => Characterisation::Vector(domain(rows, canon.task)?),
        Measure::Hamming(p) => Characterisation::Bits(hamming::hamming_bits(rows, canon, p)?),
    })
}
