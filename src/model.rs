//! The base model: the tasks ([`task`]), the world's constants ([`world`]), the size bounds
//! ([`bounds`]), the seeds of the evaluation conditions ([`conditions`]), the plane
//! geometry ([`geometry`]) and the simulation setting ([`setting`]). Imports nothing but
//! [`crate::fmath`] and [`crate::rng`]; everything else builds on it.

pub mod bounds;
pub mod conditions;
pub mod geometry;
pub mod setting;
pub mod task;
pub mod world;
