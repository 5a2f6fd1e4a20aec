#![no_main]
//! Fuzz target `trace`: [`swarmtrace::fuzz_targets::trace`].

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmtrace::fuzz_targets::trace(data));
