//! The benchmarks (`swarmtrace bench sim|characterise|evolve|audit|explore`): the simulator and
//! trace writer ([`sim`], against the plain scalar loop of [`plain`]), the
//! characterisation passes ([`characterise`]) and external measures' costs ([`external`]), a paper-scale generation ([`evolve`]) and
//! the audit ([`audit`]), the explorer of a run ([`explore`]), with the timing and memory helpers they share. A face, like
//! [`crate::cli`]: nothing in the library imports it.

pub mod audit;
pub mod characterise;
pub mod evolve;
pub mod explore;
pub mod external;
pub mod plain;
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

/// Timed repetitions of a benchmark, at most: a bound on time rather than memory, so that
/// no option makes a benchmark run for days.
pub const MAX_REPEAT: u32 = 1000;

/// Checks a benchmark's sizes before it starts: every size at least its minimum (`sizes`:
/// option, value, minimum), the repetitions at most [`MAX_REPEAT`], the steps and
/// simulations within their bounds ([`crate::model::bounds`]), and the simulations whose
/// traces the benchmark keeps in memory at once (`held`: the options it is the product of,
/// and the number) within the memory budget.
pub(crate) fn check_sizes(
    sizes: &[(&str, u64, u64)],
    steps: (&str, u64),
    sims: (&str, u64),
    held: (&str, u64),
    repeat: Option<(&str, u32)>,
) -> anyhow::Result<()> {
    use crate::model::bounds::*;
    for &(key, value, min) in sizes {
        if value < min {
            anyhow::bail!("{key} must be at least {min} (got {value})");
        }
    }
    if let Some((key, r)) = repeat {
        check(
            key,
            r as u64,
            MAX_REPEAT as u64,
            "a bound on the benchmark's time",
        )?;
    }
    check_steps(steps.0, steps.1)?;
    check_sims(sims.0, sims.1)?;
    let one = steps.1.max(1) * MAX_ROBOTS * ROBOT_STEP_BYTES;
    check(
        held.0,
        held.1,
        MEMORY_BUDGET / one,
        &format!(
            "the benchmark keeps that many simulations' traces of {} steps in memory at once; they must fit the {} GiB memory budget",
            steps.1,
            MEMORY_BUDGET >> 30
        ),
    )?;
    Ok(())
}
