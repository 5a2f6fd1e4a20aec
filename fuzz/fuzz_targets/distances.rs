#![no_main]
//! Fuzz target `distances`: [`swarmtrace::fuzz_targets::distances`].

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmtrace::fuzz_targets::distances(data));
