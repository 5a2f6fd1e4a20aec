//! The sampled average state ([`average_state`]): the canonical vector averaged over
//! robots and `W` time windows, with eight-accumulator sums compiled for AVX2 where the CPU
//! has it (same results).

use serde::{Deserialize, Serialize};

use super::canonical::{Canonical, Element, Source, applied, col, norm, stop};
use super::input::{InputError, one_individual_sims, sim_spans};
use super::measure::{
    Characterisation, DistanceKind, MeasureDef, ParamError, ParamKeys, PartialKind, Shape,
    SimPartial, SimVector, merge_vectors, vectors,
};
use super::{Measure, canonical::canonical_names};
use crate::model::task::{EFFECTOR_NAMES, Task};
use crate::trace::TraceBatch;

/// Parameters of the sampled average state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct AverageStateParams {
    /// Number of time windows W, ≥ 1 (default 10; the paper tries 1, 10 and 50). Every
    /// simulation's step count must be divisible by W.
    pub windows: u32,
}

impl Default for AverageStateParams {
    fn default() -> Self {
        AverageStateParams { windows: 10 }
    }
}

impl AverageStateParams {
    /// Checks W ≥ 1.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.windows == 0 {
            return Err(ParamError::Range {
                name: "windows",
                value: "0".into(),
                expected: "an integer ≥ 1 that divides the steps",
            });
        }
        Ok(())
    }
}

impl MeasureDef for AverageStateParams {
    fn name(&self) -> &'static str {
        "average-state"
    }

    fn help(&self) -> &'static str {
        "Average state over time windows (flag --windows); Manhattan distance"
    }

    fn keys(&self) -> &'static [&'static str] {
        &["windows"]
    }

    fn with_keys(&self, keys: &ParamKeys) -> Measure {
        Measure::AverageState(AverageStateParams {
            windows: keys.windows.unwrap_or(self.windows),
        })
    }

    fn params_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("params serialise")
    }

    fn validate(&self) -> Result<(), ParamError> {
        AverageStateParams::validate(self)
    }

    fn setting_name(&self) -> String {
        format!("average-state-windows{}", self.windows)
    }

    fn distance(&self) -> DistanceKind {
        DistanceKind::Manhattan
    }

    fn shape(&self) -> Shape {
        Shape::Vector
    }

    fn element_names(&self, task: Task) -> &'static [&'static str] {
        canonical_names(task)
    }

    fn vector_len(&self, task: Task) -> Option<usize> {
        Some(canonical_names(task).len() * self.windows as usize)
    }

    fn steps_multiple(&self) -> Option<u32> {
        Some(self.windows)
    }

    fn columns(&self, task: Task) -> Vec<&'static str> {
        let mut cols: Vec<&'static str> = task.sensor_names().to_vec();
        cols.extend(EFFECTOR_NAMES);
        cols
    }

    fn partial_kind(&self) -> PartialKind {
        PartialKind {
            pass: "average-state",
            params: [self.windows as u64, 0],
        }
    }

    fn sim_partials(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Vec<SimPartial>, InputError> {
        Ok(sim_average_states(rows, canon, self)?
            .into_iter()
            .map(SimPartial::Vector)
            .collect())
    }

    fn merge_partials(&self, partials: &[SimPartial], _task: Task) -> Characterisation {
        Characterisation::Vector(merge_vectors(&vectors(partials)))
    }

    fn characterise(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Characterisation, InputError> {
        Ok(Characterisation::Vector(average_state(rows, canon, self)?))
    }
}

/// Sum of `f(i)` over `i in 0..len`, with eight interleaved accumulators added in a fixed
/// order (deterministic, and vectorisable).
#[inline(always)]
fn sum8(len: usize, f: impl Fn(usize) -> f64) -> f64 {
    let mut acc = [0.0f64; 8];
    let full = len / 8 * 8;
    let mut i = 0;
    while i < full {
        for (k, a) in acc.iter_mut().enumerate() {
            *a += f(i + k);
        }
        i += 8;
    }
    for (k, a) in acc.iter_mut().enumerate().take(len - full) {
        *a += f(full + k);
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

impl Source {
    /// Whether the range is [0, 1], where v' = clamp(v, 0, 1) exactly.
    fn is_unit(&self) -> bool {
        self.lo == 0.0 && self.span == 1.0
    }
}

/// clamp(v, 0, 1) in f64: [`norm`] of a [0, 1] field, exactly.
#[inline(always)]
fn unit(v: f32) -> f64 {
    (v as f64).clamp(0.0, 1.0)
}

/// Σ v' of an element over rows `a..b`. A triple whose sources share their range takes
/// the f32 maximum first (equal, since the normalisation is monotone).
#[inline(always)]
fn window_sum(rows: &TraceBatch, e: &Element, a: usize, b: usize) -> f64 {
    let len = b - a;
    match *e {
        Element::One(s) => {
            let c = &col(rows, s.column)[a..b];
            if s.is_unit() {
                sum8(len, |r| unit(c[r]))
            } else {
                sum8(len, |r| norm(c[r], s))
            }
        }
        Element::Stop(c) => {
            let c = &col(rows, c)[a..b];
            sum8(len, |r| stop(c[r]))
        }
        Element::Wheel(s, h) => {
            let c = &col(rows, s.column)[a..b];
            let h = &col(rows, h)[a..b];
            sum8(len, |r| norm(applied(c[r], h[r]), s))
        }
        Element::Max3([s0, s1, s2]) => {
            let c0 = &col(rows, s0.column)[a..b];
            let c1 = &col(rows, s1.column)[a..b];
            let c2 = &col(rows, s2.column)[a..b];
            let shared =
                (s1.lo, s1.span) == (s0.lo, s0.span) && (s2.lo, s2.span) == (s0.lo, s0.span);
            if shared && s0.is_unit() {
                sum8(len, |r| unit(c0[r].max(c1[r]).max(c2[r])))
            } else if shared {
                sum8(len, |r| norm(c0[r].max(c1[r]).max(c2[r]), s0))
            } else {
                sum8(len, |r| {
                    norm(c0[r], s0).max(norm(c1[r], s1)).max(norm(c2[r], s2))
                })
            }
        }
    }
}

/// The window means of one simulation, window-major, into `values` (n · W).
#[inline(always)]
fn average_span_generic(
    rows: &TraceBatch,
    canon: &Canonical,
    start: usize,
    per: usize,
    values: &mut [f64],
) {
    let n = canon.len();
    for (i, e) in canon.elements.iter().enumerate() {
        for (win, chunk) in values.chunks_exact_mut(n).enumerate() {
            let a = start + win * per;
            chunk[i] = window_sum(rows, e, a, a + per) / per as f64;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn average_span_avx2(
    rows: &TraceBatch,
    canon: &Canonical,
    start: usize,
    per: usize,
    values: &mut [f64],
) {
    average_span_generic(rows, canon, start, per, values)
}

/// [`average_span_generic`] with AVX2 code where the CPU has it (same results).
fn average_span(
    rows: &TraceBatch,
    canon: &Canonical,
    start: usize,
    per: usize,
    values: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { average_span_avx2(rows, canon, start, per, values) };
    }
    average_span_generic(rows, canon, start, per, values)
}

/// Per-simulation sampled average states of every simulation in `rows`: for window w and
/// element i, the mean of v' over the window's steps and all robots; window-major, length
/// n · W. Every simulation's steps must be divisible by W. Reads the id columns, the
/// sensors and effectors (dead robots' rows count with the values they hold).
pub fn sim_average_states(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &AverageStateParams,
) -> Result<Vec<SimVector>, InputError> {
    let spans = sim_spans(rows, canon.task.robots())?;
    canon.check_columns(rows)?;
    let w = p.windows.max(1);
    let n = canon.len();
    let robots = canon.task.robots();
    let mut out = Vec::with_capacity(spans.len());
    for sp in spans {
        if sp.steps % w != 0 {
            return Err(InputError::Windows {
                individual: sp.individual,
                sim: sp.sim,
                steps: sp.steps,
                windows: w,
            });
        }
        let per = (sp.steps / w) as usize * robots;
        let mut values = vec![0.0; n * w as usize];
        average_span(rows, canon, sp.start, per, &mut values);
        out.push(SimVector {
            individual: sp.individual,
            sim: sp.sim,
            values,
        });
    }
    Ok(out)
}

/// The sampled average state of one individual's simulations in `rows`.
pub fn average_state(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &AverageStateParams,
) -> Result<Vec<f64>, InputError> {
    let sims = sim_average_states(rows, canon, p)?;
    one_individual_sims(&sims.iter().map(|s| s.individual).collect::<Vec<_>>())?;
    Ok(merge_vectors(&sims))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::testing::{blank, set};
    use crate::model::task::Task;

    #[test]
    fn average_state_windows_are_window_major() {
        let task = Task::Aggregation;
        let c = Canonical::for_task(task);
        // 2 sims × 4 steps, W = 2. In sim 0, e_left = step / 4 for robot 0 only; in sim
        // 1, s_near = 1 for every robot in steps 2 and 3.
        let mut b = blank(task, 1, 2, 4);
        for t in 0..4 {
            set(&mut b, task, t * 7, "e_left", t as f32 / 4.0);
            if t >= 2 {
                for r in 0..7 {
                    set(&mut b, task, 28 + t * 7 + r, "s_near", 1.0);
                }
            }
        }
        set(&mut b, task, 3, "s_robot_4", 0.5); // sim 0, step 0, robot 3: back
        let sims = sim_average_states(&b, &c, &AverageStateParams { windows: 2 }).unwrap();
        let n = 12;
        let mut w0 = vec![0.0; 2 * n];
        w0[9] = (0.0 + 0.25) / 14.0; // window 0: steps 0, 1 of robot 0
        w0[n + 9] = (0.5 + 0.75) / 14.0;
        w0[6] = 0.5 / 14.0;
        assert_eq!(sims[0].values.len(), 24);
        for (a, e) in sims[0].values.iter().zip(&w0) {
            assert!((a - e).abs() < 1e-15, "{:?}", sims[0].values);
        }
        let mut w1 = vec![0.0; 2 * n];
        w1[n + 8] = 1.0;
        assert_eq!(sims[1].values, w1);
        let merged = average_state(&b, &c, &AverageStateParams { windows: 2 }).unwrap();
        for i in 0..2 * n {
            assert!((merged[i] - (w0[i] + w1[i]) / 2.0).abs() < 1e-15);
        }
        // W = 1 is the mean over the whole simulation; W = 3 does not divide 4 steps.
        let one = average_state(&b, &c, &AverageStateParams { windows: 1 }).unwrap();
        assert!((one[8] - 0.25).abs() < 1e-15);
        let e = average_state(&b, &c, &AverageStateParams { windows: 3 }).unwrap_err();
        assert!(
            matches!(
                e,
                InputError::Windows {
                    steps: 4,
                    windows: 3,
                    ..
                }
            ),
            "{e}"
        );
    }
}
