#![no_main]
//! Fuzz target `manifest`: [`swarmtrace::fuzz_targets::manifest`].

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmtrace::fuzz_targets::manifest(data));
