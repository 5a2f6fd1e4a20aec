//! The benchmarks (`swarmtrace bench sim|characterise|evolve|audit`): the simulator and
//! trace writer ([`sim`]), the characterisation passes ([`characterise`]), a paper-scale
//! generation ([`evolve`]) and the audit ([`audit`]), with the timing and memory helpers
//! they share. A face, like [`crate::cli`]: nothing in
//! the library imports it.

pub mod audit;
pub mod characterise;
pub mod evolve;
pub mod sim;

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};

use crate::model::task::Task;

/// The `--task` values (from [`Task::ALL`]), as in [`crate::cli`] (which the benchmarks
/// may not import).
pub fn task_parser() -> impl TypedValueParser<Value = Task> {
    PossibleValuesParser::new(Task::ALL.map(|t| PossibleValue::new(t.name())))
        .map(|s| Task::from_name(&s).expect("a listed task name"))
}

/// Peak resident set size of this process in kB (`VmHWM` of `/proc/self/status`), `None`
/// where the kernel does not report it.
pub fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}
