#![no_main]
//! Fuzz target `trace_pages`: [`swarmtrace::fuzz_targets::trace_pages`].

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmtrace::fuzz_targets::trace_pages(data));
