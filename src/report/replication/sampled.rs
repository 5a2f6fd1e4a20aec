//! A task's numbers at one sampled generation, as the claims read them: the runs'
//! values and summaries per treatment, the between-treatment tests (unpaired Mann-Whitney,
//! or the paired Wilcoxon signed-rank reading) and their texts, and the least number of
//! runs a test can separate.

use crate::report::analysis::{ALPHA, TaskAnalysis};
use crate::report::html::fmt_p;
use crate::report::stats::{Summary, mann_whitney_u, wilcoxon_signed_rank};

/// Runs per treatment a claim needs before it is testable: the smallest n for which the
/// two-sided Mann-Whitney test of [`mann_whitney_u`] can reach p < [`ALPHA`] between two
/// samples of n runs (complete separation). It is 4.
pub fn min_runs() -> usize {
    (1..=20)
        .find(|&n| separable(n, n))
        .expect("some n below 20 separates")
}

/// Whether samples of `na` and `nb` values can differ at p < [`ALPHA`] at all.
pub fn separable(na: usize, nb: usize) -> bool {
    crate::report::stats::smallest_p(na, nb) < ALPHA
}

/// A task's numbers at one sampled generation, by treatment name.
pub(super) struct At<'a> {
    t: &'a TaskAnalysis,
    k: usize,
    /// Tests pair the runs by index (Wilcoxon signed-rank) rather than compare the two
    /// samples (Mann-Whitney).
    paired: bool,
}

/// The outcome of one between-treatment test.
struct PairResult {
    p: f64,
    /// Whether the first treatment is the higher one.
    a_higher: bool,
}

impl<'a> At<'a> {
    /// The numbers of `t` at generation `g`, if `g` is one of its sampled generations.
    pub(super) fn new(t: &'a TaskAnalysis, g: u32, paired: bool) -> Option<At<'a>> {
        t.samples
            .iter()
            .position(|&s| s == g)
            .map(|k| At { t, k, paired })
    }

    /// The (run, value) pairs of treatment `name` (none for an unknown name).
    fn pairs(&self, name: &str) -> Vec<(u32, f64)> {
        self.index(name)
            .map(|i| self.t.treatments[i].samples[self.k].values.clone())
            .unwrap_or_default()
    }

    /// The sampled generation.
    pub(super) fn g(&self) -> u32 {
        self.t.samples[self.k]
    }

    /// The index of treatment `name` in the task's analysis.
    fn index(&self, name: &str) -> Option<usize> {
        self.t.treatments.iter().position(|tr| tr.name == name)
    }

    /// The values of treatment `name`, in run order.
    pub(super) fn values(&self, name: &str) -> Vec<f64> {
        self.index(name)
            .map(|i| {
                self.t.treatments[i].samples[self.k]
                    .values
                    .iter()
                    .map(|&(_, v)| v)
                    .collect()
            })
            .unwrap_or_default()
    }

    /// The summary of treatment `name`'s values (`None` when it has none).
    pub(super) fn summary(&self, name: &str) -> Option<&Summary> {
        self.index(name)
            .and_then(|i| self.t.treatments[i].samples[self.k].summary.as_ref())
    }

    /// How many runs of treatment `name` reached the generation.
    pub(super) fn n(&self, name: &str) -> usize {
        self.values(name).len()
    }

    /// The test of `a` against `b`: Mann-Whitney of the two samples, or (paired) the
    /// Wilcoxon signed-rank test of the runs both have, matched by run index.
    fn test(&self, a: &str, b: &str) -> Option<PairResult> {
        if self.paired {
            let (pa, pb) = (self.pairs(a), self.pairs(b));
            let (mut x, mut y) = (Vec::new(), Vec::new());
            for &(run, v) in &pa {
                if let Some(&(_, w)) = pb.iter().find(|&&(r, _)| r == run) {
                    x.push(v);
                    y.push(w);
                }
            }
            wilcoxon_signed_rank(&x, &y).map(|r| PairResult {
                p: r.p,
                a_higher: r.w_plus > r.n as f64 * (r.n as f64 + 1.0) / 4.0,
            })
        } else {
            let (va, vb) = (self.values(a), self.values(b));
            mann_whitney_u(&va, &vb).map(|r| PairResult {
                p: r.p,
                a_higher: r.u > va.len() as f64 * vb.len() as f64 / 2.0,
            })
        }
    }

    /// Whether `a` is significantly higher than `b`.
    pub(super) fn beats(&self, a: &str, b: &str) -> bool {
        self.test(a, b).is_some_and(|r| r.p < ALPHA && r.a_higher)
    }

    /// Whether every treatment of `names` has at least [`min_runs`] runs.
    pub(super) fn testable(&self, names: &[&str]) -> bool {
        let m = min_runs();
        names.iter().all(|n| self.n(n) >= m)
    }

    /// "`a` vs `b`: p = …" with the direction.
    pub(super) fn pair_text(&self, a: &str, b: &str) -> String {
        match self.test(a, b) {
            None => format!("{a} vs {b}: –"),
            Some(r) => {
                let dir = if r.p < ALPHA {
                    if r.a_higher {
                        format!(" ({a} higher)")
                    } else {
                        format!(" ({b} higher)")
                    }
                } else {
                    String::new()
                };
                format!(
                    "{a} vs {b}: p = {}{dir}{}",
                    fmt_p(r.p),
                    self.effect_text(a, b)
                )
            }
        }
    }

    /// ", Â12 …, Holm p = …" of `a` over `b` from the report's table of tests (Holm over the
    /// generation's pairs), for the unpaired reading; empty for the paired one.
    fn effect_text(&self, a: &str, b: &str) -> String {
        if self.paired {
            return String::new();
        }
        let (Some(ia), Some(ib)) = (self.index(a), self.index(b)) else {
            return String::new();
        };
        let g = self.g();
        let found = self
            .t
            .tests
            .iter()
            .find(|p| p.generation == g && ((p.a, p.b) == (ia, ib) || (p.a, p.b) == (ib, ia)));
        match found {
            Some(p) => match (p.a12(), p.p_holm) {
                (Some(a12), Some(ph)) => {
                    let a12 = if p.a == ia { a12 } else { 1.0 - a12 };
                    format!(
                        ", Â12 {a12:.2} {}, Holm p = {}",
                        crate::report::stats::a12_magnitude(a12),
                        fmt_p(ph)
                    )
                }
                _ => String::new(),
            },
            None => String::new(),
        }
    }

    /// "`name` median (n …)" of each treatment of `names`, comma-separated.
    pub(super) fn median_text(&self, names: &[&str]) -> String {
        names
            .iter()
            .map(|n| match self.summary(n) {
                Some(s) => format!("{n} {:.3} (n {})", s.median, s.n),
                None => format!("{n} – (n 0)"),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_runs_each_are_the_least_a_test_can_separate() {
        assert!(!separable(3, 3));
        assert!(separable(4, 4));
        assert_eq!(min_runs(), 4);
        assert!(!separable(1, 10));
    }
}
