//! swarmtrace: evolutionary swarm robotics as a deterministic data pipeline over
//! recorded sensor-effector traces (Gomes & Christensen, GECCO 2013).
//!
//! One module per stage: [`sim`] (the simulator), [`trace`] (trace batches and Parquet),
//! [`simulate`] (the `simulate` command), [`characterise`] (state-count, average-state and
//! domain characterisations of traces), [`distance`] (distance matrices), plus the
//! controller ([`genome`], [`network`]), the task definitions ([`task`]) and the seeded
//! random streams ([`rng`]).
#![warn(missing_docs)]

pub mod audit;
pub mod bench;
pub mod characterise;
pub mod cli;
pub mod compare;
pub mod controller;
pub mod distance;
pub mod evolve;
pub mod experiment;
pub mod explore;
pub mod export;
pub mod fmath;
pub mod fuzz_targets;
pub mod model;
pub mod pipeline;
pub mod report;
pub mod rng;
pub mod sim;
pub mod store;
pub mod trace;
