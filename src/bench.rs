//! The benchmarks (`swarmtrace bench …`): the simulator and trace writer ([`sim`]), the
//! characterisation passes ([`characterise`]) and a paper-scale generation ([`evolve`]),
//! with the timing and memory helpers they share. A face, like [`crate::cli`]: nothing in
//! the library imports it.

pub mod audit;
pub mod characterise;
pub mod evolve;
pub mod sim;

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
