#![no_main]
//! Fuzz target `run_state`: [`swarmtrace::fuzz_targets::run_state`].

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmtrace::fuzz_targets::run_state(data));
