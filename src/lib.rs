//! swarmtrace: evolutionary swarm robotics as a deterministic data pipeline over
//! recorded sensor-effector traces (Gomes & Christensen, GECCO 2013).
//!
//! One module per stage: [`sim`] (the simulator), [`trace`] (trace batches and Parquet),
//! [`simulate`] (the `simulate` command), plus the controller ([`genome`], [`network`]),
//! the task definitions ([`task`]) and the seeded random streams ([`rng`]).
#![warn(missing_docs)]

pub mod bench;
pub mod cli;
pub mod fmath;
pub mod genome;
pub mod neat;
pub mod network;
pub mod novelty;
pub mod rng;
pub mod sim;
pub mod simulate;
pub mod task;
pub mod trace;
