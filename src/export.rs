//! Exports for other tools: a trace as MCAP for Foxglove ([`mcap`]) and a genome as JSON or
//! a Graphviz graph ([`genome`]). Near the top of the stage layer (only `explore` is above): reads traces, audits and
//! genomes, and nothing imports it but the command line.

pub mod genome;
pub mod mcap;
