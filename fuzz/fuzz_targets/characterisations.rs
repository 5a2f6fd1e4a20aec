#![no_main]
//! Fuzz target `characterisations`: [`swarmtrace::fuzz_targets::characterisations`].

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmtrace::fuzz_targets::characterisations(data));
