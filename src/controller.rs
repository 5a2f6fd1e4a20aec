//! The controllers: NEAT genomes ([`genome`]) and the recurrent networks built from them
//! ([`network`]). Data layer: imports only the base ([`crate::model`], [`crate::fmath`],
//! [`crate::rng`]).

pub mod genome;
pub mod network;
