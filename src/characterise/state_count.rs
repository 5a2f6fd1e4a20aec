//! The combined state count ([`state_count`]): a sparse map from the Jenkins hash of the
//! discretised canonical state vector to the time the swarm spent in that state, computed
//! per simulation ([`sim_state_counts`], by a threshold kernel for K ≤ 9 or the direct f64
//! kernel) and merged with the filter ([`merge_state_counts`]).

use serde::{Deserialize, Serialize};

use super::canonical::{
    Canonical, Column, Element, HALT_THRESHOLD, Source, applied, canonical_columns, col, level,
    norm, stop,
};
use super::input::{InputError, SimSpan, check_len, one_individual_sims, sim_spans};
use super::jenkins::{dead_state, jenkins_finish, jenkins_mix};
use super::measure::{
    Characterisation, DistanceKind, MeasureDef, ParamError, ParamKeys, PartialKind, Shape,
    SimPartial,
};
use super::{Measure, canonical::canonical_names};
use crate::model::task::Task;
use crate::trace::TraceBatch;

/// Where the state-count filter is applied.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilterStage {
    /// On the merged map of all simulations (DESIGN section 6; the authors' code).
    #[default]
    Merged,
    /// On each simulation's map before merging (a reading of the paper's Algorithm 1).
    PerSim,
}

impl FilterStage {
    /// The suffix of a sweep setting's name: nothing for merged, `-per-sim`.
    pub fn suffix(self) -> &'static str {
        match self {
            FilterStage::Merged => "",
            FilterStage::PerSim => "-per-sim",
        }
    }

    /// The name used on the command line and in file metadata.
    pub fn name(self) -> &'static str {
        match self {
            FilterStage::Merged => "merged",
            FilterStage::PerSim => "per-sim",
        }
    }
}

/// Parameters of the combined state count.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct StateCountParams {
    /// Discretisation levels K per value, in 2..=255 (default 3). Each normalised value v'
    /// becomes round(v'·(K − 1)), half away from zero; 0xFF is left for the dead state.
    pub k: u32,
    /// Filter threshold T, a fraction of the total count in [0, 1) (default 0.01): states
    /// with count ≤ T·(sum of counts) are dropped.
    pub filter: f64,
    /// Where the filter applies (default [`FilterStage::Merged`]).
    #[serde(default)]
    pub filter_stage: FilterStage,
}

impl Default for StateCountParams {
    fn default() -> Self {
        StateCountParams {
            k: 3,
            filter: 0.01,
            filter_stage: FilterStage::Merged,
        }
    }
}

impl StateCountParams {
    /// Checks K ∈ 2..=255 and T ∈ [0, 1).
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(2..=255).contains(&self.k) {
            return Err(ParamError::Range {
                name: "k",
                value: self.k.to_string(),
                expected: "an integer in 2..=255",
            });
        }
        if !(0.0..1.0).contains(&self.filter) {
            return Err(ParamError::Range {
                name: "filter",
                value: self.filter.to_string(),
                expected: "a fraction in [0, 1)",
            });
        }
        Ok(())
    }
}

impl MeasureDef for StateCountParams {
    fn name(&self) -> &'static str {
        "state-count"
    }

    fn help(&self) -> &'static str {
        "Combined state count (flags --k, --filter, --filter-stage); Bray-Curtis distance"
    }

    fn keys(&self) -> &'static [&'static str] {
        &["k", "filter", "filter_stage"]
    }

    fn with_keys(&self, keys: &ParamKeys) -> Measure {
        Measure::StateCount(StateCountParams {
            k: keys.k.unwrap_or(self.k),
            filter: keys.filter.unwrap_or(self.filter),
            filter_stage: keys.filter_stage.unwrap_or(self.filter_stage),
        })
    }

    fn params_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("params serialise")
    }

    fn validate(&self) -> Result<(), ParamError> {
        StateCountParams::validate(self)
    }

    fn setting_name(&self) -> String {
        format!(
            "state-count-k{}-filter{}{}",
            self.k,
            self.filter,
            self.filter_stage.suffix()
        )
    }

    fn distance(&self) -> DistanceKind {
        DistanceKind::BrayCurtis
    }

    fn shape(&self) -> Shape {
        Shape::StateCounts
    }

    fn element_names(&self, task: Task) -> &'static [&'static str] {
        canonical_names(task)
    }

    fn columns(&self, task: Task) -> Vec<&'static str> {
        canonical_columns(task)
    }

    fn partial_kind(&self) -> PartialKind {
        PartialKind {
            pass: "state-count",
            params: [self.k as u64, 0],
        }
    }

    fn sim_partials(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Vec<SimPartial>, InputError> {
        Ok(sim_state_counts(rows, canon, self.k)?
            .into_iter()
            .map(SimPartial::States)
            .collect())
    }

    fn merge_partials(&self, partials: &[SimPartial], task: Task) -> Characterisation {
        let sims: Vec<SimStateCount> = partials
            .iter()
            .filter_map(|s| match s {
                SimPartial::States(s) => Some(s.clone()),
                _ => None,
            })
            .collect();
        Characterisation::StateCounts(merge_state_counts(&sims, task.robots(), self))
    }

    fn characterise(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Characterisation, InputError> {
        Ok(Characterisation::StateCounts(state_count(
            rows, canon, self,
        )?))
    }
}

/// A state-count characterisation: `(state hash, count)` sorted by state, counts > 0.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StateCounts {
    /// The states and their counts (robot-steps / N, summed over simulations and divided by
    /// their number), sorted by state, each state once.
    pub states: Vec<(u32, f64)>,
}

/// One simulation's state count before merging: integer robot-step counts per state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimStateCount {
    /// The individual.
    pub individual: u32,
    /// The simulation.
    pub sim: u32,
    /// Robot-steps of the simulation (steps · N, dead robots included).
    pub robot_steps: u64,
    /// `(state, robot-steps in it)`, sorted by state.
    pub counts: Vec<(u32, u32)>,
}

/// Rows hashed per pass over the columns (keeps the scratch buffers in L1).
pub(super) const CHUNK: usize = 1024;

/// An open-addressing counter of u32 keys (count 0 marks an empty slot). Its iteration
/// order never reaches an output: [`CountTable::drain_sorted`] sorts by key.
pub(super) struct CountTable {
    keys: Vec<u32>,
    counts: Vec<u32>,
    used: Vec<u32>,
    /// The first row of each key, per slot; empty unless [`CountTable::add_first`] is used
    /// (the plain state count never touches it).
    first: Vec<u32>,
    bits: u32,
}

impl CountTable {
    pub(super) fn new() -> Self {
        let bits = 10;
        CountTable {
            keys: vec![0; 1 << bits],
            counts: vec![0; 1 << bits],
            used: Vec::new(),
            first: Vec::new(),
            bits,
        }
    }

    #[inline(always)]
    fn slot(&self, key: u32) -> usize {
        (key.wrapping_mul(0x9E37_79B9) >> (32 - self.bits)) as usize
    }

    #[inline]
    fn add(&mut self, key: u32) {
        let mask = (1usize << self.bits) - 1;
        let mut i = self.slot(key);
        loop {
            let c = self.counts[i];
            if c == 0 {
                self.keys[i] = key;
                self.counts[i] = 1;
                self.used.push(i as u32);
                if self.used.len() * 2 > self.keys.len() {
                    self.grow();
                }
                return;
            }
            if self.keys[i] == key {
                self.counts[i] = c + 1;
                return;
            }
            i = (i + 1) & mask;
        }
    }

    /// [`CountTable::add`], also recording `row` when `key` is new.
    #[inline]
    pub(super) fn add_first(&mut self, key: u32, row: u32) {
        if self.first.len() != self.keys.len() {
            self.first.resize(self.keys.len(), 0);
        }
        let mask = (1usize << self.bits) - 1;
        let mut i = self.slot(key);
        loop {
            let c = self.counts[i];
            if c == 0 {
                self.keys[i] = key;
                self.counts[i] = 1;
                self.first[i] = row;
                self.used.push(i as u32);
                if self.used.len() * 2 > self.keys.len() {
                    self.grow();
                }
                return;
            }
            if self.keys[i] == key {
                self.counts[i] = c + 1;
                return;
            }
            i = (i + 1) & mask;
        }
    }

    fn grow(&mut self) {
        let with_first = !self.first.is_empty();
        let entries: Vec<(u32, u32, u32)> = self
            .used
            .iter()
            .map(|&i| {
                let i = i as usize;
                let f = if with_first { self.first[i] } else { 0 };
                (self.keys[i], self.counts[i], f)
            })
            .collect();
        self.bits += 1;
        self.keys = vec![0; 1 << self.bits];
        self.counts = vec![0; 1 << self.bits];
        if with_first {
            self.first = vec![0; 1 << self.bits];
        }
        self.used.clear();
        let mask = (1usize << self.bits) - 1;
        for (k, c, f) in entries {
            let mut i = self.slot(k);
            while self.counts[i] != 0 {
                i = (i + 1) & mask;
            }
            self.keys[i] = k;
            self.counts[i] = c;
            if with_first {
                self.first[i] = f;
            }
            self.used.push(i as u32);
        }
    }

    /// [`CountTable::drain_sorted`] with each key's first row (the table must have been
    /// filled with [`CountTable::add_first`]).
    pub(super) fn drain_sorted_first(&mut self, out: &mut Vec<(u32, u32, u32)>) {
        out.clear();
        for &i in &self.used {
            let i = i as usize;
            out.push((self.keys[i], self.counts[i], self.first[i]));
            self.counts[i] = 0;
        }
        self.used.clear();
        out.sort_unstable_by_key(|&(k, _, _)| k);
    }

    /// Moves the entries into `out`, sorted by key, and empties the table.
    fn drain_sorted(&mut self, out: &mut Vec<(u32, u32)>) {
        out.clear();
        for &i in &self.used {
            let i = i as usize;
            out.push((self.keys[i], self.counts[i]));
            self.counts[i] = 0;
        }
        self.used.clear();
        out.sort_unstable_by_key(|&(k, _)| k);
    }
}

/// Most thresholds a source keeps: K ≤ [`MAX_THRESHOLDS`] + 1 uses the threshold kernel,
/// larger K the direct f64 kernel (same results, slower).
pub(super) const MAX_THRESHOLDS: usize = 8;

/// The level of a stored value at K levels, by the definition: round(v'·(K − 1)) half away
/// from zero, v' = clamp((v − min)/(max − min), 0, 1) in f64.
#[inline(always)]
fn level_of(v: f32, s: Source, km1: f64) -> u32 {
    level(norm(v, s) * km1)
}

/// f32 → u32 preserving the order of finite values (and of ±0 as −0 < +0).
fn ordered_key(v: f32) -> u32 {
    let b = v.to_bits();
    if b >> 31 == 1 { !b } else { b | 0x8000_0000 }
}

fn from_ordered_key(k: u32) -> f32 {
    if k >> 31 == 1 {
        f32::from_bits(k & 0x7fff_ffff)
    } else {
        f32::from_bits(!k)
    }
}

/// Thresholds t_1..t_{K−1} of a source such that, for every finite stored value v,
/// level_of(v) = #{j : v ≥ t_j}. level_of is non-decreasing in v (each step of the
/// normalisation is a correctly rounded monotone operation), so t_j is the smallest
/// finite f32 with level ≥ j, found by bisection over the ordered f32 values.
fn thresholds(s: Source, km1: u32) -> [f32; MAX_THRESHOLDS] {
    let mut t = [f32::INFINITY; MAX_THRESHOLDS];
    let k = km1 as f64;
    for (j, tj) in t.iter_mut().enumerate().take(km1 as usize) {
        let want = j as u32 + 1;
        let (mut lo, mut hi) = (ordered_key(-f32::MAX), ordered_key(f32::MAX));
        if level_of(f32::MAX, s, k) < want {
            continue;
        }
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if level_of(from_ordered_key(mid), s, k) >= want {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        *tj = from_ordered_key(lo);
    }
    t
}

/// An element of the canonical vector prepared for the threshold kernel.
#[derive(Clone, Copy, Debug)]
pub(super) enum LevelElement {
    One(Column, [f32; MAX_THRESHOLDS]),
    /// A triple whose sources share their range: the level of the f32 maximum.
    Max3Shared([Column; 3], [f32; MAX_THRESHOLDS]),
    /// A triple of different ranges: the maximum of the three levels.
    Max3([Column; 3], [[f32; MAX_THRESHOLDS]; 3]),
    /// The effective stop: level K − 1 halted, 0 moving.
    Stop(Column, u32),
    /// An applied wheel speed (wheel column, halt column).
    Wheel(Column, Column, [f32; MAX_THRESHOLDS]),
}

pub(super) fn level_elements(canon: &Canonical, km1: u32) -> Vec<LevelElement> {
    canon
        .elements
        .iter()
        .map(|e| match *e {
            Element::One(s) => LevelElement::One(s.column, thresholds(s, km1)),
            Element::Stop(h) => LevelElement::Stop(h, km1),
            Element::Wheel(s, h) => LevelElement::Wheel(s.column, h, thresholds(s, km1)),
            Element::Max3(s) => {
                let cols = s.map(|s| s.column);
                if s.iter().all(|x| (x.lo, x.span) == (s[0].lo, s[0].span)) {
                    LevelElement::Max3Shared(cols, thresholds(s[0], km1))
                } else {
                    LevelElement::Max3(cols, s.map(|s| thresholds(s, km1)))
                }
            }
        })
        .collect()
}

#[inline(always)]
fn count_at_least<const L: usize>(v: f32, t: &[f32; MAX_THRESHOLDS]) -> u32 {
    let mut d = 0;
    for tj in &t[..L] {
        d += (v >= *tj) as u32;
    }
    d
}

/// Hashes rows `start..start + h.len()` into `h` with the threshold kernel at K = L + 1:
/// the Jenkins hash of the discretised canonical vector, or `dead`.
#[inline(always)]
fn hash_chunk_levels<const L: usize>(
    rows: &TraceBatch,
    elems: &[LevelElement],
    dead: u32,
    start: usize,
    h: &mut [u32],
) {
    let len = h.len();
    h.fill(0);
    for e in elems {
        match e {
            LevelElement::One(c, t) => {
                let c = &col(rows, *c)[start..start + len];
                for (hv, &v) in h.iter_mut().zip(c) {
                    *hv = jenkins_mix(*hv, count_at_least::<L>(v, t));
                }
            }
            LevelElement::Max3Shared([c0, c1, c2], t) => {
                let c0 = &col(rows, *c0)[start..start + len];
                let c1 = &col(rows, *c1)[start..start + len];
                let c2 = &col(rows, *c2)[start..start + len];
                for (((hv, &a), &b), &c) in h.iter_mut().zip(c0).zip(c1).zip(c2) {
                    *hv = jenkins_mix(*hv, count_at_least::<L>(a.max(b).max(c), t));
                }
            }
            LevelElement::Max3([c0, c1, c2], [t0, t1, t2]) => {
                let c0 = &col(rows, *c0)[start..start + len];
                let c1 = &col(rows, *c1)[start..start + len];
                let c2 = &col(rows, *c2)[start..start + len];
                for (((hv, &a), &b), &c) in h.iter_mut().zip(c0).zip(c1).zip(c2) {
                    let d = count_at_least::<L>(a, t0)
                        .max(count_at_least::<L>(b, t1))
                        .max(count_at_least::<L>(c, t2));
                    *hv = jenkins_mix(*hv, d);
                }
            }
            LevelElement::Stop(c, km1) => {
                let c = &col(rows, *c)[start..start + len];
                for (hv, &v) in h.iter_mut().zip(c) {
                    *hv = jenkins_mix(*hv, (v > HALT_THRESHOLD) as u32 * km1);
                }
            }
            LevelElement::Wheel(w, s, t) => {
                let w = &col(rows, *w)[start..start + len];
                let s = &col(rows, *s)[start..start + len];
                for ((hv, &v), &halt) in h.iter_mut().zip(w).zip(s) {
                    *hv = jenkins_mix(*hv, count_at_least::<L>(applied(v, halt), t));
                }
            }
        }
    }
    finish_chunk(rows, dead, start, h);
}

#[inline(always)]
fn finish_chunk(rows: &TraceBatch, dead: u32, start: usize, h: &mut [u32]) {
    let alive = &rows.alive[start..start + h.len()];
    for (hv, &a) in h.iter_mut().zip(alive) {
        let f = jenkins_finish(*hv);
        *hv = if a { f } else { dead };
    }
}

/// The direct kernel (any K): the definition, computed per value in f64.
#[inline(always)]
fn hash_chunk_direct(
    rows: &TraceBatch,
    canon: &Canonical,
    km1: f64,
    dead: u32,
    start: usize,
    h: &mut [u32],
) {
    let len = h.len();
    h.fill(0);
    for e in &canon.elements {
        match *e {
            Element::One(s) => {
                let c = &col(rows, s.column)[start..start + len];
                for (hv, &v) in h.iter_mut().zip(c) {
                    *hv = jenkins_mix(*hv, level(norm(v, s) * km1));
                }
            }
            Element::Max3([s0, s1, s2]) => {
                let c0 = &col(rows, s0.column)[start..start + len];
                let c1 = &col(rows, s1.column)[start..start + len];
                let c2 = &col(rows, s2.column)[start..start + len];
                for (((hv, &a), &b), &c) in h.iter_mut().zip(c0).zip(c1).zip(c2) {
                    let v = norm(a, s0).max(norm(b, s1)).max(norm(c, s2));
                    *hv = jenkins_mix(*hv, level(v * km1));
                }
            }
            Element::Stop(c) => {
                let c = &col(rows, c)[start..start + len];
                for (hv, &v) in h.iter_mut().zip(c) {
                    *hv = jenkins_mix(*hv, level(stop(v) * km1));
                }
            }
            Element::Wheel(s, hc) => {
                let w = &col(rows, s.column)[start..start + len];
                let hc = &col(rows, hc)[start..start + len];
                for ((hv, &v), &halt) in h.iter_mut().zip(w).zip(hc) {
                    *hv = jenkins_mix(*hv, level(norm(applied(v, halt), s) * km1));
                }
            }
        }
    }
    finish_chunk(rows, dead, start, h);
}

/// How a chunk is hashed: the threshold kernel for small K, the direct one otherwise.
pub(super) enum Hasher<'a> {
    Levels(u32, Vec<LevelElement>),
    Direct(&'a Canonical, f64),
}

impl Hasher<'_> {
    #[inline(always)]
    fn hash_generic(&self, rows: &TraceBatch, dead: u32, start: usize, h: &mut [u32]) {
        match self {
            Hasher::Levels(km1, e) => match km1 {
                1 => hash_chunk_levels::<1>(rows, e, dead, start, h),
                2 => hash_chunk_levels::<2>(rows, e, dead, start, h),
                3 => hash_chunk_levels::<3>(rows, e, dead, start, h),
                4 => hash_chunk_levels::<4>(rows, e, dead, start, h),
                5 => hash_chunk_levels::<5>(rows, e, dead, start, h),
                6 => hash_chunk_levels::<6>(rows, e, dead, start, h),
                7 => hash_chunk_levels::<7>(rows, e, dead, start, h),
                _ => hash_chunk_levels::<8>(rows, e, dead, start, h),
            },
            Hasher::Direct(c, km1) => hash_chunk_direct(rows, c, *km1, dead, start, h),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn hash_avx2(&self, rows: &TraceBatch, dead: u32, start: usize, h: &mut [u32]) {
        self.hash_generic(rows, dead, start, h)
    }

    /// Hashes a chunk, with AVX2 code where the CPU has it (same results: the kernels use
    /// only exactly rounded operations, in the same order).
    pub(super) fn hash(&self, rows: &TraceBatch, dead: u32, start: usize, h: &mut [u32]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.hash_avx2(rows, dead, start, h) };
        }
        self.hash_generic(rows, dead, start, h)
    }
}

/// Per-simulation state counts of every simulation in `rows` (any individuals, ordered),
/// at K levels (`k` in 2..=255). Reads the id columns, `alive`, the sensors and effectors.
pub fn sim_state_counts(
    rows: &TraceBatch,
    canon: &Canonical,
    k: u32,
) -> Result<Vec<SimStateCount>, InputError> {
    let spans = sim_spans(rows, canon.task.robots())?;
    canon.check_columns(rows)?;
    check_len("alive", rows.alive.len(), rows.len())?;
    let km1 = k.clamp(2, 255) - 1;
    let hasher = if km1 as usize <= MAX_THRESHOLDS {
        Hasher::Levels(km1, level_elements(canon, km1))
    } else {
        Hasher::Direct(canon, km1 as f64)
    };
    Ok(count_spans(rows, canon, &spans, &hasher))
}

fn count_spans(
    rows: &TraceBatch,
    canon: &Canonical,
    spans: &[SimSpan],
    hasher: &Hasher,
) -> Vec<SimStateCount> {
    let dead = dead_state(canon.len());
    let robots = canon.task.robots();
    let mut table = CountTable::new();
    let mut h = [0u32; CHUNK];
    let mut out = Vec::with_capacity(spans.len());
    for sp in spans {
        let end = sp.start + sp.steps as usize * robots;
        let mut a = sp.start;
        while a < end {
            let len = CHUNK.min(end - a);
            let hs = &mut h[..len];
            hasher.hash(rows, dead, a, hs);
            for &v in hs.iter() {
                table.add(v);
            }
            a += len;
        }
        let mut counts = Vec::new();
        table.drain_sorted(&mut counts);
        out.push(SimStateCount {
            individual: sp.individual,
            sim: sp.sim,
            robot_steps: (end - sp.start) as u64,
            counts,
        });
    }
    out
}

/// [`sim_state_counts`] with the direct f64 kernel at every K (a reference for tests and
/// benchmarks; same results).
pub fn sim_state_counts_direct(
    rows: &TraceBatch,
    canon: &Canonical,
    k: u32,
) -> Result<Vec<SimStateCount>, InputError> {
    let spans = sim_spans(rows, canon.task.robots())?;
    canon.check_columns(rows)?;
    check_len("alive", rows.alive.len(), rows.len())?;
    let km1 = (k.clamp(2, 255) - 1) as f64;
    Ok(count_spans(
        rows,
        canon,
        &spans,
        &Hasher::Direct(canon, km1),
    ))
}

/// Merges one individual's simulations (DESIGN section 6): counts are summed and divided
/// by the number of simulations, each robot-step weighing 1/N (`robots`); states with
/// count ≤ T·(sum of counts) are dropped, on the merged map or on each simulation's map
/// as `p.filter_stage` says.
///
/// Counts are kept as integer robot-steps until the end, so the filter compares exact
/// integers (n ≤ T·total, one f64 product) and each count is one division,
/// n / (N · sims): the result does not depend on the order of simulations or rows.
pub fn merge_state_counts(
    sims: &[SimStateCount],
    robots: usize,
    p: &StateCountParams,
) -> StateCounts {
    if sims.is_empty() {
        return StateCounts::default();
    }
    let mut all: Vec<(u32, u64)> = Vec::new();
    for s in sims {
        match p.filter_stage {
            FilterStage::Merged => all.extend(s.counts.iter().map(|&(h, n)| (h, n as u64))),
            FilterStage::PerSim => {
                let thr = p.filter * s.robot_steps as f64;
                all.extend(
                    s.counts
                        .iter()
                        .filter(|&&(_, n)| n as f64 > thr)
                        .map(|&(h, n)| (h, n as u64)),
                );
            }
        }
    }
    all.sort_unstable_by_key(|&(h, _)| h);
    let mut merged: Vec<(u32, u64)> = Vec::with_capacity(all.len());
    for (h, n) in all {
        match merged.last_mut() {
            Some((lh, ln)) if *lh == h => *ln += n,
            _ => merged.push((h, n)),
        }
    }
    if p.filter_stage == FilterStage::Merged {
        let total: u64 = sims.iter().map(|s| s.robot_steps).sum();
        let thr = p.filter * total as f64;
        merged.retain(|&(_, n)| n as f64 > thr);
    }
    let denom = robots as f64 * sims.len() as f64;
    StateCounts {
        states: merged
            .into_iter()
            .map(|(h, n)| (h, n as f64 / denom))
            .collect(),
    }
}

/// The combined state count of one individual's simulations in `rows`.
pub fn state_count(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &StateCountParams,
) -> Result<StateCounts, InputError> {
    let sims = sim_state_counts(rows, canon, p.k)?;
    one_individual_sims(&sims.iter().map(|s| s.individual).collect::<Vec<_>>())?;
    Ok(merge_state_counts(&sims, canon.task.robots(), p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::testing::{blank, bytes_of, set, two_simulations};
    use crate::characterise::{AverageStateParams, Measure, jenkins_one_at_a_time};
    use crate::model::task::{EFFECTOR_NAMES, Task};
    use std::collections::BTreeMap;

    #[test]
    fn threshold_levels_equal_the_definition() {
        let mut rng = crate::rng::stream(4, crate::rng::Purpose::Reproduction, &[79]);
        let ranges = [
            (0.0, 1.0),
            (-1.0, 3.0),
            (0.5, 1.0),
            (0.0, 1000.0),
            (0.1, 0.3),
        ];
        for (lo, hi) in ranges {
            let s = Source {
                column: Column::Sensor(0),
                lo,
                span: hi - lo,
            };
            for km1 in 1..=MAX_THRESHOLDS as u32 {
                let t = thresholds(s, km1);
                let check = |v: f32| {
                    let want = level_of(v, s, km1 as f64);
                    let got = t[..km1 as usize].iter().filter(|&&tj| v >= tj).count() as u32;
                    assert_eq!(got, want, "v {v} range [{lo}, {hi}] K {}", km1 + 1);
                };
                for &tj in &t[..km1 as usize] {
                    check(tj);
                    check(f32::from_bits(tj.to_bits() - 1));
                    check(f32::from_bits(tj.to_bits() + 1));
                }
                for _ in 0..20_000 {
                    check(rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo)) as f32);
                }
                for v in [
                    0.0,
                    -0.0,
                    1.0,
                    0.5,
                    0.25,
                    0.75,
                    -1.0,
                    2.0,
                    f32::MAX,
                    -f32::MAX,
                ] {
                    check(v);
                }
            }
        }
        // Every f32 in [0, 1] at K = 3 on a [0, 1] field: 0.25 and 0.75 are the levels' edges.
        let s = Source {
            column: Column::Sensor(0),
            lo: 0.0,
            span: 1.0,
        };
        let t = thresholds(s, 2);
        assert_eq!(&t[..2], &[0.25, 0.75]);
    }

    #[test]
    fn threshold_and_direct_kernels_agree_on_a_simulation() {
        for task in Task::ALL {
            let b = two_simulations(task, 12, 50, 300);
            let mut ranges = BTreeMap::new();
            for n in task.sensor_names().iter().chain(&EFFECTOR_NAMES) {
                ranges.insert(n.to_string(), (0.0, 1.0));
            }
            let unit = Canonical::new(task, &ranges).unwrap();
            // Odd ranges, one sector of a triple different from its neighbours.
            ranges.insert("s_wall_1".into(), (-0.5, 1.5));
            ranges.insert("e_left".into(), (0.2, 0.9));
            let odd = Canonical::new(task, &ranges).unwrap();
            for c in [&unit, &odd] {
                for k in [2, 3, 4, 9, 10, 200, 255] {
                    assert_eq!(
                        sim_state_counts(&b, c, k).unwrap(),
                        sim_state_counts_direct(&b, c, k).unwrap(),
                        "{task} K {k}"
                    );
                }
            }
        }
    }

    #[test]
    fn params_validate() {
        let ok = StateCountParams::default();
        assert!(ok.validate().is_ok());
        for k in [0, 1, 256] {
            let e = StateCountParams { k, ..ok }.validate().unwrap_err();
            assert!(e.to_string().contains("k = "), "{e}");
        }
        for t in [-0.1, 1.0, f64::NAN] {
            let e = StateCountParams { filter: t, ..ok }.validate().unwrap_err();
            assert!(e.to_string().contains("filter"), "{e}");
        }
        assert!(
            StateCountParams {
                k: 255,
                filter: 0.0,
                ..ok
            }
            .validate()
            .is_ok()
        );
        assert!(AverageStateParams { windows: 0 }.validate().is_err());
        let m = Measure::StateCount(ok);
        let j = serde_json::to_string(&m).unwrap();
        assert_eq!(
            j,
            r#"{"measure":"state-count","params":{"k":3,"filter":0.01,"filter-stage":"merged"}}"#
        );
        assert_eq!(serde_json::from_str::<Measure>(&j).unwrap(), m);
        assert!(serde_json::from_str::<StateCountParams>(r#"{"k":3,"filter":0.1,"x":1}"#).is_err());
    }

    #[test]
    fn state_count_of_a_hand_built_trace() {
        let task = Task::Aggregation;
        let c = Canonical::for_task(task);
        // 2 sims of 4 steps. Sim 0: all robots in the zero state except robot 3 at step 1,
        // whose front wall reads 0.8 and whose halt is 0.75 (halted). Sim 1: robot 0 has near 0.25
        // (rounds to level 1 of K = 3: 0.25·2 = 0.5, half away from zero) at every step.
        let mut b = blank(task, 5, 2, 4);
        let r = 7 + 3; // sim 0, step 1, robot 3
        set(&mut b, task, r, "s_wall_1", 0.8);
        set(&mut b, task, r, "e_halt", 0.75);
        for t in 0..4 {
            set(&mut b, task, 28 + t * 7, "s_near", 0.25);
        }
        let zero = jenkins_one_at_a_time(&[0; 12]);
        let mut odd = [0u8; 12];
        odd[0] = 2; // front wall: 0.8·2 = 1.6 → 2
        odd[1] = 2; // left wall holds sector 1 too
        odd[9] = 1; // halted (0.75 > 0.5): the wheels as applied, speed 0 = 0.5 → 1
        odd[10] = 1;
        odd[11] = 2; // the effective stop: 1 → 2
        let odd = jenkins_one_at_a_time(&odd);
        assert_eq!(odd, jenkins_one_at_a_time(&bytes_of(&c, &b, r, 3)));
        let mut near = [0u8; 12];
        near[8] = 1;
        let near = jenkins_one_at_a_time(&near);

        let sims = sim_state_counts(&b, &c, 3).unwrap();
        assert_eq!(sims.len(), 2);
        let mut want0 = vec![(zero, 27), (odd, 1)];
        want0.sort();
        assert_eq!(sims[0].counts, want0);
        assert_eq!(sims[0].robot_steps, 28);
        let mut want1 = vec![(zero, 24), (near, 4)];
        want1.sort();
        assert_eq!(sims[1].counts, want1);

        // Merged, no filter: (27 + 24)/(7·2), 1/14, 4/14.
        let p = StateCountParams {
            k: 3,
            filter: 0.0,
            filter_stage: FilterStage::Merged,
        };
        let m = state_count(&b, &c, &p).unwrap();
        let mut want = vec![(zero, 51.0 / 14.0), (odd, 1.0 / 14.0), (near, 4.0 / 14.0)];
        want.sort_by_key(|s| s.0);
        assert_eq!(m.states, want);
        // Sum of counts = steps (each step adds N·1/N), averaged over sims.
        let total: f64 = m.states.iter().map(|s| s.1).sum();
        assert!((total - 4.0).abs() < 1e-12);

        // Merged filter T = 0.05: threshold 0.05·56 = 2.8 robot-steps drops `odd` (1).
        let m = state_count(&b, &c, &StateCountParams { filter: 0.05, ..p }).unwrap();
        let mut want = vec![(zero, 51.0 / 14.0), (near, 4.0 / 14.0)];
        want.sort_by_key(|s| s.0);
        assert_eq!(m.states, want);
        // Per-sim filter T = 0.15: threshold 4.2 per sim drops `odd` (1) and `near` (4).
        let ps = StateCountParams {
            filter: 0.15,
            filter_stage: FilterStage::PerSim,
            ..p
        };
        assert_eq!(
            state_count(&b, &c, &ps).unwrap().states,
            vec![(zero, 51.0 / 14.0)]
        );
        // Merged T = 0.07: threshold 3.92 keeps `near` (4 in total).
        let m = state_count(&b, &c, &StateCountParams { filter: 0.07, ..p }).unwrap();
        assert_eq!(m.states.len(), 2);

        // K = 2: 0.25 rounds to 0 (0.25·1), 0.8 → 1, the stop → 1, the halted wheels at
        // 0.5 → 1 (half away from zero).
        let m = state_count(&b, &c, &StateCountParams { k: 2, ..p }).unwrap();
        let mut odd2 = [0u8; 12];
        odd2[0] = 1;
        odd2[1] = 1;
        odd2[9] = 1;
        odd2[10] = 1;
        odd2[11] = 1;
        let mut want = vec![
            (jenkins_one_at_a_time(&[0; 12]), 55.0 / 14.0),
            (jenkins_one_at_a_time(&odd2), 1.0 / 14.0),
        ];
        want.sort_by_key(|s| s.0);
        assert_eq!(m.states, want);
    }

    #[test]
    fn dead_robots_share_one_state() {
        let task = Task::ResourceSharing;
        let c = Canonical::for_task(task);
        let mut b = blank(task, 0, 1, 3);
        // Robot 2 dies after step 0: sensors 0, energy 0, left = right = 0.5, halt = 1.
        // Robot 1 is dead at step 2 only (an arbitrary hand-built trace).
        for row in [5, 8, 7] {
            b.alive[row] = false;
            set(&mut b, task, row, "e_left", 0.5);
            set(&mut b, task, row, "e_right", 0.5);
            set(&mut b, task, row, "e_halt", 1.0);
            b.energy[row] = 0.0;
        }
        // A live robot with the same sensor values as a dead one is in a live state.
        set(&mut b, task, 0, "e_left", 0.5);
        set(&mut b, task, 0, "e_right", 0.5);
        set(&mut b, task, 0, "e_halt", 1.0);
        let sims = sim_state_counts(&b, &c, 3).unwrap();
        let dead = jenkins_one_at_a_time(&[0xFF; 17]);
        let zero = jenkins_one_at_a_time(&[0; 17]);
        let mut halted = [0u8; 17];
        halted[14] = 1;
        halted[15] = 1;
        halted[16] = 2;
        let halted = jenkins_one_at_a_time(&halted);
        let mut want = vec![(dead, 3), (zero, 5), (halted, 1)];
        want.sort();
        assert_eq!(sims[0].counts, want);
        let m = merge_state_counts(
            &sims,
            3,
            &StateCountParams {
                filter: 0.0,
                ..Default::default()
            },
        );
        assert!(m.states.contains(&(dead, 1.0)));
    }

    #[test]
    fn count_table_grows_and_sorts() {
        let mut t = CountTable::new();
        let mut want = BTreeMap::new();
        let mut rng = crate::rng::stream(5, crate::rng::Purpose::Reproduction, &[78]);
        for _ in 0..50_000 {
            let k = rng.below(3000) as u32 * 7919;
            t.add(k);
            *want.entry(k).or_insert(0u32) += 1;
        }
        let mut out = Vec::new();
        t.drain_sorted(&mut out);
        assert_eq!(out, want.into_iter().collect::<Vec<_>>());
        t.add(3);
        t.drain_sorted(&mut out);
        assert_eq!(out, vec![(3, 1)]);
    }

    #[test]
    fn count_table_keeps_first_rows_through_growth() {
        let mut t = CountTable::new();
        let mut want: BTreeMap<u32, (u32, u32)> = BTreeMap::new();
        let mut rng = crate::rng::stream(5, crate::rng::Purpose::Reproduction, &[79]);
        for row in 0..50_000u32 {
            let k = rng.below(3000) as u32 * 7919;
            t.add_first(k, row);
            let e = want.entry(k).or_insert((0, row));
            e.0 += 1;
        }
        let mut out = Vec::new();
        t.drain_sorted_first(&mut out);
        assert!(out.len() > 2000, "the table grew past its first size");
        let want: Vec<(u32, u32, u32)> = want.into_iter().map(|(k, (n, f))| (k, n, f)).collect();
        assert_eq!(out, want);
        // Reused after draining: first rows start again.
        t.add_first(3, 7);
        t.add_first(3, 8);
        t.drain_sorted_first(&mut out);
        assert_eq!(out, vec![(3, 2, 7)]);
    }

    #[test]
    fn in_memory_simulation_matches_row_by_row_definition() {
        let task = Task::ResourceSharing;
        let b = two_simulations(task, 11, 40, 120);
        let c = Canonical::for_task(task);
        for k in [2, 3, 5] {
            let mut want: BTreeMap<u32, u64> = BTreeMap::new();
            for r in 0..b.len() {
                let h = if b.alive[r] {
                    jenkins_one_at_a_time(&bytes_of(&c, &b, r, k))
                } else {
                    dead_state(17)
                };
                *want.entry(h).or_default() += 1;
            }
            let p = StateCountParams {
                k,
                filter: 0.0,
                filter_stage: FilterStage::Merged,
            };
            let got = state_count(&b, &c, &p).unwrap();
            let want: Vec<(u32, f64)> =
                want.into_iter().map(|(h, n)| (h, n as f64 / 6.0)).collect();
            assert_eq!(got.states, want, "k {k}");
        }
    }
}
