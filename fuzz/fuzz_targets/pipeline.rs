#![no_main]
//! Fuzz target `pipeline`: [`swarmtrace::fuzz_targets::pipeline`].

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmtrace::fuzz_targets::pipeline(data));
