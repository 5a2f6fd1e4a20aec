//! The characterisation stage (DESIGN section 6): behaviour characterisations computed from
//! trace rows alone, so they can be recomputed with any parameters without re-simulating.
//!
//! Every measure is a pure function over a [`TraceBatch`](crate::trace::TraceBatch) of one
//! individual's simulations (the evolution loop calls it on in-memory batches, the
//! `characterise` command on row groups read from Parquet), split into a per-simulation
//! part and a merge, so a caller can characterise simulations as they arrive and keep only
//! their small partial results ([`sim_partials`], [`merge_partials`]).
//!
//! The measures are listed once, in the table at the end of this file, which declares
//! [`Measure`]; each measure's file implements [`MeasureDef`] (its name, parameters,
//! distance, columns, per-simulation pass and merge), and everything else (the pipeline's
//! treatments, `--measure`, the batch pass, the files, the evolution loop) goes through
//! [`Measure`]'s methods. One file per concern:
//!
//! - [`measure`]: [`MeasureDef`], [`Measure`]'s methods, the parameter keys and errors, the
//!   distance paired with each measure ([`DistanceKind`]) and the partials and
//!   characterisations of any measure;
//! - [`input`]: the checks every measure makes of its rows (row order, column lengths) and
//!   their errors ([`InputError`]);
//! - [`canonical`]: the canonical state vector ([`Canonical`]), its columns and
//!   normalisation;
//! - [`jenkins`]: Jenkins' one-at-a-time hash of a discretised canonical vector;
//! - [`mod@state_count`]: the combined state count and its chunked hashing kernels;
//! - [`smoothed`]: the smoothed state count (the state count spread over similar states);
//! - [`mod@average_state`]: the sampled average state (scalar and AVX2);
//! - [`mod@domain`]: the task's hand-made domain measures;
//! - [`hamming`]: Doncieux and Mouret's binarised sensor-effector sequences;
//! - [`external`]: a measure computed by a program of the researcher's own
//!   ([`ExternalMeasure`]: not in the table; run once per generation on every individual);
//! - [`io`]: reading a trace's projected columns, writing and reading characterisation
//!   files; [`pages`]: the own ZSTD page reader; [`batch`]: the `characterise` command's
//!   streaming pass; `testing` (unit tests only): the tests' hand-built batches.
//!
//! Stage layer: imports [`crate::sim`] and below. Must not compute distances (that is
//! [`crate::distance`]) or simulate.

pub mod average_state;
pub mod batch;
pub mod canonical;
pub mod domain;
pub mod external;
pub mod hamming;
pub mod input;
pub mod io;
pub mod jenkins;
pub mod measure;
pub mod pages;
pub mod smoothed;
pub mod state_count;
#[cfg(test)]
pub(crate) mod testing;

pub use average_state::{AverageStateParams, average_state, sim_average_states};
pub use canonical::{Canonical, TRIPLES, canonical_names};
pub use domain::{
    DOMAIN_SAMPLES, DomainParams, cluster_count, domain, domain_names, sim_domain_vectors,
};
pub use external::{ExternalInput, ExternalMeasure, ExternalOutput, FileDigest};
pub use hamming::{BitSeq, HammingParams, SimBits, hamming_bit_names, merge_bits, sim_bits};
pub use input::{InputError, SimSpan, sim_spans};
pub use jenkins::{dead_state, jenkins_one_at_a_time};
pub use measure::{
    Characterisation, DistanceKind, MeasureDef, ParamError, ParamKeys, PartialKind, Shape,
    SimPartial, SimVector, characterise, merge_partials, merge_vectors, sim_partials,
};
pub use smoothed::{
    MAX_RADIUS, SimStateLevels, SmoothedStateCountParams, merge_state_levels, sim_state_levels,
    smooth_state_counts, smoothed_state_count,
};
pub use state_count::{
    FilterStage, SimStateCount, StateCountParams, StateCounts, merge_state_counts,
    sim_state_counts, sim_state_counts_direct, state_count,
};

// The measures, one line each (its doc comment, then `Variant(Params)` or `Variant = Unit`
// for a measure without parameters); see "Adding a measure" in `docs/architecture.md`.
// The order is the order of `--measure`'s values and of the pipeline's list of measures.
measure::measures! {
    /// Combined state count ([`state_count()`]); Bray-Curtis distance.
    StateCount(StateCountParams),
    /// Sampled average state ([`average_state()`]); Manhattan distance.
    AverageState(AverageStateParams),
    /// The task's domain-dependent vector ([`domain()`]); Euclidean distance.
    Domain = DomainParams,
    /// The combined state count smoothed by a similarity of states
    /// ([`smoothed_state_count`]); Bray-Curtis over the smoothed maps.
    SmoothedStateCount(SmoothedStateCountParams),
    /// Binarised sensor-effector sequence, compared by Hamming distance ([`hamming`]).
    Hamming(HammingParams),
}
