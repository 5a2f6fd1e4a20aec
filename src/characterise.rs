//! The characterisation stage (DESIGN section 6): behaviour characterisations computed from
//! trace rows alone, so they can be recomputed with any parameters without re-simulating.
//!
//! Four measures, each a pure function over a [`TraceBatch`] holding one individual's
//! simulations (the evolution loop calls them on in-memory batches; the `characterise`
//! command on row groups read from Parquet):
//!
//! - [`state_count`]: the combined state count, a sparse map from the Jenkins hash of the
//!   discretised canonical state vector to the time the swarm spent in that state;
//! - [`smoothed_state_count`]: the state count with each state's mass spread over the
//!   states within L1 distance < R of it (triangular kernel), so that Bray-Curtis credits
//!   similar states, not only identical ones ([`smooth_state_counts`]);
//! - [`average_state`]: the sampled average state, the canonical vector averaged over
//!   robots and `W` time windows;
//! - [`domain`]: the task's hand-made characterisation (DESIGN section 4);
//! - [`hamming::hamming_bits`]: Doncieux and Mouret's generic measure, every raw sensor
//!   and effector value of every sampled robot-step binarised at a threshold, the bits
//!   concatenated ([`hamming`]).
//!
//! Each measure is split into a per-simulation part ([`sim_state_counts`],
//! [`sim_average_states`], [`sim_domain_vectors`], [`sim_bits`]) and a merge
//! ([`merge_state_counts`], [`merge_vectors`], [`merge_bits`]), so a caller can characterise simulations
//! as they arrive and keep only their small partial results.
//!
//! The canonical state vector ([`Canonical`]) compresses each 8-sector array to four
//! values (the highest normalised proximity of the overlapping triples front {7,0,1},
//! left {1,2,3}, back {3,4,5}, right {5,6,7}) and normalises every value to [0, 1] with
//! its field's `min`/`max`: v' = clamp((v − min)/(max − min), 0, 1), in f64 from the
//! stored f32. Sectors are normalised before the maximum is taken (the two orders agree
//! whenever the sectors of an array share their range, as they do in every trace the
//! simulator writes).
//!
//! Rows must be ordered by (individual, sim, step, robot), every step holding the task's
//! robots 0..N, every simulation starting at step 0; [`sim_spans`] checks this and the
//! measures return an [`InputError`] rather than panic on any other input. Values are not
//! checked for being finite here (the simulator only writes finite values); the
//! `characterise` command checks them when it reads a file.
//!
//! Stage layer: imports [`crate::sim`] and below. Must not compute distances (that is
//! [`crate::distance`]) or simulate.

pub mod batch;

pub mod hamming;
pub mod io;
pub mod pages;

pub use hamming::{BitSeq, SimBits, hamming_bit_names, merge_bits, sim_bits};

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::model::geometry::{norm2, point_f32};
use crate::model::task::{EFFECTOR_NAMES, Task, half_diagonal, mean_distance_to_centre};
use crate::model::world::{ARENA, ENERGY_MAX, MAX_SPEED, RADIUS, ROBOT_RANGE, STATION};
use crate::trace::TraceBatch;

/// Errors of the pure characterisation functions: the rows or ranges given do not have the
/// shape a characterisation needs. Row numbers are indices into the batch.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InputError {
    /// The batch has no rows.
    #[error("no trace rows")]
    Empty,
    /// A column the measure reads is missing or has the wrong length.
    #[error("column `{column}` has {len} values, expected {expected} (one per row)")]
    ColumnLength {
        /// Column name.
        column: String,
        /// Values found.
        len: usize,
        /// Rows of the batch.
        expected: usize,
    },
    /// The batch has a different number of sensor columns than the task.
    #[error("{found} sensor columns, expected the {expected} of task {task}")]
    SensorColumns {
        /// Columns found.
        found: usize,
        /// Columns of the task.
        expected: usize,
        /// The task.
        task: Task,
    },
    /// A sensor or effector column has no usable `min`/`max` range.
    #[error("column `{column}`: {what}")]
    Range {
        /// Column name.
        column: String,
        /// What is wrong with its range.
        what: String,
    },
    /// A row's step or robot breaks the (step, robot) order of its simulation.
    #[error(
        "row {row} (individual {individual}, sim {sim}): step {step} robot {robot}, expected \
         step {expected_step} robot {expected_robot} (rows ordered by step then robot, \
         {robots} robots per step, from step 0)"
    )]
    Order {
        /// Row index in the batch.
        row: usize,
        /// Individual of the row.
        individual: u32,
        /// Simulation of the row.
        sim: u32,
        /// Step found.
        step: u32,
        /// Robot found.
        robot: u32,
        /// Step expected.
        expected_step: u32,
        /// Robot expected.
        expected_robot: u32,
        /// Robots per step of the task.
        robots: usize,
    },
    /// A simulation ends in the middle of a step.
    #[error(
        "row {row}: simulation (individual {individual}, sim {sim}) ends inside step {step} \
         with {seen} of {robots} robots"
    )]
    Incomplete {
        /// Index of the simulation's last row.
        row: usize,
        /// Individual.
        individual: u32,
        /// Simulation.
        sim: u32,
        /// The incomplete step.
        step: u32,
        /// Robots seen in it.
        seen: usize,
        /// Robots per step of the task.
        robots: usize,
    },
    /// Simulations are not in increasing (individual, sim) order.
    #[error(
        "row {row}: (individual {individual}, sim {sim}) follows (individual \
         {prev_individual}, sim {prev_sim}); rows must be ordered by individual then sim, \
         each simulation contiguous"
    )]
    SimOrder {
        /// First row of the offending simulation.
        row: usize,
        /// Its individual.
        individual: u32,
        /// Its simulation.
        sim: u32,
        /// The previous simulation's individual.
        prev_individual: u32,
        /// The previous simulation's index.
        prev_sim: u32,
    },
    /// A per-individual function was given rows of several individuals.
    #[error("rows of individuals {first} and {other}: one individual's rows expected")]
    SeveralIndividuals {
        /// The first individual.
        first: u32,
        /// Another one.
        other: u32,
    },
    /// A simulation's steps do not divide into the requested windows.
    #[error(
        "simulation (individual {individual}, sim {sim}) has {steps} steps, not divisible \
         by the {windows} windows"
    )]
    Windows {
        /// Individual.
        individual: u32,
        /// Simulation.
        sim: u32,
        /// Its steps.
        steps: u32,
        /// Windows requested.
        windows: u32,
    },
    /// A simulation is shorter than the domain characterisation's samples.
    #[error(
        "simulation (individual {individual}, sim {sim}) has {steps} steps, fewer than the \
         {samples} samples of the domain characterisation"
    )]
    TooShort {
        /// Individual.
        individual: u32,
        /// Simulation.
        sim: u32,
        /// Its steps.
        steps: u32,
        /// Samples needed.
        samples: u32,
    },
}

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

// ---------------------------------------------------------------------------------------
// Parameters and results

/// Where the state-count filter is applied.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilterStage {
    /// On the merged map of all simulations (DESIGN section 6; the authors' code).
    #[default]
    Merged,
    /// On each simulation's map before merging (a reading of the paper's Algorithm 1).
    PerSim,
}

impl FilterStage {
    /// The name used on the command line and in file metadata.
    pub fn name(self) -> &'static str {
        match self {
            FilterStage::Merged => "merged",
            FilterStage::PerSim => "per-sim",
        }
    }
}

/// Parameters of the combined state count.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct StateCountParams {
    /// Discretisation levels K per value, in 2..=255 (default 3). Each normalised value v'
    /// becomes round(v'·(K − 1)), half away from zero; 0xFF is left for the dead state.
    pub k: u32,
    /// Filter threshold T, a fraction of the total count in [0, 1) (default 0.01): states
    /// with count ≤ T·(sum of counts) are dropped.
    pub filter: f64,
    /// Where the filter applies (default [`FilterStage::Merged`]).
    #[serde(default)]
    pub filter_stage: FilterStage,
}

impl Default for StateCountParams {
    fn default() -> Self {
        StateCountParams {
            k: 3,
            filter: 0.01,
            filter_stage: FilterStage::Merged,
        }
    }
}

impl StateCountParams {
    /// Checks K ∈ 2..=255 and T ∈ [0, 1).
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(2..=255).contains(&self.k) {
            return Err(ParamError::Range {
                name: "k",
                value: self.k.to_string(),
                expected: "an integer in 2..=255",
            });
        }
        if !(0.0..1.0).contains(&self.filter) {
            return Err(ParamError::Range {
                name: "filter",
                value: self.filter.to_string(),
                expected: "a fraction in [0, 1)",
            });
        }
        Ok(())
    }
}

/// Radii R the smoothed state count accepts: 1..=[`MAX_RADIUS`].
pub const MAX_RADIUS: u32 = 3;

/// Parameters of the smoothed state count ([`smoothed_state_count`]): the combined state
/// count's K, T and filter stage, and the radius of the state similarity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct SmoothedStateCountParams {
    /// Discretisation levels K per value, in 2..=255 (default 3), as the state count's.
    pub k: u32,
    /// Filter threshold T in [0, 1) (default 0.01), as the state count's; applied before
    /// smoothing.
    pub filter: f64,
    /// Where the filter applies (default [`FilterStage::Merged`]).
    #[serde(default)]
    pub filter_stage: FilterStage,
    /// Radius R of the triangular kernel z(d) = max(0, 1 − d/R), d the L1 distance of two
    /// level vectors in levels; an integer in 1..=3 (default 2). R = 1 is the plain state
    /// count.
    pub radius: u32,
}

impl Default for SmoothedStateCountParams {
    fn default() -> Self {
        let d = StateCountParams::default();
        SmoothedStateCountParams {
            k: d.k,
            filter: d.filter,
            filter_stage: d.filter_stage,
            radius: 2,
        }
    }
}

impl SmoothedStateCountParams {
    /// The state count that is smoothed (K, T, filter stage).
    pub fn state_count(&self) -> StateCountParams {
        StateCountParams {
            k: self.k,
            filter: self.filter,
            filter_stage: self.filter_stage,
        }
    }

    /// Checks K ∈ 2..=255, T ∈ [0, 1) and R ∈ 1..=3.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.state_count().validate()?;
        if !(1..=MAX_RADIUS).contains(&self.radius) {
            return Err(ParamError::Range {
                name: "radius",
                value: self.radius.to_string(),
                expected: "an integer in 1..=3",
            });
        }
        Ok(())
    }
}

/// Parameters of the sampled average state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct AverageStateParams {
    /// Number of time windows W, ≥ 1 (default 10; the paper tries 1, 10 and 50). Every
    /// simulation's step count must be divisible by W.
    pub windows: u32,
}

impl Default for AverageStateParams {
    fn default() -> Self {
        AverageStateParams { windows: 10 }
    }
}

impl AverageStateParams {
    /// Checks W ≥ 1.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.windows == 0 {
            return Err(ParamError::Range {
                name: "windows",
                value: "0".into(),
                expected: "an integer ≥ 1 that divides the steps",
            });
        }
        Ok(())
    }
}

/// Parameters of the Hamming measure over binarised sensor-effector sequences (Doncieux
/// and Mouret's generic measure).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct HammingParams {
    /// Binarisation threshold on the normalised value, in [0, 1) (default 0.5): a sensor
    /// or effector value v gives bit 1 iff (v − min)/(max − min) > threshold.
    pub threshold: f64,
    /// Sampling stride in control steps, ≥ 1 (default 10, one sample per simulated
    /// second): steps 0, stride, 2·stride, … of each simulation are kept; 1 keeps every
    /// step. The characterisation's size and the distance's cost scale as 1/stride.
    pub stride: u32,
}

impl Default for HammingParams {
    fn default() -> Self {
        HammingParams {
            threshold: 0.5,
            stride: 10,
        }
    }
}

impl HammingParams {
    /// Checks threshold ∈ [0, 1) and stride ≥ 1.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(0.0..1.0).contains(&self.threshold) {
            return Err(ParamError::Range {
                name: "threshold",
                value: self.threshold.to_string(),
                expected: "a fraction in [0, 1)",
            });
        }
        if self.stride == 0 {
            return Err(ParamError::Range {
                name: "stride",
                value: "0".into(),
                expected: "an integer ≥ 1 (control steps between samples)",
            });
        }
        Ok(())
    }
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

/// A state-count characterisation: `(state hash, count)` sorted by state, counts > 0.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StateCounts {
    /// The states and their counts (robot-steps / N, summed over simulations and divided by
    /// their number), sorted by state, each state once.
    pub states: Vec<(u32, f64)>,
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

// ---------------------------------------------------------------------------------------
// Jenkins one-at-a-time

/// Jenkins' one-at-a-time hash of `bytes` (u32, wrapping arithmetic, start 0).
pub fn jenkins_one_at_a_time(bytes: &[u8]) -> u32 {
    let mut h = 0u32;
    for &b in bytes {
        h = jenkins_mix(h, b as u32);
    }
    jenkins_finish(h)
}

#[inline(always)]
fn jenkins_mix(h: u32, b: u32) -> u32 {
    let h = h.wrapping_add(b);
    let h = h.wrapping_add(h << 10);
    h ^ (h >> 6)
}

#[inline(always)]
fn jenkins_finish(h: u32) -> u32 {
    let h = h.wrapping_add(h << 3);
    let h = h ^ (h >> 11);
    h.wrapping_add(h << 15)
}

/// The state of a dead robot: the hash of `len` bytes 0xFF (no live state can produce a
/// 0xFF byte, since K ≤ 255 gives levels 0..=254).
pub fn dead_state(len: usize) -> u32 {
    let mut h = 0u32;
    for _ in 0..len {
        h = jenkins_mix(h, 0xFF);
    }
    jenkins_finish(h)
}

// ---------------------------------------------------------------------------------------
// The canonical state vector

/// Sector triples of the compression, in element order: front, left, back, right.
pub const TRIPLES: [[usize; 3]; 4] = [[7, 0, 1], [1, 2, 3], [3, 4, 5], [5, 6, 7]];

const AGGREGATION_CANONICAL: [&str; 12] = [
    "wall_front",
    "wall_left",
    "wall_back",
    "wall_right",
    "robot_front",
    "robot_left",
    "robot_back",
    "robot_right",
    "near",
    "left",
    "right",
    "halt",
];

const RESOURCE_SHARING_CANONICAL: [&str; 17] = [
    "wall_front",
    "wall_left",
    "wall_back",
    "wall_right",
    "robot_front",
    "robot_left",
    "robot_back",
    "robot_right",
    "station_front",
    "station_left",
    "station_back",
    "station_right",
    "on_station",
    "energy",
    "left",
    "right",
    "halt",
];

/// Names of the canonical state vector's elements of `task`, in order.
pub fn canonical_names(task: Task) -> &'static [&'static str] {
    match task {
        Task::Aggregation => &AGGREGATION_CANONICAL,
        Task::ResourceSharing => &RESOURCE_SHARING_CANONICAL,
    }
}

/// A value column of a trace batch.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Column {
    Sensor(usize),
    Effector(usize),
}

/// One source column of an element, with its normalisation.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Source {
    column: Column,
    /// Field `min`.
    lo: f64,
    /// Field `max − min` (> 0).
    span: f64,
}

/// One element of the canonical vector: one column, the maximum of a sector triple, the
/// effective stop, or an applied wheel speed.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Element {
    One(Source),
    Max3([Source; 3]),
    /// `halt` as the effective binary stop: 1 when the raw output is > 0.5, else 0 (the
    /// authors' `isHardStopped() ? 1 : −1`, normalised).
    Stop(Column),
    /// A wheel as applied: the output, or its middle (speed 0) when halted, normalised with
    /// the wheel's range (the authors read the kinematics' velocities). The column is
    /// `halt`'s.
    Wheel(Source, Column),
}

/// Raw `halt` outputs above this stop the robot (DESIGN section 3).
const HALT_THRESHOLD: f32 = 0.5;

/// The effector value of a halted robot's wheel: speed 0.
const WHEEL_AT_REST: f32 = 0.5;

/// The applied wheel output: `v`, or [`WHEEL_AT_REST`] when `halt` stops the robot.
#[inline(always)]
fn applied(v: f32, halt: f32) -> f32 {
    if halt > HALT_THRESHOLD {
        WHEEL_AT_REST
    } else {
        v
    }
}

/// The effective stop, normalised: 1 halted, 0 moving.
#[inline(always)]
fn stop(halt: f32) -> f64 {
    if halt > HALT_THRESHOLD { 1.0 } else { 0.0 }
}

/// The canonical state vector of a task with the value ranges of one trace: which columns
/// each element reads and how each is normalised.
#[derive(Clone, Debug, PartialEq)]
pub struct Canonical {
    task: Task,
    elements: Vec<Element>,
    /// Source column names, for error messages and projections.
    columns: Vec<&'static str>,
    /// Every raw sensor then effector column, in trace schema order, with its range (the
    /// Hamming measure binarises these, not the compressed vector).
    raw: Vec<Source>,
}

impl Canonical {
    /// The canonical vector of `task` with the `(min, max)` ranges of the trace's sensor
    /// and effector fields (as [`crate::trace::TraceReader::ranges`] gives them).
    pub fn new(task: Task, ranges: &BTreeMap<String, (f64, f64)>) -> Result<Self, InputError> {
        let sensors = task.sensor_names();
        let source = |name: &'static str| -> Result<Source, InputError> {
            let column = match sensors.iter().position(|&n| n == name) {
                Some(i) => Column::Sensor(i),
                None => Column::Effector(
                    EFFECTOR_NAMES
                        .iter()
                        .position(|&n| n == name)
                        .expect("canonical sources are task columns"),
                ),
            };
            let &(lo, hi) = ranges.get(name).ok_or_else(|| InputError::Range {
                column: name.to_string(),
                what: "no `min`/`max` range".into(),
            })?;
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(InputError::Range {
                    column: name.to_string(),
                    what: format!("range [{lo}, {hi}] is not a finite interval with max > min"),
                });
            }
            Ok(Source {
                column,
                lo,
                span: hi - lo,
            })
        };
        let find = |prefix: &str, sector: usize| -> &'static str {
            let name = format!("{prefix}{sector}");
            sensors
                .iter()
                .copied()
                .find(|&n| n == name)
                .expect("task has the sector column")
        };
        let mut arrays = vec!["s_wall_", "s_robot_"];
        if task.has_energy() {
            arrays.push("s_station_");
        }
        let mut names: Vec<&'static str> = Vec::new();
        let mut elements = Vec::new();
        for prefix in arrays {
            for t in TRIPLES {
                let cols = t.map(|s| find(prefix, s));
                names.extend(cols);
                elements.push(Element::Max3([
                    source(cols[0])?,
                    source(cols[1])?,
                    source(cols[2])?,
                ]));
            }
        }
        let singles: &[&'static str] = match task {
            Task::Aggregation => &["s_near", "e_left", "e_right", "e_halt"],
            Task::ResourceSharing => &["s_on_station", "s_energy", "e_left", "e_right", "e_halt"],
        };
        let halt = Column::Effector(2);
        for &n in singles {
            names.push(n);
            elements.push(match n {
                "e_halt" => {
                    source(n)?; // its range must still be present and valid
                    Element::Stop(halt)
                }
                "e_left" | "e_right" => {
                    names.push("e_halt");
                    Element::Wheel(source(n)?, halt)
                }
                _ => Element::One(source(n)?),
            });
        }
        debug_assert_eq!(elements.len(), canonical_names(task).len());
        let mut columns: Vec<&'static str> = Vec::new();
        for n in names {
            if !columns.contains(&n) {
                columns.push(n);
            }
        }
        let mut raw = Vec::with_capacity(sensors.len() + EFFECTOR_NAMES.len());
        for &n in sensors.iter().chain(&EFFECTOR_NAMES) {
            raw.push(source(n)?);
        }
        Ok(Canonical {
            task,
            elements,
            columns,
            raw,
        })
    }

    /// The canonical vector of `task` with the ranges the simulator writes in its trace
    /// schema ([`crate::trace::schema`]), for in-memory batches.
    pub fn for_task(task: Task) -> Self {
        let schema = crate::trace::schema(task);
        let mut ranges = BTreeMap::new();
        for f in schema.fields() {
            let md = f.metadata();
            if let (Some(lo), Some(hi)) = (md.get("min"), md.get("max")) {
                let lo: f64 = lo.parse().expect("schema min is numeric");
                let hi: f64 = hi.parse().expect("schema max is numeric");
                ranges.insert(f.name().to_string(), (lo, hi));
            }
        }
        Canonical::new(task, &ranges).expect("the trace schema has every range")
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// Number of elements n (12 for aggregation, 17 for resource sharing).
    pub fn len(&self) -> usize {
        self.elements.len()
    }

    /// Whether the vector has no elements (never, for a task).
    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }

    /// Element names, in order.
    pub fn names(&self) -> &'static [&'static str] {
        canonical_names(self.task)
    }

    /// The trace columns the vector reads (sensors and effectors), each once.
    pub fn columns(&self) -> &[&'static str] {
        &self.columns
    }

    /// The normalised canonical vector of row `row` (for tests and inspection; the
    /// measures compute it column-wise).
    pub fn vector(&self, rows: &TraceBatch, row: usize) -> Vec<f64> {
        self.elements
            .iter()
            .map(|e| match *e {
                Element::One(s) => norm(col(rows, s.column)[row], s),
                Element::Max3(s) => s
                    .iter()
                    .map(|s| norm(col(rows, s.column)[row], *s))
                    .fold(f64::NEG_INFINITY, f64::max),
                Element::Stop(h) => stop(col(rows, h)[row]),
                Element::Wheel(s, h) => {
                    norm(applied(col(rows, s.column)[row], col(rows, h)[row]), s)
                }
            })
            .collect()
    }

    /// Checks that the batch has the task's columns with one value per row.
    fn check_columns(&self, rows: &TraceBatch) -> Result<(), InputError> {
        let n = rows.len();
        if rows.sensors.len() != self.task.n_inputs() {
            return Err(InputError::SensorColumns {
                found: rows.sensors.len(),
                expected: self.task.n_inputs(),
                task: self.task,
            });
        }
        for (name, c) in self.task.sensor_names().iter().zip(&rows.sensors) {
            check_len(name, c.len(), n)?;
        }
        for (name, c) in EFFECTOR_NAMES.iter().zip(&rows.effectors) {
            check_len(name, c.len(), n)?;
        }
        Ok(())
    }
}

#[inline(always)]
fn col(rows: &TraceBatch, c: Column) -> &[f32] {
    match c {
        Column::Sensor(i) => &rows.sensors[i],
        Column::Effector(i) => &rows.effectors[i],
    }
}

/// v' = clamp((v − min)/(max − min), 0, 1) in f64.
#[inline(always)]
fn norm(v: f32, s: Source) -> f64 {
    ((v as f64 - s.lo) / s.span).clamp(0.0, 1.0)
}

/// round(x) half away from zero, for x ≥ 0 (x − trunc(x) is exact).
#[inline(always)]
fn level(x: f64) -> u32 {
    let t = x as u32;
    t + ((x - t as f64) >= 0.5) as u32
}

fn check_len(column: &str, len: usize, expected: usize) -> Result<(), InputError> {
    if len != expected {
        return Err(InputError::ColumnLength {
            column: column.to_string(),
            len,
            expected,
        });
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Row layout

/// The rows of one simulation in a batch: `steps · robots` rows from `start`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SimSpan {
    /// The individual.
    pub individual: u32,
    /// The simulation index.
    pub sim: u32,
    /// First row.
    pub start: usize,
    /// Steps (rows = steps · robots).
    pub steps: u32,
}

/// Splits a batch into its simulations, checking the row order: (individual, sim)
/// strictly increasing from one simulation to the next, and within a simulation every
/// step from 0 holding robots 0..`robots` in order.
pub fn sim_spans(rows: &TraceBatch, robots: usize) -> Result<Vec<SimSpan>, InputError> {
    let n = rows.len();
    if n == 0 {
        return Err(InputError::Empty);
    }
    for (name, len) in [
        ("individual", rows.individual.len()),
        ("sim", rows.sim.len()),
        ("robot", rows.robot.len()),
    ] {
        check_len(name, len, n)?;
    }
    let (ind, sim, step, robot) = (&rows.individual, &rows.sim, &rows.step, &rows.robot);
    let mut spans = Vec::new();
    let mut i = 0;
    while i < n {
        let (a, s) = (ind[i], sim[i]);
        if let Some(p) = spans.last().map(|p: &SimSpan| (p.individual, p.sim))
            && (a, s) <= p
        {
            return Err(InputError::SimOrder {
                row: i,
                individual: a,
                sim: s,
                prev_individual: p.0,
                prev_sim: p.1,
            });
        }
        let start = i;
        let mut end = i;
        while end < n && ind[end] == a && sim[end] == s {
            end += 1;
        }
        let len = end - start;
        // Fast check, branch-free per step; the slow loop below finds the exact fault.
        let mut bad = robots == 0 || len % robots != 0;
        if !bad {
            let steps = step[start..end].chunks_exact(robots);
            let bots = robot[start..end].chunks_exact(robots);
            for (t, (sc, rc)) in steps.zip(bots).enumerate() {
                let mut b = false;
                for (r, (&st, &ro)) in sc.iter().zip(rc).enumerate() {
                    b |= (st != t as u32) | (ro != r as u32);
                }
                bad |= b;
            }
        }
        if bad {
            return Err(layout_fault(rows, start, end, robots));
        }
        let t = (len / robots) as u32;
        i = end;
        spans.push(SimSpan {
            individual: a,
            sim: s,
            start,
            steps: t,
        });
    }
    Ok(spans)
}

/// The exact ordering fault of the simulation in rows `start..end` (which the fast check
/// found faulty).
fn layout_fault(rows: &TraceBatch, start: usize, end: usize, robots: usize) -> InputError {
    let (a, s) = (rows.individual[start], rows.sim[start]);
    let nr = robots as u32;
    let (mut t, mut r) = (0u32, 0u32);
    for i in start..end {
        if rows.step[i] != t || rows.robot[i] != r {
            return InputError::Order {
                row: i,
                individual: a,
                sim: s,
                step: rows.step[i],
                robot: rows.robot[i],
                expected_step: t,
                expected_robot: r,
                robots,
            };
        }
        r += 1;
        if r == nr {
            r = 0;
            t += 1;
        }
    }
    InputError::Incomplete {
        row: end - 1,
        individual: a,
        sim: s,
        step: t,
        seen: r as usize,
        robots,
    }
}

// ---------------------------------------------------------------------------------------
// Combined state count

/// One simulation's state count before merging: integer robot-step counts per state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimStateCount {
    /// The individual.
    pub individual: u32,
    /// The simulation.
    pub sim: u32,
    /// Robot-steps of the simulation (steps · N, dead robots included).
    pub robot_steps: u64,
    /// `(state, robot-steps in it)`, sorted by state.
    pub counts: Vec<(u32, u32)>,
}

/// Rows hashed per pass over the columns (keeps the scratch buffers in L1).
const CHUNK: usize = 1024;

/// An open-addressing counter of u32 keys (count 0 marks an empty slot). Its iteration
/// order never reaches an output: [`CountTable::drain_sorted`] sorts by key.
struct CountTable {
    keys: Vec<u32>,
    counts: Vec<u32>,
    used: Vec<u32>,
    /// The first row of each key, per slot; empty unless [`CountTable::add_first`] is used
    /// (the plain state count never touches it).
    first: Vec<u32>,
    bits: u32,
}

impl CountTable {
    fn new() -> Self {
        let bits = 10;
        CountTable {
            keys: vec![0; 1 << bits],
            counts: vec![0; 1 << bits],
            used: Vec::new(),
            first: Vec::new(),
            bits,
        }
    }

    #[inline(always)]
    fn slot(&self, key: u32) -> usize {
        (key.wrapping_mul(0x9E37_79B9) >> (32 - self.bits)) as usize
    }

    #[inline]
    fn add(&mut self, key: u32) {
        let mask = (1usize << self.bits) - 1;
        let mut i = self.slot(key);
        loop {
            let c = self.counts[i];
            if c == 0 {
                self.keys[i] = key;
                self.counts[i] = 1;
                self.used.push(i as u32);
                if self.used.len() * 2 > self.keys.len() {
                    self.grow();
                }
                return;
            }
            if self.keys[i] == key {
                self.counts[i] = c + 1;
                return;
            }
            i = (i + 1) & mask;
        }
    }

    /// [`CountTable::add`], also recording `row` when `key` is new.
    #[inline]
    fn add_first(&mut self, key: u32, row: u32) {
        if self.first.len() != self.keys.len() {
            self.first.resize(self.keys.len(), 0);
        }
        let mask = (1usize << self.bits) - 1;
        let mut i = self.slot(key);
        loop {
            let c = self.counts[i];
            if c == 0 {
                self.keys[i] = key;
                self.counts[i] = 1;
                self.first[i] = row;
                self.used.push(i as u32);
                if self.used.len() * 2 > self.keys.len() {
                    self.grow();
                }
                return;
            }
            if self.keys[i] == key {
                self.counts[i] = c + 1;
                return;
            }
            i = (i + 1) & mask;
        }
    }

    fn grow(&mut self) {
        let with_first = !self.first.is_empty();
        let entries: Vec<(u32, u32, u32)> = self
            .used
            .iter()
            .map(|&i| {
                let i = i as usize;
                let f = if with_first { self.first[i] } else { 0 };
                (self.keys[i], self.counts[i], f)
            })
            .collect();
        self.bits += 1;
        self.keys = vec![0; 1 << self.bits];
        self.counts = vec![0; 1 << self.bits];
        if with_first {
            self.first = vec![0; 1 << self.bits];
        }
        self.used.clear();
        let mask = (1usize << self.bits) - 1;
        for (k, c, f) in entries {
            let mut i = self.slot(k);
            while self.counts[i] != 0 {
                i = (i + 1) & mask;
            }
            self.keys[i] = k;
            self.counts[i] = c;
            if with_first {
                self.first[i] = f;
            }
            self.used.push(i as u32);
        }
    }

    /// [`CountTable::drain_sorted`] with each key's first row (the table must have been
    /// filled with [`CountTable::add_first`]).
    fn drain_sorted_first(&mut self, out: &mut Vec<(u32, u32, u32)>) {
        out.clear();
        for &i in &self.used {
            let i = i as usize;
            out.push((self.keys[i], self.counts[i], self.first[i]));
            self.counts[i] = 0;
        }
        self.used.clear();
        out.sort_unstable_by_key(|&(k, _, _)| k);
    }

    /// Moves the entries into `out`, sorted by key, and empties the table.
    fn drain_sorted(&mut self, out: &mut Vec<(u32, u32)>) {
        out.clear();
        for &i in &self.used {
            let i = i as usize;
            out.push((self.keys[i], self.counts[i]));
            self.counts[i] = 0;
        }
        self.used.clear();
        out.sort_unstable_by_key(|&(k, _)| k);
    }
}

/// Most thresholds a source keeps: K ≤ [`MAX_THRESHOLDS`] + 1 uses the threshold kernel,
/// larger K the direct f64 kernel (same results, slower).
const MAX_THRESHOLDS: usize = 8;

/// The level of a stored value at K levels, by the definition: round(v'·(K − 1)) half away
/// from zero, v' = clamp((v − min)/(max − min), 0, 1) in f64.
#[inline(always)]
fn level_of(v: f32, s: Source, km1: f64) -> u32 {
    level(norm(v, s) * km1)
}

/// f32 → u32 preserving the order of finite values (and of ±0 as −0 < +0).
fn ordered_key(v: f32) -> u32 {
    let b = v.to_bits();
    if b >> 31 == 1 { !b } else { b | 0x8000_0000 }
}

fn from_ordered_key(k: u32) -> f32 {
    if k >> 31 == 1 {
        f32::from_bits(k & 0x7fff_ffff)
    } else {
        f32::from_bits(!k)
    }
}

/// Thresholds t_1..t_{K−1} of a source such that, for every finite stored value v,
/// level_of(v) = #{j : v ≥ t_j}. level_of is non-decreasing in v (each step of the
/// normalisation is a correctly rounded monotone operation), so t_j is the smallest
/// finite f32 with level ≥ j, found by bisection over the ordered f32 values.
fn thresholds(s: Source, km1: u32) -> [f32; MAX_THRESHOLDS] {
    let mut t = [f32::INFINITY; MAX_THRESHOLDS];
    let k = km1 as f64;
    for (j, tj) in t.iter_mut().enumerate().take(km1 as usize) {
        let want = j as u32 + 1;
        let (mut lo, mut hi) = (ordered_key(-f32::MAX), ordered_key(f32::MAX));
        if level_of(f32::MAX, s, k) < want {
            continue;
        }
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if level_of(from_ordered_key(mid), s, k) >= want {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        *tj = from_ordered_key(lo);
    }
    t
}

/// An element of the canonical vector prepared for the threshold kernel.
#[derive(Clone, Copy, Debug)]
enum LevelElement {
    One(Column, [f32; MAX_THRESHOLDS]),
    /// A triple whose sources share their range: the level of the f32 maximum.
    Max3Shared([Column; 3], [f32; MAX_THRESHOLDS]),
    /// A triple of different ranges: the maximum of the three levels.
    Max3([Column; 3], [[f32; MAX_THRESHOLDS]; 3]),
    /// The effective stop: level K − 1 halted, 0 moving.
    Stop(Column, u32),
    /// An applied wheel speed (wheel column, halt column).
    Wheel(Column, Column, [f32; MAX_THRESHOLDS]),
}

fn level_elements(canon: &Canonical, km1: u32) -> Vec<LevelElement> {
    canon
        .elements
        .iter()
        .map(|e| match *e {
            Element::One(s) => LevelElement::One(s.column, thresholds(s, km1)),
            Element::Stop(h) => LevelElement::Stop(h, km1),
            Element::Wheel(s, h) => LevelElement::Wheel(s.column, h, thresholds(s, km1)),
            Element::Max3(s) => {
                let cols = s.map(|s| s.column);
                if s.iter().all(|x| (x.lo, x.span) == (s[0].lo, s[0].span)) {
                    LevelElement::Max3Shared(cols, thresholds(s[0], km1))
                } else {
                    LevelElement::Max3(cols, s.map(|s| thresholds(s, km1)))
                }
            }
        })
        .collect()
}

#[inline(always)]
fn count_at_least<const L: usize>(v: f32, t: &[f32; MAX_THRESHOLDS]) -> u32 {
    let mut d = 0;
    for tj in &t[..L] {
        d += (v >= *tj) as u32;
    }
    d
}

/// Hashes rows `start..start + h.len()` into `h` with the threshold kernel at K = L + 1:
/// the Jenkins hash of the discretised canonical vector, or `dead`.
#[inline(always)]
fn hash_chunk_levels<const L: usize>(
    rows: &TraceBatch,
    elems: &[LevelElement],
    dead: u32,
    start: usize,
    h: &mut [u32],
) {
    let len = h.len();
    h.fill(0);
    for e in elems {
        match e {
            LevelElement::One(c, t) => {
                let c = &col(rows, *c)[start..start + len];
                for (hv, &v) in h.iter_mut().zip(c) {
                    *hv = jenkins_mix(*hv, count_at_least::<L>(v, t));
                }
            }
            LevelElement::Max3Shared([c0, c1, c2], t) => {
                let c0 = &col(rows, *c0)[start..start + len];
                let c1 = &col(rows, *c1)[start..start + len];
                let c2 = &col(rows, *c2)[start..start + len];
                for (((hv, &a), &b), &c) in h.iter_mut().zip(c0).zip(c1).zip(c2) {
                    *hv = jenkins_mix(*hv, count_at_least::<L>(a.max(b).max(c), t));
                }
            }
            LevelElement::Max3([c0, c1, c2], [t0, t1, t2]) => {
                let c0 = &col(rows, *c0)[start..start + len];
                let c1 = &col(rows, *c1)[start..start + len];
                let c2 = &col(rows, *c2)[start..start + len];
                for (((hv, &a), &b), &c) in h.iter_mut().zip(c0).zip(c1).zip(c2) {
                    let d = count_at_least::<L>(a, t0)
                        .max(count_at_least::<L>(b, t1))
                        .max(count_at_least::<L>(c, t2));
                    *hv = jenkins_mix(*hv, d);
                }
            }
            LevelElement::Stop(c, km1) => {
                let c = &col(rows, *c)[start..start + len];
                for (hv, &v) in h.iter_mut().zip(c) {
                    *hv = jenkins_mix(*hv, (v > HALT_THRESHOLD) as u32 * km1);
                }
            }
            LevelElement::Wheel(w, s, t) => {
                let w = &col(rows, *w)[start..start + len];
                let s = &col(rows, *s)[start..start + len];
                for ((hv, &v), &halt) in h.iter_mut().zip(w).zip(s) {
                    *hv = jenkins_mix(*hv, count_at_least::<L>(applied(v, halt), t));
                }
            }
        }
    }
    finish_chunk(rows, dead, start, h);
}

#[inline(always)]
fn finish_chunk(rows: &TraceBatch, dead: u32, start: usize, h: &mut [u32]) {
    let alive = &rows.alive[start..start + h.len()];
    for (hv, &a) in h.iter_mut().zip(alive) {
        let f = jenkins_finish(*hv);
        *hv = if a { f } else { dead };
    }
}

/// The direct kernel (any K): the definition, computed per value in f64.
#[inline(always)]
fn hash_chunk_direct(
    rows: &TraceBatch,
    canon: &Canonical,
    km1: f64,
    dead: u32,
    start: usize,
    h: &mut [u32],
) {
    let len = h.len();
    h.fill(0);
    for e in &canon.elements {
        match *e {
            Element::One(s) => {
                let c = &col(rows, s.column)[start..start + len];
                for (hv, &v) in h.iter_mut().zip(c) {
                    *hv = jenkins_mix(*hv, level(norm(v, s) * km1));
                }
            }
            Element::Max3([s0, s1, s2]) => {
                let c0 = &col(rows, s0.column)[start..start + len];
                let c1 = &col(rows, s1.column)[start..start + len];
                let c2 = &col(rows, s2.column)[start..start + len];
                for (((hv, &a), &b), &c) in h.iter_mut().zip(c0).zip(c1).zip(c2) {
                    let v = norm(a, s0).max(norm(b, s1)).max(norm(c, s2));
                    *hv = jenkins_mix(*hv, level(v * km1));
                }
            }
            Element::Stop(c) => {
                let c = &col(rows, c)[start..start + len];
                for (hv, &v) in h.iter_mut().zip(c) {
                    *hv = jenkins_mix(*hv, level(stop(v) * km1));
                }
            }
            Element::Wheel(s, hc) => {
                let w = &col(rows, s.column)[start..start + len];
                let hc = &col(rows, hc)[start..start + len];
                for ((hv, &v), &halt) in h.iter_mut().zip(w).zip(hc) {
                    *hv = jenkins_mix(*hv, level(norm(applied(v, halt), s) * km1));
                }
            }
        }
    }
    finish_chunk(rows, dead, start, h);
}

/// How a chunk is hashed: the threshold kernel for small K, the direct one otherwise.
enum Hasher<'a> {
    Levels(u32, Vec<LevelElement>),
    Direct(&'a Canonical, f64),
}

impl Hasher<'_> {
    #[inline(always)]
    fn hash_generic(&self, rows: &TraceBatch, dead: u32, start: usize, h: &mut [u32]) {
        match self {
            Hasher::Levels(km1, e) => match km1 {
                1 => hash_chunk_levels::<1>(rows, e, dead, start, h),
                2 => hash_chunk_levels::<2>(rows, e, dead, start, h),
                3 => hash_chunk_levels::<3>(rows, e, dead, start, h),
                4 => hash_chunk_levels::<4>(rows, e, dead, start, h),
                5 => hash_chunk_levels::<5>(rows, e, dead, start, h),
                6 => hash_chunk_levels::<6>(rows, e, dead, start, h),
                7 => hash_chunk_levels::<7>(rows, e, dead, start, h),
                _ => hash_chunk_levels::<8>(rows, e, dead, start, h),
            },
            Hasher::Direct(c, km1) => hash_chunk_direct(rows, c, *km1, dead, start, h),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn hash_avx2(&self, rows: &TraceBatch, dead: u32, start: usize, h: &mut [u32]) {
        self.hash_generic(rows, dead, start, h)
    }

    /// Hashes a chunk, with AVX2 code where the CPU has it (same results: the kernels use
    /// only exactly rounded operations, in the same order).
    fn hash(&self, rows: &TraceBatch, dead: u32, start: usize, h: &mut [u32]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.hash_avx2(rows, dead, start, h) };
        }
        self.hash_generic(rows, dead, start, h)
    }
}

/// Per-simulation state counts of every simulation in `rows` (any individuals, ordered),
/// at K levels (`k` in 2..=255). Reads the id columns, `alive`, the sensors and effectors.
pub fn sim_state_counts(
    rows: &TraceBatch,
    canon: &Canonical,
    k: u32,
) -> Result<Vec<SimStateCount>, InputError> {
    let spans = sim_spans(rows, canon.task.robots())?;
    canon.check_columns(rows)?;
    check_len("alive", rows.alive.len(), rows.len())?;
    let km1 = k.clamp(2, 255) - 1;
    let hasher = if km1 as usize <= MAX_THRESHOLDS {
        Hasher::Levels(km1, level_elements(canon, km1))
    } else {
        Hasher::Direct(canon, km1 as f64)
    };
    Ok(count_spans(rows, canon, &spans, &hasher))
}

fn count_spans(
    rows: &TraceBatch,
    canon: &Canonical,
    spans: &[SimSpan],
    hasher: &Hasher,
) -> Vec<SimStateCount> {
    let dead = dead_state(canon.len());
    let robots = canon.task.robots();
    let mut table = CountTable::new();
    let mut h = [0u32; CHUNK];
    let mut out = Vec::with_capacity(spans.len());
    for sp in spans {
        let end = sp.start + sp.steps as usize * robots;
        let mut a = sp.start;
        while a < end {
            let len = CHUNK.min(end - a);
            let hs = &mut h[..len];
            hasher.hash(rows, dead, a, hs);
            for &v in hs.iter() {
                table.add(v);
            }
            a += len;
        }
        let mut counts = Vec::new();
        table.drain_sorted(&mut counts);
        out.push(SimStateCount {
            individual: sp.individual,
            sim: sp.sim,
            robot_steps: (end - sp.start) as u64,
            counts,
        });
    }
    out
}

/// [`sim_state_counts`] with the direct f64 kernel at every K (a reference for tests and
/// benchmarks; same results).
pub fn sim_state_counts_direct(
    rows: &TraceBatch,
    canon: &Canonical,
    k: u32,
) -> Result<Vec<SimStateCount>, InputError> {
    let spans = sim_spans(rows, canon.task.robots())?;
    canon.check_columns(rows)?;
    check_len("alive", rows.alive.len(), rows.len())?;
    let km1 = (k.clamp(2, 255) - 1) as f64;
    Ok(count_spans(
        rows,
        canon,
        &spans,
        &Hasher::Direct(canon, km1),
    ))
}

/// Merges one individual's simulations (DESIGN section 6): counts are summed and divided
/// by the number of simulations, each robot-step weighing 1/N (`robots`); states with
/// count ≤ T·(sum of counts) are dropped, on the merged map or on each simulation's map
/// as `p.filter_stage` says.
///
/// Counts are kept as integer robot-steps until the end, so the filter compares exact
/// integers (n ≤ T·total, one f64 product) and each count is one division,
/// n / (N · sims): the result does not depend on the order of simulations or rows.
pub fn merge_state_counts(
    sims: &[SimStateCount],
    robots: usize,
    p: &StateCountParams,
) -> StateCounts {
    if sims.is_empty() {
        return StateCounts::default();
    }
    let mut all: Vec<(u32, u64)> = Vec::new();
    for s in sims {
        match p.filter_stage {
            FilterStage::Merged => all.extend(s.counts.iter().map(|&(h, n)| (h, n as u64))),
            FilterStage::PerSim => {
                let thr = p.filter * s.robot_steps as f64;
                all.extend(
                    s.counts
                        .iter()
                        .filter(|&&(_, n)| n as f64 > thr)
                        .map(|&(h, n)| (h, n as u64)),
                );
            }
        }
    }
    all.sort_unstable_by_key(|&(h, _)| h);
    let mut merged: Vec<(u32, u64)> = Vec::with_capacity(all.len());
    for (h, n) in all {
        match merged.last_mut() {
            Some((lh, ln)) if *lh == h => *ln += n,
            _ => merged.push((h, n)),
        }
    }
    if p.filter_stage == FilterStage::Merged {
        let total: u64 = sims.iter().map(|s| s.robot_steps).sum();
        let thr = p.filter * total as f64;
        merged.retain(|&(_, n)| n as f64 > thr);
    }
    let denom = robots as f64 * sims.len() as f64;
    StateCounts {
        states: merged
            .into_iter()
            .map(|(h, n)| (h, n as f64 / denom))
            .collect(),
    }
}

/// The combined state count of one individual's simulations in `rows`.
pub fn state_count(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &StateCountParams,
) -> Result<StateCounts, InputError> {
    let sims = sim_state_counts(rows, canon, p.k)?;
    one_individual_sims(&sims.iter().map(|s| s.individual).collect::<Vec<_>>())?;
    Ok(merge_state_counts(&sims, canon.task.robots(), p))
}

fn one_individual_sims(individuals: &[u32]) -> Result<(), InputError> {
    let first = individuals[0];
    match individuals.iter().find(|&&i| i != first) {
        Some(&other) => Err(InputError::SeveralIndividuals { first, other }),
        None => Ok(()),
    }
}

// ---------------------------------------------------------------------------------------
// Smoothed state count

/// One simulation's state count with the level vector of each of its states: what the
/// smoothed state count needs before merging.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimStateLevels {
    /// The state count, exactly [`sim_state_counts`]'s.
    pub count: SimStateCount,
    /// The discretised level vector of each state of `count.counts`, in that order, n
    /// bytes each (n bytes 0xFF for the dead state): the levels of the first row of the
    /// simulation that reached the state (on a hash collision, the first vector seen).
    pub levels: Vec<u8>,
}

/// The level bytes of one row by the definition (the direct kernel, which the threshold
/// kernel equals), or n bytes 0xFF for a dead robot.
fn row_levels(rows: &TraceBatch, canon: &Canonical, km1: f64, row: usize, out: &mut Vec<u8>) {
    if !rows.alive[row] {
        out.extend(std::iter::repeat_n(0xFF, canon.len()));
        return;
    }
    for e in &canon.elements {
        let l = match *e {
            Element::One(s) => level(norm(col(rows, s.column)[row], s) * km1),
            Element::Max3([s0, s1, s2]) => {
                let v = norm(col(rows, s0.column)[row], s0)
                    .max(norm(col(rows, s1.column)[row], s1))
                    .max(norm(col(rows, s2.column)[row], s2));
                level(v * km1)
            }
            Element::Stop(c) => level(stop(col(rows, c)[row]) * km1),
            Element::Wheel(s, h) => {
                level(norm(applied(col(rows, s.column)[row], col(rows, h)[row]), s) * km1)
            }
        };
        out.push(l as u8);
    }
}

/// Per-simulation state counts with level vectors ([`SimStateLevels`]) of every
/// simulation in `rows`, at K levels. The counts are [`sim_state_counts`]'s, by the same
/// kernels; the count table also records the first row of each new state, whose level
/// vector is then computed once.
pub fn sim_state_levels(
    rows: &TraceBatch,
    canon: &Canonical,
    k: u32,
) -> Result<Vec<SimStateLevels>, InputError> {
    let spans = sim_spans(rows, canon.task.robots())?;
    canon.check_columns(rows)?;
    check_len("alive", rows.alive.len(), rows.len())?;
    let km1 = k.clamp(2, 255) - 1;
    let hasher = if km1 as usize <= MAX_THRESHOLDS {
        Hasher::Levels(km1, level_elements(canon, km1))
    } else {
        Hasher::Direct(canon, km1 as f64)
    };
    let dead = dead_state(canon.len());
    let robots = canon.task.robots();
    let mut table = CountTable::new();
    let mut h = [0u32; CHUNK];
    let mut drained = Vec::new();
    let mut out = Vec::with_capacity(spans.len());
    for sp in spans {
        let end = sp.start + sp.steps as usize * robots;
        let mut a = sp.start;
        while a < end {
            let len = CHUNK.min(end - a);
            let hs = &mut h[..len];
            hasher.hash(rows, dead, a, hs);
            for (j, &v) in hs.iter().enumerate() {
                table.add_first(v, (a - sp.start + j) as u32);
            }
            a += len;
        }
        table.drain_sorted_first(&mut drained);
        let mut levels = Vec::with_capacity(drained.len() * canon.len());
        for &(state, _, first) in &drained {
            let at = levels.len();
            row_levels(
                rows,
                canon,
                km1 as f64,
                sp.start + first as usize,
                &mut levels,
            );
            debug_assert_eq!(jenkins_one_at_a_time(&levels[at..]), state);
        }
        out.push(SimStateLevels {
            count: SimStateCount {
                individual: sp.individual,
                sim: sp.sim,
                robot_steps: (end - sp.start) as u64,
                counts: drained.iter().map(|&(s, n, _)| (s, n)).collect(),
            },
            levels,
        });
    }
    Ok(out)
}

/// Enumerates every level vector u of [0, `km1`]^n within L1 distance ≤ `budget` of `v`,
/// in a fixed order (element by element, each element's change from −budget to +budget),
/// calling `f(hash of u, distance)`. `h` is the Jenkins state of `v[..i]`'s choices.
fn for_each_neighbour(
    v: &[u8],
    km1: i32,
    budget: u32,
    i: usize,
    h: u32,
    d: u32,
    f: &mut impl FnMut(u32, u32),
) {
    if i == v.len() {
        f(jenkins_finish(h), d);
        return;
    }
    let left = (budget - d) as i32;
    if left == 0 {
        // The rest of the vector is unchanged.
        let h = v[i..].iter().fold(h, |h, &b| jenkins_mix(h, b as u32));
        f(jenkins_finish(h), d);
        return;
    }
    let x = v[i] as i32;
    for delta in -left..=left {
        let y = x + delta;
        if (0..=km1).contains(&y) {
            let h = jenkins_mix(h, y as u32);
            for_each_neighbour(v, km1, budget, i + 1, h, d + delta.unsigned_abs(), f);
        }
    }
}

/// The smoothed map Za of a filtered state map a (DESIGN of the smoothed state count,
/// `docs/characterise.md`): Za[u] = Σ_s a_s · z(‖v_u − v_s‖₁) over every level vector u
/// of [0, K−1]^n within L1 distance < R of some state s of a, with the triangular kernel
/// z(d) = max(0, 1 − d/R), computed as (R − d)/R; u is keyed by the Jenkins hash of its
/// bytes, as the state count keys states. The dead state (n bytes 0xFF) is similar only
/// to itself. Neighbourhoods are enumerated exactly (levels stay in 0..K−1); every Za[u]
/// is summed in the order of the states s of `states` (sorted by hash), so the result is
/// byte-stable; a neighbour whose hash collides with another's merges its mass with it,
/// as in the state count. R = 1 returns `states` bit for bit (z(0) = 1).
///
/// `states` is sorted by state with positive counts; `levels` holds n bytes per state,
/// in the same order (`n` is the dimension: 12 or 17 for the tasks, anything ≥ 1 here).
///
/// # Panics
/// If `levels.len() != n · states.len()`, or `radius` is 0.
pub fn smooth_state_counts(
    states: &[(u32, f64)],
    levels: &[u8],
    n: usize,
    k: u32,
    radius: u32,
) -> StateCounts {
    assert_eq!(levels.len(), n * states.len(), "n level bytes per state");
    assert!(radius >= 1, "radius ≥ 1");
    let km1 = k.clamp(2, 255) as i32 - 1;
    let r = radius as f64;
    let weights: Vec<f64> = (0..radius).map(|d| (radius - d) as f64 / r).collect();
    let mut contrib: Vec<(u32, f64)> = Vec::new();
    for (&(s, a), v) in states.iter().zip(levels.chunks_exact(n.max(1))) {
        if v.iter().all(|&b| b == 0xFF) {
            contrib.push((s, a));
            continue;
        }
        for_each_neighbour(v, km1, radius - 1, 0, 0, 0, &mut |u, d| {
            contrib.push((u, a * weights[d as usize]));
        });
    }
    // Stable: the contributions to one u stay in the order of the states s.
    contrib.sort_by_key(|&(u, _)| u);
    let mut out: Vec<(u32, f64)> = Vec::with_capacity(contrib.len());
    for (u, c) in contrib {
        match out.last_mut() {
            Some((lu, lc)) if *lu == u => *lc += c,
            _ => out.push((u, c)),
        }
    }
    StateCounts { states: out }
}

/// Merges one individual's simulations into the smoothed state count: the state count's
/// merge and filter ([`merge_state_counts`] with K, T and the filter stage of `p`, the
/// same bits), then [`smooth_state_counts`] of the filtered map at radius R, each kept
/// state with the level vector of the first simulation (in the order given) holding it.
/// `n` is the canonical vector's length.
pub fn merge_state_levels(
    sims: &[SimStateLevels],
    robots: usize,
    n: usize,
    p: &SmoothedStateCountParams,
) -> StateCounts {
    let counts: Vec<SimStateCount> = sims.iter().map(|s| s.count.clone()).collect();
    let a = merge_state_counts(&counts, robots, &p.state_count());
    let mut levels = Vec::with_capacity(a.states.len() * n);
    for &(h, _) in &a.states {
        let v = sims
            .iter()
            .find_map(|s| {
                let i = s.count.counts.binary_search_by_key(&h, |c| c.0).ok()?;
                s.levels.get(i * n..(i + 1) * n)
            })
            .expect("every merged state comes from a simulation that holds its levels");
        levels.extend_from_slice(v);
    }
    smooth_state_counts(&a.states, &levels, n, p.k, p.radius)
}

/// The smoothed state count of one individual's simulations in `rows`: the combined
/// state count (same discretisation, hash, dead state, counts, merge and filter), then
/// each kept state's mass spread over the states within L1 distance < R of it with the
/// triangular kernel ([`smooth_state_counts`]). Its distance is Bray-Curtis over the
/// smoothed maps, which credits similar states, not only identical ones.
pub fn smoothed_state_count(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &SmoothedStateCountParams,
) -> Result<StateCounts, InputError> {
    let sims = sim_state_levels(rows, canon, p.k)?;
    one_individual_sims(&sims.iter().map(|s| s.count.individual).collect::<Vec<_>>())?;
    Ok(merge_state_levels(
        &sims,
        canon.task.robots(),
        canon.len(),
        p,
    ))
}

// ---------------------------------------------------------------------------------------
// Vectors: sampled average state and domain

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

/// Sum of `f(i)` over `i in 0..len`, with eight interleaved accumulators added in a fixed
/// order (deterministic, and vectorisable).
#[inline(always)]
fn sum8(len: usize, f: impl Fn(usize) -> f64) -> f64 {
    let mut acc = [0.0f64; 8];
    let full = len / 8 * 8;
    let mut i = 0;
    while i < full {
        for (k, a) in acc.iter_mut().enumerate() {
            *a += f(i + k);
        }
        i += 8;
    }
    for (k, a) in acc.iter_mut().enumerate().take(len - full) {
        *a += f(full + k);
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

impl Source {
    /// Whether the range is [0, 1], where v' = clamp(v, 0, 1) exactly.
    fn is_unit(&self) -> bool {
        self.lo == 0.0 && self.span == 1.0
    }
}

/// clamp(v, 0, 1) in f64: [`norm`] of a [0, 1] field, exactly.
#[inline(always)]
fn unit(v: f32) -> f64 {
    (v as f64).clamp(0.0, 1.0)
}

/// Σ v' of an element over rows `a..b`. A triple whose sources share their range takes
/// the f32 maximum first (equal, since the normalisation is monotone).
#[inline(always)]
fn window_sum(rows: &TraceBatch, e: &Element, a: usize, b: usize) -> f64 {
    let len = b - a;
    match *e {
        Element::One(s) => {
            let c = &col(rows, s.column)[a..b];
            if s.is_unit() {
                sum8(len, |r| unit(c[r]))
            } else {
                sum8(len, |r| norm(c[r], s))
            }
        }
        Element::Stop(c) => {
            let c = &col(rows, c)[a..b];
            sum8(len, |r| stop(c[r]))
        }
        Element::Wheel(s, h) => {
            let c = &col(rows, s.column)[a..b];
            let h = &col(rows, h)[a..b];
            sum8(len, |r| norm(applied(c[r], h[r]), s))
        }
        Element::Max3([s0, s1, s2]) => {
            let c0 = &col(rows, s0.column)[a..b];
            let c1 = &col(rows, s1.column)[a..b];
            let c2 = &col(rows, s2.column)[a..b];
            let shared =
                (s1.lo, s1.span) == (s0.lo, s0.span) && (s2.lo, s2.span) == (s0.lo, s0.span);
            if shared && s0.is_unit() {
                sum8(len, |r| unit(c0[r].max(c1[r]).max(c2[r])))
            } else if shared {
                sum8(len, |r| norm(c0[r].max(c1[r]).max(c2[r]), s0))
            } else {
                sum8(len, |r| {
                    norm(c0[r], s0).max(norm(c1[r], s1)).max(norm(c2[r], s2))
                })
            }
        }
    }
}

/// The window means of one simulation, window-major, into `values` (n · W).
#[inline(always)]
fn average_span_generic(
    rows: &TraceBatch,
    canon: &Canonical,
    start: usize,
    per: usize,
    values: &mut [f64],
) {
    let n = canon.len();
    for (i, e) in canon.elements.iter().enumerate() {
        for (win, chunk) in values.chunks_exact_mut(n).enumerate() {
            let a = start + win * per;
            chunk[i] = window_sum(rows, e, a, a + per) / per as f64;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn average_span_avx2(
    rows: &TraceBatch,
    canon: &Canonical,
    start: usize,
    per: usize,
    values: &mut [f64],
) {
    average_span_generic(rows, canon, start, per, values)
}

/// [`average_span_generic`] with AVX2 code where the CPU has it (same results).
fn average_span(
    rows: &TraceBatch,
    canon: &Canonical,
    start: usize,
    per: usize,
    values: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { average_span_avx2(rows, canon, start, per, values) };
    }
    average_span_generic(rows, canon, start, per, values)
}

/// Per-simulation sampled average states of every simulation in `rows`: for window w and
/// element i, the mean of v' over the window's steps and all robots; window-major, length
/// n · W. Every simulation's steps must be divisible by W. Reads the id columns, the
/// sensors and effectors (dead robots' rows count with the values they hold).
pub fn sim_average_states(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &AverageStateParams,
) -> Result<Vec<SimVector>, InputError> {
    let spans = sim_spans(rows, canon.task.robots())?;
    canon.check_columns(rows)?;
    let w = p.windows.max(1);
    let n = canon.len();
    let robots = canon.task.robots();
    let mut out = Vec::with_capacity(spans.len());
    for sp in spans {
        if sp.steps % w != 0 {
            return Err(InputError::Windows {
                individual: sp.individual,
                sim: sp.sim,
                steps: sp.steps,
                windows: w,
            });
        }
        let per = (sp.steps / w) as usize * robots;
        let mut values = vec![0.0; n * w as usize];
        average_span(rows, canon, sp.start, per, &mut values);
        out.push(SimVector {
            individual: sp.individual,
            sim: sp.sim,
            values,
        });
    }
    Ok(out)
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

/// The sampled average state of one individual's simulations in `rows`.
pub fn average_state(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &AverageStateParams,
) -> Result<Vec<f64>, InputError> {
    let sims = sim_average_states(rows, canon, p)?;
    one_individual_sims(&sims.iter().map(|s| s.individual).collect::<Vec<_>>())?;
    Ok(merge_vectors(&sims))
}

/// Samples of the aggregation domain characterisation.
pub const DOMAIN_SAMPLES: u32 = 10;

const AGGREGATION_DOMAIN: [&str; 20] = [
    "cm_0", "cm_1", "cm_2", "cm_3", "cm_4", "cm_5", "cm_6", "cm_7", "cm_8", "cm_9", "cl_0", "cl_1",
    "cl_2", "cl_3", "cl_4", "cl_5", "cl_6", "cl_7", "cl_8", "cl_9",
];

const RESOURCE_SHARING_DOMAIN: [&str; 4] = ["alive", "energy", "movement", "station_distance"];

/// Names of the domain vector's elements of `task`, in order.
pub fn domain_names(task: Task) -> &'static [&'static str] {
    match task {
        Task::Aggregation => &AGGREGATION_DOMAIN,
        Task::ResourceSharing => &RESOURCE_SHARING_DOMAIN,
    }
}

/// Number of clusters of the discs at (xs, ys), by single linkage over surface gap
/// < [`ROBOT_RANGE`] (centre distance − 2·[`RADIUS`]).
pub fn cluster_count(xs: &[f32], ys: &[f32]) -> usize {
    let n = xs.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut clusters = n;
    for i in 0..n {
        for j in i + 1..n {
            let d = point_f32(xs[i], ys[i]) - point_f32(xs[j], ys[j]);
            if norm2(&d).sqrt() - 2.0 * RADIUS < ROBOT_RANGE {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                    clusters -= 1;
                }
            }
        }
    }
    clusters
}

/// Per-simulation domain vectors of every simulation in `rows` (DESIGN section 4).
///
/// Aggregation (reads `x`, `y`): at steps t_k = ⌊(k+1)·T/10⌋ − 1, k = 0..10, cm_k = mean
/// distance to the centre of mass / half diagonal and cl_k = clusters / N; the vector is
/// [cm_0..cm_9, cl_0..cl_9]. Simulations need at least 10 steps.
///
/// Resource sharing (reads `x`, `y`, `alive`, `energy`, the effectors): alive robots at
/// the last step / N; mean energy / 1000 over alive robot-steps; mean movement
/// (|vl| + |vr|)/(2·0.12) of the applied wheel speeds (0 when halted) over alive
/// robot-steps; mean distance to the station / half diagonal over alive robot-steps
/// (the three means are 0 when no robot-step is alive).
pub fn sim_domain_vectors(rows: &TraceBatch, task: Task) -> Result<Vec<SimVector>, InputError> {
    let robots = task.robots();
    let spans = sim_spans(rows, robots)?;
    let n = rows.len();
    check_len("x", rows.x.len(), n)?;
    check_len("y", rows.y.len(), n)?;
    let hd = half_diagonal(ARENA);
    let mut out = Vec::with_capacity(spans.len());
    match task {
        Task::Aggregation => {
            for sp in spans {
                if sp.steps < DOMAIN_SAMPLES {
                    return Err(InputError::TooShort {
                        individual: sp.individual,
                        sim: sp.sim,
                        steps: sp.steps,
                        samples: DOMAIN_SAMPLES,
                    });
                }
                let s = DOMAIN_SAMPLES as usize;
                let mut values = vec![0.0; 2 * s];
                for k in 0..s {
                    let t = ((k as u64 + 1) * sp.steps as u64 / DOMAIN_SAMPLES as u64 - 1) as usize;
                    let a = sp.start + t * robots;
                    let (xs, ys) = (&rows.x[a..a + robots], &rows.y[a..a + robots]);
                    values[k] = mean_distance_to_centre(xs, ys) / hd;
                    values[s + k] = cluster_count(xs, ys) as f64 / robots as f64;
                }
                out.push(SimVector {
                    individual: sp.individual,
                    sim: sp.sim,
                    values,
                });
            }
        }
        Task::ResourceSharing => {
            check_len("alive", rows.alive.len(), n)?;
            check_len("energy", rows.energy.len(), n)?;
            for (name, c) in EFFECTOR_NAMES.iter().zip(&rows.effectors) {
                check_len(name, c.len(), n)?;
            }
            let [left, right, halt] = &rows.effectors;
            for sp in spans {
                let end = sp.start + sp.steps as usize * robots;
                let alive_t = rows.alive[end - robots..end].iter().filter(|&&a| a).count();
                let (mut count, mut energy, mut movement, mut dist) = (0u64, 0.0, 0.0, 0.0);
                for r in sp.start..end {
                    if !rows.alive[r] {
                        continue;
                    }
                    count += 1;
                    energy += rows.energy[r] as f64 / ENERGY_MAX;
                    if halt[r] as f64 <= 0.5 {
                        let vl = (2.0 * left[r] as f64 - 1.0) * MAX_SPEED;
                        let vr = (2.0 * right[r] as f64 - 1.0) * MAX_SPEED;
                        movement += (vl.abs() + vr.abs()) / (2.0 * MAX_SPEED);
                    }
                    let d = point_f32(rows.x[r], rows.y[r]) - STATION;
                    dist += norm2(&d).sqrt() / hd;
                }
                let mean = |s: f64| if count == 0 { 0.0 } else { s / count as f64 };
                out.push(SimVector {
                    individual: sp.individual,
                    sim: sp.sim,
                    values: vec![
                        alive_t as f64 / robots as f64,
                        mean(energy),
                        mean(movement),
                        mean(dist),
                    ],
                });
            }
        }
    }
    Ok(out)
}

/// The domain vector of one individual's simulations in `rows`.
pub fn domain(rows: &TraceBatch, task: Task) -> Result<Vec<f64>, InputError> {
    let sims = sim_domain_vectors(rows, task)?;
    one_individual_sims(&sims.iter().map(|s| s.individual).collect::<Vec<_>>())?;
    Ok(merge_vectors(&sims))
}

// ---------------------------------------------------------------------------------------
// Any measure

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

#[cfg(test)]
mod tests {
    use super::*;

    /// Two simulations of `steps` steps of random genome `genome_seed` (individual 0,
    /// simulations 0 and 1, condition seeds `seed` and `seed + 1`), in one batch.
    fn two_simulations(task: Task, genome_seed: u64, seed: u64, steps: u32) -> TraceBatch {
        let net = crate::controller::network::Network::new(
            &crate::controller::genome::Genome::random(task, genome_seed),
        );
        let mut b = TraceBatch::with_capacity(task, 0);
        for k in 0..2 {
            crate::sim::simulate_network(
                task,
                &crate::model::setting::Setting::default(),
                &net,
                seed + k as u64,
                steps,
                (0, k),
                &mut b,
            );
        }
        b
    }

    #[test]
    fn jenkins_test_vectors() {
        assert_eq!(jenkins_one_at_a_time(b""), 0);
        assert_eq!(jenkins_one_at_a_time(b"a"), 0xca2e_9442);
        assert_eq!(
            jenkins_one_at_a_time(b"The quick brown fox jumps over the lazy dog"),
            0x519e_91f5
        );
        assert_eq!(dead_state(12), jenkins_one_at_a_time(&[0xFF; 12]));
        assert_eq!(dead_state(17), jenkins_one_at_a_time(&[0xFF; 17]));
    }

    #[test]
    fn level_rounds_half_away_from_zero() {
        for x in [
            0.0,
            0.25,
            0.5,
            0.49999999999999994,
            1.5,
            2.5,
            1.0,
            253.5,
            254.0,
        ] {
            assert_eq!(level(x), x.round() as u32, "{x}");
        }
        let mut rng = crate::rng::stream(3, crate::rng::Purpose::Reproduction, &[77]);
        for _ in 0..100_000 {
            let x = rng.uniform(0.0, 254.0);
            assert_eq!(level(x), x.round() as u32, "{x}");
        }
        // Exact halves of the f32 grid scaled by K − 1.
        for k in 2..=255u32 {
            for i in 0..=64 {
                let x = (i as f32 / 64.0) as f64 * (k - 1) as f64;
                assert_eq!(level(x), x.round() as u32, "{x}");
            }
        }
    }

    #[test]
    fn threshold_levels_equal_the_definition() {
        let mut rng = crate::rng::stream(4, crate::rng::Purpose::Reproduction, &[79]);
        let ranges = [
            (0.0, 1.0),
            (-1.0, 3.0),
            (0.5, 1.0),
            (0.0, 1000.0),
            (0.1, 0.3),
        ];
        for (lo, hi) in ranges {
            let s = Source {
                column: Column::Sensor(0),
                lo,
                span: hi - lo,
            };
            for km1 in 1..=MAX_THRESHOLDS as u32 {
                let t = thresholds(s, km1);
                let check = |v: f32| {
                    let want = level_of(v, s, km1 as f64);
                    let got = t[..km1 as usize].iter().filter(|&&tj| v >= tj).count() as u32;
                    assert_eq!(got, want, "v {v} range [{lo}, {hi}] K {}", km1 + 1);
                };
                for &tj in &t[..km1 as usize] {
                    check(tj);
                    check(f32::from_bits(tj.to_bits() - 1));
                    check(f32::from_bits(tj.to_bits() + 1));
                }
                for _ in 0..20_000 {
                    check(rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo)) as f32);
                }
                for v in [
                    0.0,
                    -0.0,
                    1.0,
                    0.5,
                    0.25,
                    0.75,
                    -1.0,
                    2.0,
                    f32::MAX,
                    -f32::MAX,
                ] {
                    check(v);
                }
            }
        }
        // Every f32 in [0, 1] at K = 3 on a [0, 1] field: 0.25 and 0.75 are the levels' edges.
        let s = Source {
            column: Column::Sensor(0),
            lo: 0.0,
            span: 1.0,
        };
        let t = thresholds(s, 2);
        assert_eq!(&t[..2], &[0.25, 0.75]);
    }

    #[test]
    fn threshold_and_direct_kernels_agree_on_a_simulation() {
        for task in Task::ALL {
            let b = two_simulations(task, 12, 50, 300);
            let mut ranges = BTreeMap::new();
            for n in task.sensor_names().iter().chain(&EFFECTOR_NAMES) {
                ranges.insert(n.to_string(), (0.0, 1.0));
            }
            let unit = Canonical::new(task, &ranges).unwrap();
            // Odd ranges, one sector of a triple different from its neighbours.
            ranges.insert("s_wall_1".into(), (-0.5, 1.5));
            ranges.insert("e_left".into(), (0.2, 0.9));
            let odd = Canonical::new(task, &ranges).unwrap();
            for c in [&unit, &odd] {
                for k in [2, 3, 4, 9, 10, 200, 255] {
                    assert_eq!(
                        sim_state_counts(&b, c, k).unwrap(),
                        sim_state_counts_direct(&b, c, k).unwrap(),
                        "{task} K {k}"
                    );
                }
            }
        }
    }

    #[test]
    fn params_validate() {
        let ok = StateCountParams::default();
        assert!(ok.validate().is_ok());
        for k in [0, 1, 256] {
            let e = StateCountParams { k, ..ok }.validate().unwrap_err();
            assert!(e.to_string().contains("k = "), "{e}");
        }
        for t in [-0.1, 1.0, f64::NAN] {
            let e = StateCountParams { filter: t, ..ok }.validate().unwrap_err();
            assert!(e.to_string().contains("filter"), "{e}");
        }
        assert!(
            StateCountParams {
                k: 255,
                filter: 0.0,
                ..ok
            }
            .validate()
            .is_ok()
        );
        assert!(AverageStateParams { windows: 0 }.validate().is_err());
        let m = Measure::StateCount(ok);
        let j = serde_json::to_string(&m).unwrap();
        assert_eq!(
            j,
            r#"{"measure":"state-count","params":{"k":3,"filter":0.01,"filter-stage":"merged"}}"#
        );
        assert_eq!(serde_json::from_str::<Measure>(&j).unwrap(), m);
        assert!(serde_json::from_str::<StateCountParams>(r#"{"k":3,"filter":0.1,"x":1}"#).is_err());
    }

    /// A batch of `task` with `steps` steps of every robot, all values 0, all alive, for
    /// individual `ind` and sims `0..sims`.
    fn blank(task: Task, ind: u32, sims: u32, steps: u32) -> TraceBatch {
        let n = task.robots();
        let mut b = TraceBatch::with_capacity(task, 0);
        for s in 0..sims {
            for t in 0..steps {
                for r in 0..n {
                    b.individual.push(ind);
                    b.sim.push(s);
                    b.step.push(t);
                    b.robot.push(r as u32);
                    b.x.push(0.5 + r as f32 * 0.3);
                    b.y.push(1.0);
                    b.heading.push(0.0);
                    if task.has_energy() {
                        b.energy.push(1000.0);
                    }
                    b.alive.push(true);
                    b.sensors.iter_mut().for_each(|c| c.push(0.0));
                    b.effectors.iter_mut().for_each(|c| c.push(0.0));
                }
            }
        }
        b
    }

    fn set(b: &mut TraceBatch, task: Task, row: usize, name: &str, v: f32) {
        if let Some(i) = task.sensor_names().iter().position(|&n| n == name) {
            b.sensors[i][row] = v;
        } else {
            let i = EFFECTOR_NAMES.iter().position(|&n| n == name).unwrap();
            b.effectors[i][row] = v;
        }
    }

    #[test]
    fn canonical_compresses_triples_in_order() {
        let task = Task::Aggregation;
        let mut b = blank(task, 0, 1, 1);
        set(&mut b, task, 0, "s_wall_0", 0.2);
        set(&mut b, task, 0, "s_wall_7", 0.6); // front and right
        set(&mut b, task, 0, "s_wall_3", 0.9); // left and back
        set(&mut b, task, 0, "s_robot_5", 0.4); // back and right
        set(&mut b, task, 0, "s_robot_2", 0.3); // left
        set(&mut b, task, 0, "s_near", 0.5);
        set(&mut b, task, 0, "e_left", 0.1);
        set(&mut b, task, 0, "e_right", 0.7);
        set(&mut b, task, 0, "e_halt", 1.0);
        let c = Canonical::for_task(task);
        let v = c.vector(&b, 0);
        let f = |x: f32| x as f64;
        assert_eq!(
            v,
            vec![
                f(0.6),
                f(0.9),
                f(0.9),
                f(0.6),
                0.0,
                f(0.3),
                f(0.4),
                f(0.4),
                0.5,
                0.5, // halted: the wheels as applied (speed 0), not the outputs 0.1, 0.7
                0.5,
                1.0
            ]
        );
        // Moving (halt 0.5 is not > 0.5): the outputs, and the stop reads 0.
        set(&mut b, task, 0, "e_halt", 0.5);
        let v = c.vector(&b, 0);
        assert_eq!(&v[9..], &[f(0.1), f(0.7), 0.0]);
        assert_eq!(c.names().len(), 12);
        assert_eq!(c.columns().len(), 20);
        assert_eq!(
            Canonical::for_task(Task::ResourceSharing).columns().len(),
            29
        );
    }

    #[test]
    fn canonical_normalises_by_field_range() {
        let task = Task::Aggregation;
        let mut ranges = BTreeMap::new();
        for n in task.sensor_names().iter().chain(&EFFECTOR_NAMES) {
            ranges.insert(n.to_string(), (0.0, 1.0));
        }
        ranges.insert("s_near".into(), (-1.0, 3.0));
        ranges.insert("e_halt".into(), (0.5, 1.0));
        let c = Canonical::new(task, &ranges).unwrap();
        let mut b = blank(task, 0, 1, 1);
        set(&mut b, task, 0, "s_near", 1.0); // (1 + 1)/4
        set(&mut b, task, 0, "e_halt", 0.25); // below min: clamped to 0
        let v = c.vector(&b, 0);
        assert_eq!(v[8], 0.5);
        assert_eq!(v[11], 0.0);
        ranges.remove("s_robot_4");
        let e = Canonical::new(task, &ranges).unwrap_err();
        assert!(e.to_string().contains("s_robot_4"), "{e}");
        ranges.insert("s_robot_4".into(), (1.0, 1.0));
        assert!(Canonical::new(task, &ranges).is_err());
    }

    /// Discretised canonical bytes of a row, computed directly from the definition.
    fn bytes_of(c: &Canonical, b: &TraceBatch, row: usize, k: u32) -> Vec<u8> {
        c.vector(b, row)
            .iter()
            .map(|v| (v * (k - 1) as f64).round() as u8)
            .collect()
    }

    #[test]
    fn state_count_of_a_hand_built_trace() {
        let task = Task::Aggregation;
        let c = Canonical::for_task(task);
        // 2 sims of 4 steps. Sim 0: all robots in the zero state except robot 3 at step 1,
        // whose front wall reads 0.8 and whose halt is 0.75 (halted). Sim 1: robot 0 has near 0.25
        // (rounds to level 1 of K = 3: 0.25·2 = 0.5, half away from zero) at every step.
        let mut b = blank(task, 5, 2, 4);
        let r = 7 + 3; // sim 0, step 1, robot 3
        set(&mut b, task, r, "s_wall_1", 0.8);
        set(&mut b, task, r, "e_halt", 0.75);
        for t in 0..4 {
            set(&mut b, task, 28 + t * 7, "s_near", 0.25);
        }
        let zero = jenkins_one_at_a_time(&[0; 12]);
        let mut odd = [0u8; 12];
        odd[0] = 2; // front wall: 0.8·2 = 1.6 → 2
        odd[1] = 2; // left wall holds sector 1 too
        odd[9] = 1; // halted (0.75 > 0.5): the wheels as applied, speed 0 = 0.5 → 1
        odd[10] = 1;
        odd[11] = 2; // the effective stop: 1 → 2
        let odd = jenkins_one_at_a_time(&odd);
        assert_eq!(odd, jenkins_one_at_a_time(&bytes_of(&c, &b, r, 3)));
        let mut near = [0u8; 12];
        near[8] = 1;
        let near = jenkins_one_at_a_time(&near);

        let sims = sim_state_counts(&b, &c, 3).unwrap();
        assert_eq!(sims.len(), 2);
        let mut want0 = vec![(zero, 27), (odd, 1)];
        want0.sort();
        assert_eq!(sims[0].counts, want0);
        assert_eq!(sims[0].robot_steps, 28);
        let mut want1 = vec![(zero, 24), (near, 4)];
        want1.sort();
        assert_eq!(sims[1].counts, want1);

        // Merged, no filter: (27 + 24)/(7·2), 1/14, 4/14.
        let p = StateCountParams {
            k: 3,
            filter: 0.0,
            filter_stage: FilterStage::Merged,
        };
        let m = state_count(&b, &c, &p).unwrap();
        let mut want = vec![(zero, 51.0 / 14.0), (odd, 1.0 / 14.0), (near, 4.0 / 14.0)];
        want.sort_by_key(|s| s.0);
        assert_eq!(m.states, want);
        // Sum of counts = steps (each step adds N·1/N), averaged over sims.
        let total: f64 = m.states.iter().map(|s| s.1).sum();
        assert!((total - 4.0).abs() < 1e-12);

        // Merged filter T = 0.05: threshold 0.05·56 = 2.8 robot-steps drops `odd` (1).
        let m = state_count(&b, &c, &StateCountParams { filter: 0.05, ..p }).unwrap();
        let mut want = vec![(zero, 51.0 / 14.0), (near, 4.0 / 14.0)];
        want.sort_by_key(|s| s.0);
        assert_eq!(m.states, want);
        // Per-sim filter T = 0.15: threshold 4.2 per sim drops `odd` (1) and `near` (4).
        let ps = StateCountParams {
            filter: 0.15,
            filter_stage: FilterStage::PerSim,
            ..p
        };
        assert_eq!(
            state_count(&b, &c, &ps).unwrap().states,
            vec![(zero, 51.0 / 14.0)]
        );
        // Merged T = 0.07: threshold 3.92 keeps `near` (4 in total).
        let m = state_count(&b, &c, &StateCountParams { filter: 0.07, ..p }).unwrap();
        assert_eq!(m.states.len(), 2);

        // K = 2: 0.25 rounds to 0 (0.25·1), 0.8 → 1, the stop → 1, the halted wheels at
        // 0.5 → 1 (half away from zero).
        let m = state_count(&b, &c, &StateCountParams { k: 2, ..p }).unwrap();
        let mut odd2 = [0u8; 12];
        odd2[0] = 1;
        odd2[1] = 1;
        odd2[9] = 1;
        odd2[10] = 1;
        odd2[11] = 1;
        let mut want = vec![
            (jenkins_one_at_a_time(&[0; 12]), 55.0 / 14.0),
            (jenkins_one_at_a_time(&odd2), 1.0 / 14.0),
        ];
        want.sort_by_key(|s| s.0);
        assert_eq!(m.states, want);
    }

    #[test]
    fn dead_robots_share_one_state() {
        let task = Task::ResourceSharing;
        let c = Canonical::for_task(task);
        let mut b = blank(task, 0, 1, 3);
        // Robot 2 dies after step 0: sensors 0, energy 0, left = right = 0.5, halt = 1.
        // Robot 1 is dead at step 2 only (an arbitrary hand-built trace).
        for row in [5, 8, 7] {
            b.alive[row] = false;
            set(&mut b, task, row, "e_left", 0.5);
            set(&mut b, task, row, "e_right", 0.5);
            set(&mut b, task, row, "e_halt", 1.0);
            b.energy[row] = 0.0;
        }
        // A live robot with the same sensor values as a dead one is in a live state.
        set(&mut b, task, 0, "e_left", 0.5);
        set(&mut b, task, 0, "e_right", 0.5);
        set(&mut b, task, 0, "e_halt", 1.0);
        let sims = sim_state_counts(&b, &c, 3).unwrap();
        let dead = jenkins_one_at_a_time(&[0xFF; 17]);
        let zero = jenkins_one_at_a_time(&[0; 17]);
        let mut halted = [0u8; 17];
        halted[14] = 1;
        halted[15] = 1;
        halted[16] = 2;
        let halted = jenkins_one_at_a_time(&halted);
        let mut want = vec![(dead, 3), (zero, 5), (halted, 1)];
        want.sort();
        assert_eq!(sims[0].counts, want);
        let m = merge_state_counts(
            &sims,
            3,
            &StateCountParams {
                filter: 0.0,
                ..Default::default()
            },
        );
        assert!(m.states.contains(&(dead, 1.0)));
    }

    #[test]
    fn average_state_windows_are_window_major() {
        let task = Task::Aggregation;
        let c = Canonical::for_task(task);
        // 2 sims × 4 steps, W = 2. In sim 0, e_left = step / 4 for robot 0 only; in sim
        // 1, s_near = 1 for every robot in steps 2 and 3.
        let mut b = blank(task, 1, 2, 4);
        for t in 0..4 {
            set(&mut b, task, t * 7, "e_left", t as f32 / 4.0);
            if t >= 2 {
                for r in 0..7 {
                    set(&mut b, task, 28 + t * 7 + r, "s_near", 1.0);
                }
            }
        }
        set(&mut b, task, 3, "s_robot_4", 0.5); // sim 0, step 0, robot 3: back
        let sims = sim_average_states(&b, &c, &AverageStateParams { windows: 2 }).unwrap();
        let n = 12;
        let mut w0 = vec![0.0; 2 * n];
        w0[9] = (0.0 + 0.25) / 14.0; // window 0: steps 0, 1 of robot 0
        w0[n + 9] = (0.5 + 0.75) / 14.0;
        w0[6] = 0.5 / 14.0;
        assert_eq!(sims[0].values.len(), 24);
        for (a, e) in sims[0].values.iter().zip(&w0) {
            assert!((a - e).abs() < 1e-15, "{:?}", sims[0].values);
        }
        let mut w1 = vec![0.0; 2 * n];
        w1[n + 8] = 1.0;
        assert_eq!(sims[1].values, w1);
        let merged = average_state(&b, &c, &AverageStateParams { windows: 2 }).unwrap();
        for i in 0..2 * n {
            assert!((merged[i] - (w0[i] + w1[i]) / 2.0).abs() < 1e-15);
        }
        // W = 1 is the mean over the whole simulation; W = 3 does not divide 4 steps.
        let one = average_state(&b, &c, &AverageStateParams { windows: 1 }).unwrap();
        assert!((one[8] - 0.25).abs() < 1e-15);
        let e = average_state(&b, &c, &AverageStateParams { windows: 3 }).unwrap_err();
        assert!(
            matches!(
                e,
                InputError::Windows {
                    steps: 4,
                    windows: 3,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn aggregation_domain_vector() {
        let task = Task::Aggregation;
        // 10 steps: samples at t_k = k. At every step robots 0..3 sit in a tight row and
        // robots 3..7 far apart, except at step 9, where all are at one point's ring.
        let steps = 10;
        let mut b = blank(task, 0, 1, steps);
        let pos = |t: u32, r: usize| -> (f32, f32) {
            if t == 9 {
                return (1.0 + 0.09 * r as f32, 1.0);
            }
            match r {
                0..=2 => (0.5 + 0.1 * r as f32, 0.5),
                _ => (0.5 + 0.6 * (r - 2) as f32, 2.5),
            }
        };
        for t in 0..steps {
            for r in 0..7 {
                let (x, y) = pos(t, r);
                b.x[t as usize * 7 + r] = x;
                b.y[t as usize * 7 + r] = y;
            }
        }
        let v = domain(&b, task).unwrap();
        assert_eq!(v.len(), 20);
        let hd = 3.0 * 2f64.sqrt() / 2.0;
        for k in 0..10 {
            let a = k * 7;
            let md = mean_distance_to_centre(&b.x[a..a + 7], &b.y[a..a + 7]);
            assert_eq!(v[k], md / hd);
            // Steps 0..9: one cluster of 3 (gaps 0.02) and 4 singletons (gaps 0.52).
            let cl = if k == 9 { 1.0 / 7.0 } else { 5.0 / 7.0 };
            assert_eq!(v[10 + k], cl, "k {k}");
        }
        // 25 steps: samples at ⌊(k+1)·2.5⌋ − 1 = 1, 4, 6, 9, 11, 14, 16, 19, 21, 24. Robot
        // 0 moves away with t; the others stay in one cluster (gaps 0.22 < 0.25).
        let mut b = blank(task, 0, 1, 25);
        for t in 0..25 {
            b.x[t * 7] = 0.5 - 0.3 + 0.01 * t as f32;
            b.y[t * 7] = 2.0;
        }
        let v = domain(&b, task).unwrap();
        for (k, t) in [1, 4, 6, 9, 11, 14, 16, 19, 21, 24].into_iter().enumerate() {
            let a = t * 7;
            let md = mean_distance_to_centre(&b.x[a..a + 7], &b.y[a..a + 7]);
            assert_eq!(v[k], md / hd, "k {k}");
            assert_eq!(v[10 + k], 2.0 / 7.0);
        }
        let short = blank(task, 0, 1, 9);
        assert!(matches!(
            domain(&short, task),
            Err(InputError::TooShort { .. })
        ));
    }

    #[test]
    fn resource_sharing_domain_vector_with_a_dead_robot() {
        let task = Task::ResourceSharing;
        // 2 steps, 3 robots. Robot 2 is dead at step 1 (and so at the end).
        let mut b = blank(task, 0, 1, 2);
        // Robot 0: full speed forward (left = right = 1), energy 800, at the station.
        // Robot 1: halted, energy 500, at (1.5, 0.5). Robot 2: left 0.75 right 0.5,
        // energy 200 at step 0, at (0, 0); dead at step 1.
        for t in 0..2 {
            let a = t * 3;
            set(&mut b, task, a, "e_left", 1.0);
            set(&mut b, task, a, "e_right", 1.0);
            b.energy[a] = 800.0;
            b.x[a] = 1.5;
            b.y[a] = 1.5;
            set(&mut b, task, a + 1, "e_halt", 1.0);
            set(&mut b, task, a + 1, "e_left", 1.0);
            b.energy[a + 1] = 500.0;
            b.x[a + 1] = 1.5;
            b.y[a + 1] = 0.5;
            b.x[a + 2] = 0.0;
            b.y[a + 2] = 0.0;
        }
        set(&mut b, task, 2, "e_left", 0.75);
        set(&mut b, task, 2, "e_right", 0.5);
        b.energy[2] = 200.0;
        b.alive[5] = false;
        b.energy[5] = 0.0;
        let v = domain(&b, task).unwrap();
        let hd = 3.0 * 2f64.sqrt() / 2.0;
        let want = [
            2.0 / 3.0,
            (0.8 * 2.0 + 0.5 * 2.0 + 0.2) / 5.0,
            (1.0 * 2.0 + 0.0 * 2.0 + 0.25) / 5.0,
            (0.0 + 1.0 * 2.0 / hd + hd / hd) / 5.0,
        ];
        for (a, e) in v.iter().zip(want) {
            assert!((a - e).abs() < 1e-12, "{v:?} vs {want:?}");
        }
    }

    #[test]
    fn layout_errors_are_reported_not_panicked() {
        let task = Task::Aggregation;
        let c = Canonical::for_task(task);
        let p = StateCountParams::default();
        assert_eq!(
            state_count(&TraceBatch::with_capacity(task, 0), &c, &p),
            Err(InputError::Empty)
        );
        let mut b = blank(task, 0, 1, 2);
        b.robot.swap(1, 2);
        assert!(matches!(
            state_count(&b, &c, &p),
            Err(InputError::Order { row: 1, .. })
        ));
        let mut b = blank(task, 0, 1, 2);
        truncate(&mut b, 10);
        assert!(matches!(
            state_count(&b, &c, &p),
            Err(InputError::Incomplete { seen: 3, .. })
        ));
        let mut b = blank(task, 0, 2, 2);
        b.sensors[4].pop();
        let e = state_count(&b, &c, &p).unwrap_err();
        assert!(e.to_string().contains("s_wall_4"), "{e}");
        let mut b = blank(task, 0, 2, 2);
        b.individual[14..].iter_mut().for_each(|i| *i = 1);
        assert!(matches!(
            state_count(&b, &c, &p),
            Err(InputError::SeveralIndividuals { first: 0, other: 1 })
        ));
        assert_eq!(sim_state_counts(&b, &c, 3).unwrap().len(), 2);
        let mut b = blank(task, 0, 2, 2);
        b.sim[14..].iter_mut().for_each(|i| *i = 0);
        b.sim[..14].iter_mut().for_each(|i| *i = 1);
        assert!(matches!(
            state_count(&b, &c, &p),
            Err(InputError::SimOrder { .. })
        ));
        let rs = blank(Task::ResourceSharing, 0, 1, 2);
        assert!(state_count(&rs, &c, &p).is_err());
    }

    fn truncate(b: &mut TraceBatch, n: usize) {
        for c in [&mut b.individual, &mut b.sim, &mut b.step, &mut b.robot] {
            c.truncate(n);
        }
        for c in [&mut b.x, &mut b.y, &mut b.heading, &mut b.energy] {
            c.truncate(n);
        }
        b.alive.truncate(n);
        b.sensors.iter_mut().for_each(|c| c.truncate(n));
        b.effectors.iter_mut().for_each(|c| c.truncate(n));
    }

    #[test]
    fn count_table_grows_and_sorts() {
        let mut t = CountTable::new();
        let mut want = BTreeMap::new();
        let mut rng = crate::rng::stream(5, crate::rng::Purpose::Reproduction, &[78]);
        for _ in 0..50_000 {
            let k = rng.below(3000) as u32 * 7919;
            t.add(k);
            *want.entry(k).or_insert(0u32) += 1;
        }
        let mut out = Vec::new();
        t.drain_sorted(&mut out);
        assert_eq!(out, want.into_iter().collect::<Vec<_>>());
        t.add(3);
        t.drain_sorted(&mut out);
        assert_eq!(out, vec![(3, 1)]);
    }

    #[test]
    fn count_table_keeps_first_rows_through_growth() {
        let mut t = CountTable::new();
        let mut want: BTreeMap<u32, (u32, u32)> = BTreeMap::new();
        let mut rng = crate::rng::stream(5, crate::rng::Purpose::Reproduction, &[79]);
        for row in 0..50_000u32 {
            let k = rng.below(3000) as u32 * 7919;
            t.add_first(k, row);
            let e = want.entry(k).or_insert((0, row));
            e.0 += 1;
        }
        let mut out = Vec::new();
        t.drain_sorted_first(&mut out);
        assert!(out.len() > 2000, "the table grew past its first size");
        let want: Vec<(u32, u32, u32)> = want.into_iter().map(|(k, (n, f))| (k, n, f)).collect();
        assert_eq!(out, want);
        // Reused after draining: first rows start again.
        t.add_first(3, 7);
        t.add_first(3, 8);
        t.drain_sorted_first(&mut out);
        assert_eq!(out, vec![(3, 2, 7)]);
    }

    #[test]
    fn in_memory_simulation_matches_row_by_row_definition() {
        let task = Task::ResourceSharing;
        let b = two_simulations(task, 11, 40, 120);
        let c = Canonical::for_task(task);
        for k in [2, 3, 5] {
            let mut want: BTreeMap<u32, u64> = BTreeMap::new();
            for r in 0..b.len() {
                let h = if b.alive[r] {
                    jenkins_one_at_a_time(&bytes_of(&c, &b, r, k))
                } else {
                    dead_state(17)
                };
                *want.entry(h).or_default() += 1;
            }
            let p = StateCountParams {
                k,
                filter: 0.0,
                filter_stage: FilterStage::Merged,
            };
            let got = state_count(&b, &c, &p).unwrap();
            let want: Vec<(u32, f64)> =
                want.into_iter().map(|(h, n)| (h, n as f64 / 6.0)).collect();
            assert_eq!(got.states, want, "k {k}");
        }
    }

    /// A map of `(level vector, count)` as the smoothing function takes it: sorted by
    /// hash, with the level bytes in the same order.
    fn levelled(states: &[(&[u8], f64)]) -> (Vec<(u32, f64)>, Vec<u8>) {
        let mut v: Vec<(u32, &[u8], f64)> = states
            .iter()
            .map(|&(l, c)| (jenkins_one_at_a_time(l), l, c))
            .collect();
        v.sort_by_key(|x| x.0);
        (
            v.iter().map(|x| (x.0, x.2)).collect(),
            v.iter().flat_map(|x| x.1.iter().copied()).collect(),
        )
    }

    fn sorted_map(states: &[(&[u8], f64)]) -> Vec<(u32, f64)> {
        let mut v: Vec<(u32, f64)> = states
            .iter()
            .map(|&(l, c)| (jenkins_one_at_a_time(l), c))
            .collect();
        v.sort_by_key(|x| x.0);
        v
    }

    #[test]
    fn smoothing_two_tiny_maps_by_hand() {
        // n = 2 elements, K = 3 (levels 0, 1, 2), R = 2: z(0) = 1, z(1) = 1/2, z(≥2) = 0.
        const DEAD: &[u8] = &[0xFF, 0xFF];
        let (a, la) = levelled(&[(&[0, 1], 2.0), (&[1, 1], 1.0), (DEAD, 0.5)]);
        let (b, lb) = levelled(&[(&[2, 1], 1.0), (&[0, 1], 1.0)]);
        let za = smooth_state_counts(&a, &la, 2, 3, 2);
        let zb = smooth_state_counts(&b, &lb, 2, 3, 2);
        // a: [0,1] (on the boundary level 0: neighbours [1,1], [0,0], [0,2], no [-1,1])
        // with 2; [1,1] (neighbours [0,1], [2,1], [1,0], [1,2]) with 1; dead with 0.5,
        // similar only to itself.
        //   Za[0,1] = 2·1 + 1·½ = 2.5     Za[1,1] = 2·½ + 1·1 = 2
        //   Za[0,0] = Za[0,2] = 2·½ = 1   Za[2,1] = Za[1,0] = Za[1,2] = 1·½ = 0.5
        //   Za[dead] = 0.5                Σ Za = 8.5
        let want_a = sorted_map(&[
            (&[0, 1], 2.5),
            (&[1, 1], 2.0),
            (&[0, 0], 1.0),
            (&[0, 2], 1.0),
            (&[2, 1], 0.5),
            (&[1, 0], 0.5),
            (&[1, 2], 0.5),
            (DEAD, 0.5),
        ]);
        assert_eq!(za.states, want_a);
        // b: [2,1] (boundary level 2: neighbours [1,1], [2,0], [2,2]) with 1; [0,1] with 1.
        //   Zb[2,1] = 1   Zb[0,1] = 1   Zb[1,1] = ½ + ½ = 1
        //   Zb[2,0] = Zb[2,2] = Zb[0,0] = Zb[0,2] = 0.5       Σ Zb = 5
        let want_b = sorted_map(&[
            (&[2, 1], 1.0),
            (&[0, 1], 1.0),
            (&[1, 1], 1.0),
            (&[2, 0], 0.5),
            (&[2, 2], 0.5),
            (&[0, 0], 0.5),
            (&[0, 2], 0.5),
        ]);
        assert_eq!(zb.states, want_b);
        // (The distance of these two maps, by hand, is in `crate::distance`'s tests.)
        // R = 1 is the identity: the maps bit for bit.
        assert_eq!(smooth_state_counts(&a, &la, 2, 3, 1).states, a);
        assert_eq!(smooth_state_counts(&b, &lb, 2, 3, 1).states, b);
        // R = 3 on [0,1] alone: d = 1 weighs 2/3, d = 2 weighs 1/3: [0,1] 1; [1,1], [0,0],
        // [0,2] 2/3; [2,1], [1,0], [1,2] 1/3 (two steps); nothing else within distance 2.
        let (c, lc) = levelled(&[(&[0, 1], 1.0)]);
        let zc = smooth_state_counts(&c, &lc, 2, 3, 3);
        let (t1, t2) = (2.0 / 3.0, 1.0 / 3.0);
        assert_eq!(
            zc.states,
            sorted_map(&[
                (&[0, 1], 1.0),
                (&[1, 1], t1),
                (&[0, 0], t1),
                (&[0, 2], t1),
                (&[2, 1], t2),
                (&[1, 0], t2),
                (&[1, 2], t2),
            ])
        );
    }

    #[test]
    fn neighbourhoods_of_seventeen_elements_are_counted_exactly() {
        let count = |v: &[u8], r: u32| {
            let (m, l) = levelled(&[(v, 1.0)]);
            smooth_state_counts(&m, &l, 17, 3, r)
        };
        // The middle of [0, 2]^17: 2n = 34 neighbours at distance 1; at distance 2,
        // C(17, 2)·4 = 544 (±1 on two elements; ±2 leaves the range).
        let mid = [1u8; 17];
        let z2 = count(&mid, 2);
        assert_eq!(z2.states.len(), 35);
        assert_eq!(z2.states.iter().map(|s| s.1).sum::<f64>(), 1.0 + 34.0 * 0.5);
        assert_eq!(count(&mid, 3).states.len(), 1 + 34 + 544);
        // A corner: one neighbour per element at distance 1.
        assert_eq!(count(&[0u8; 17], 2).states.len(), 18);
        // The dead state has no neighbour.
        assert_eq!(count(&[0xFF; 17], 3).states, vec![(dead_state(17), 1.0)]);
    }

    #[test]
    fn smoothed_state_count_of_a_trace_smooths_the_state_count() {
        let task = Task::ResourceSharing;
        let c = Canonical::for_task(task);
        // 2 sims of 3 steps; robot 2 dead after step 0 of sim 0; robot 0 of sim 1 with its
        // front wall at 0.8 at every step; one robot-step with energy 0.5.
        let mut b = blank(task, 4, 2, 3);
        let n = task.robots();
        for row in [n + 2, 2 * n + 2] {
            b.alive[row] = false;
            set(&mut b, task, row, "e_halt", 1.0);
        }
        for t in 0..3 {
            set(&mut b, task, 3 * n + t * n, "s_wall_0", 0.8);
        }
        set(&mut b, task, 1, "s_energy", 0.5);
        for filter_stage in [FilterStage::Merged, FilterStage::PerSim] {
            let p = SmoothedStateCountParams {
                k: 3,
                filter: 0.0,
                filter_stage,
                radius: 2,
            };
            let plain = state_count(&b, &c, &p.state_count()).unwrap();
            assert_eq!(plain.states.len(), 4);
            // The level vector of every state, from the definition (row by row).
            let mut levels_of: BTreeMap<u32, Vec<u8>> = BTreeMap::new();
            for r in 0..b.len() {
                let (h, l) = if b.alive[r] {
                    let l = bytes_of(&c, &b, r, 3);
                    (jenkins_one_at_a_time(&l), l)
                } else {
                    (dead_state(17), vec![0xFF; 17])
                };
                levels_of.entry(h).or_insert(l);
            }
            let levels: Vec<u8> = plain
                .states
                .iter()
                .flat_map(|s| levels_of[&s.0].clone())
                .collect();
            let want = smooth_state_counts(&plain.states, &levels, 17, 3, 2);
            let got = smoothed_state_count(&b, &c, &p).unwrap();
            assert_eq!(got, want);
            // Zero [0; 17] and its 17 neighbours; the wall state (wall_front at 2) adds
            // itself and 16 (its neighbour [1, 0, …] is zero's); the energy state (level
            // 1) adds [0, …, 2, …] and 16; and the dead state: 18 + 17 + 17 + 1.
            assert_eq!(got.states.len(), 53);
            assert_eq!(
                smoothed_state_count(&b, &c, &SmoothedStateCountParams { radius: 1, ..p }).unwrap(),
                plain
            );
            let ch = characterise(&b, &c, &Measure::SmoothedStateCount(p)).unwrap();
            assert_eq!(ch, Characterisation::StateCounts(got));
        }
    }

    #[test]
    fn state_levels_count_as_the_state_count_and_hash_to_their_states() {
        for task in Task::ALL {
            let b = two_simulations(task, 12, 50, 300);
            let c = Canonical::for_task(task);
            for k in [2, 3, 10] {
                let plain = sim_state_counts(&b, &c, k).unwrap();
                let levelled = sim_state_levels(&b, &c, k).unwrap();
                for (p, l) in plain.iter().zip(&levelled) {
                    assert_eq!(p, &l.count, "{task} K {k}");
                    assert_eq!(l.levels.len(), l.count.counts.len() * c.len());
                    for (&(h, _), v) in l.count.counts.iter().zip(l.levels.chunks(c.len())) {
                        assert_eq!(jenkins_one_at_a_time(v), h, "{task} K {k}");
                    }
                }
                for radius in 1..=3 {
                    let m = Measure::SmoothedStateCount(SmoothedStateCountParams {
                        k,
                        radius,
                        ..SmoothedStateCountParams::default()
                    });
                    let parts = sim_partials(&b, &c, &m).unwrap();
                    assert_eq!(
                        merge_partials(&parts, task, &m),
                        characterise(&b, &c, &m).unwrap()
                    );
                }
            }
        }
    }

    #[test]
    fn smoothed_params_validate() {
        let ok = SmoothedStateCountParams::default();
        assert_eq!(ok.radius, 2);
        assert_eq!(ok.state_count(), StateCountParams::default());
        assert!(ok.validate().is_ok());
        for radius in [0, 4] {
            let e = SmoothedStateCountParams { radius, ..ok }
                .validate()
                .unwrap_err();
            assert!(e.to_string().contains("radius"), "{e}");
        }
        let m = Measure::SmoothedStateCount(ok);
        assert_eq!(m.name(), "smoothed-state-count");
        assert_eq!(m.distance(), DistanceKind::BrayCurtis);
        assert_eq!(m.params_json()["radius"], 2);
        let j = serde_json::to_value(m).unwrap();
        assert_eq!(j["measure"], "smoothed-state-count");
        assert_eq!(serde_json::from_value::<Measure>(j).unwrap(), m);
    }
}
