#![no_main]
//! Fuzz target `genome`: [`swarmtrace::fuzz_targets::genome`].

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmtrace::fuzz_targets::genome(data));
