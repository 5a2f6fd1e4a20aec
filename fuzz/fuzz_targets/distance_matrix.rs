#![no_main]
//! Fuzz target `distance_matrix`: [`swarmtrace::fuzz_targets::distance_matrix`].

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmtrace::fuzz_targets::distance_matrix(data));
