//! NEAT: mutation, crossover, speciation and reproduction (DESIGN section 8).
//!
//! The entry point is [`reproduce`](fn@reproduce): it takes one evaluated generation
//! (genomes and their scores), speciates it, allocates offspring to species and breeds the
//! next generation.
//! Everything that must survive between generations (species, the adaptive threshold,
//! innovation records, id counters) lives in [`NeatState`], which serialises, so a run can
//! be stopped after any generation and resumed with identical results.
//!
//! Parameters not stated in DESIGN follow Stanley & Miikkulainen (2002); the choices made
//! where both are silent are listed in each item's documentation and in [`NeatParams`].
//!
//! Determinism: all randomness comes from the one [`Stream`](crate::rng::Stream) passed
//! in, consumed in a fixed order (species by id, children in order, genes by innovation,
//! nodes by id); no hash-map iteration order is used anywhere.
//!
//! The code, by stage (everything public is re-exported here):
//!
//! - `neat/params.rs`: [`NeatParams`], [`Flavour`], [`Neat4jParams`], their validation,
//!   [`NeatError`];
//! - `neat/population.rs`: [`GenomeId`], [`SpeciesId`], [`Individual`], [`Child`],
//!   [`Origin`], [`initial_population`];
//! - `neat/innovation.rs`: [`InnovationTracker`];
//! - `neat/state.rs`: [`NeatState`];
//! - `neat/speciate.rs`: [`Species`], [`compatibility`], the Stanley speciation pass;
//! - `neat/select.rs`: offspring allocation ([`allocate`]), breeding pools, uniform and
//!   tournament parent selection;
//! - `neat/crossover.rs`: [`crossover`](fn@crossover);
//! - `neat/mutate.rs`: [`mutate`](fn@mutate), [`add_link`], [`add_node`];
//! - `neat/reproduce.rs`: [`reproduce`](fn@reproduce), the one reproduction loop of both
//!   flavours, which calls one function per stage and asks the flavour's rules for each
//!   stage's choice; [`Reproduction`], [`SpeciesSummary`];
//! - `neat/stanley.rs`: the Stanley flavour's rules;
//! - `neat/neat4j.rs` ([`neat4j`]): the NEAT4J flavour's rules and operators.

mod crossover;
mod innovation;
mod mutate;
pub mod neat4j;
mod params;
mod population;
mod reproduce;
mod select;
mod speciate;
mod stanley;
mod state;
#[cfg(test)]
mod test_util;

pub use crossover::crossover;
pub use innovation::{InnovationTracker, LinkInnovation, Split};
pub use mutate::{add_link, add_node, mutate};
pub use params::{Flavour, Neat4jParams, NeatError, NeatParams};
pub use population::{Child, GenomeId, Individual, Origin, SpeciesId, initial_population};
pub use reproduce::{Reproduction, SpeciesSummary, reproduce};
pub use select::allocate;
pub use speciate::{Species, compatibility};
pub use state::NeatState;
