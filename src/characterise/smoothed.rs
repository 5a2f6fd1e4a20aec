//! The smoothed state count ([`smoothed_state_count`]): the combined state count with each
//! state's mass spread over the states within L1 distance < R of it (triangular kernel),
//! so that Bray-Curtis credits similar states, not only identical ones
//! ([`smooth_state_counts`]).

use serde::{Deserialize, Serialize};

use super::canonical::{Canonical, Element, applied, canonical_columns, col, level, norm, stop};
use super::input::{InputError, check_len, one_individual_sims, sim_spans};
use super::jenkins::{dead_state, jenkins_finish, jenkins_mix, jenkins_one_at_a_time};
use super::measure::{
    Characterisation, DistanceKind, MeasureDef, ParamError, ParamKeys, PartialKind, Shape,
    SimPartial,
};
use super::state_count::{
    CHUNK, CountTable, FilterStage, Hasher, MAX_THRESHOLDS, SimStateCount, StateCountParams,
    StateCounts, level_elements, merge_state_counts,
};
use super::{Measure, canonical::canonical_names};
use crate::model::task::Task;
use crate::trace::TraceBatch;

/// Radii R the smoothed state count accepts: 1..=[`MAX_RADIUS`].
pub const MAX_RADIUS: u32 = 3;

/// Parameters of the smoothed state count ([`smoothed_state_count`]): the combined state
/// count's K, T and filter stage, and the radius of the state similarity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct SmoothedStateCountParams {
    /// Discretisation levels K per value, in 2..=255 (default 3), as the state count's.
    pub k: u32,
    /// Filter threshold T in [0, 1) (default 0.01), as the state count's; applied before
    /// smoothing.
    pub filter: f64,
    /// Where the filter applies (default [`FilterStage::Merged`]).
    #[serde(default)]
    pub filter_stage: FilterStage,
    /// Radius R of the triangular kernel z(d) = max(0, 1 − d/R), d the L1 distance of two
    /// level vectors in levels; an integer in 1..=3 (default 2). R = 1 is the plain state
    /// count.
    pub radius: u32,
}

impl Default for SmoothedStateCountParams {
    fn default() -> Self {
        let d = StateCountParams::default();
        SmoothedStateCountParams {
            k: d.k,
            filter: d.filter,
            filter_stage: d.filter_stage,
            radius: 2,
        }
    }
}

impl SmoothedStateCountParams {
    /// The state count that is smoothed (K, T, filter stage).
    pub fn state_count(&self) -> StateCountParams {
        StateCountParams {
            k: self.k,
            filter: self.filter,
            filter_stage: self.filter_stage,
        }
    }

    /// Checks K ∈ 2..=255, T ∈ [0, 1) and R ∈ 1..=3.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.state_count().validate()?;
        if !(1..=MAX_RADIUS).contains(&self.radius) {
            return Err(ParamError::Range {
                name: "radius",
                value: self.radius.to_string(),
                expected: "an integer in 1..=3",
            });
        }
        Ok(())
    }
}

impl MeasureDef for SmoothedStateCountParams {
    fn name(&self) -> &'static str {
        "smoothed-state-count"
    }

    fn help(&self) -> &'static str {
        "State count smoothed by a state similarity within L1 distance < R (flags --k, \
         --filter, --filter-stage, --radius); Bray-Curtis over the smoothed maps"
    }

    fn keys(&self) -> &'static [&'static str] {
        &["k", "filter", "filter_stage", "radius"]
    }

    fn with_keys(&self, keys: &ParamKeys) -> Measure {
        Measure::SmoothedStateCount(SmoothedStateCountParams {
            k: keys.k.unwrap_or(self.k),
            filter: keys.filter.unwrap_or(self.filter),
            filter_stage: keys.filter_stage.unwrap_or(self.filter_stage),
            radius: keys.radius.unwrap_or(self.radius),
        })
    }

    fn params_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("params serialise")
    }

    fn validate(&self) -> Result<(), ParamError> {
        SmoothedStateCountParams::validate(self)
    }

    fn setting_name(&self) -> String {
        format!(
            "smoothed-state-count-k{}-filter{}-radius{}{}",
            self.k,
            self.filter,
            self.radius,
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
            pass: "state-levels",
            params: [self.k as u64, 0],
        }
    }

    fn sim_partials(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Vec<SimPartial>, InputError> {
        Ok(sim_state_levels(rows, canon, self.k)?
            .into_iter()
            .map(SimPartial::Levels)
            .collect())
    }

    fn merge_partials(&self, partials: &[SimPartial], task: Task) -> Characterisation {
        let sims: Vec<SimStateLevels> = partials
            .iter()
            .filter_map(|s| match s {
                SimPartial::Levels(s) => Some(s.clone()),
                _ => None,
            })
            .collect();
        let n = canonical_names(task).len();
        Characterisation::StateCounts(merge_state_levels(&sims, task.robots(), n, self))
    }

    fn characterise(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Characterisation, InputError> {
        Ok(Characterisation::StateCounts(smoothed_state_count(
            rows, canon, self,
        )?))
    }
}

/// One simulation's state count with the level vector of each of its states: what the
/// smoothed state count needs before merging.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimStateLevels {
    /// The state count, exactly [`sim_state_counts`](super::sim_state_counts)'s.
    pub count: SimStateCount,
    /// The discretised level vector of each state of `count.counts`, in that order, n
    /// bytes each (n bytes 0xFF for the dead state): the levels of the first row of the
    /// simulation that reached the state (on a hash collision, the first vector seen).
    pub levels: Vec<u8>,
}

/// The level bytes of one row by the definition (the direct kernel, which the threshold
/// kernel equals), or n bytes 0xFF for a dead robot.
fn row_levels(rows: &TraceBatch, canon: &Canonical, km1: f64, row: usize, out: &mut Vec<u8>) {
    if !rows.alive[row] {
        out.extend(std::iter::repeat_n(0xFF, canon.len()));
        return;
    }
    for e in &canon.elements {
        let l = match *e {
            Element::One(s) => level(norm(col(rows, s.column)[row], s) * km1),
            Element::Max3([s0, s1, s2]) => {
                let v = norm(col(rows, s0.column)[row], s0)
                    .max(norm(col(rows, s1.column)[row], s1))
                    .max(norm(col(rows, s2.column)[row], s2));
                level(v * km1)
            }
            Element::Stop(c) => level(stop(col(rows, c)[row]) * km1),
            Element::Wheel(s, h) => {
                level(norm(applied(col(rows, s.column)[row], col(rows, h)[row]), s) * km1)
            }
        };
        out.push(l as u8);
    }
}

/// Per-simulation state counts with level vectors ([`SimStateLevels`]) of every
/// simulation in `rows`, at K levels. The counts are [`sim_state_counts`](super::sim_state_counts)'s, by the same
/// kernels; the count table also records the first row of each new state, whose level
/// vector is then computed once.
pub fn sim_state_levels(
    rows: &TraceBatch,
    canon: &Canonical,
    k: u32,
) -> Result<Vec<SimStateLevels>, InputError> {
    let spans = sim_spans(rows, canon.task.robots())?;
    canon.check_columns(rows)?;
    check_len("alive", rows.alive.len(), rows.len())?;
    let km1 = k.clamp(2, 255) - 1;
    let hasher = if km1 as usize <= MAX_THRESHOLDS {
        Hasher::Levels(km1, level_elements(canon, km1))
    } else {
        Hasher::Direct(canon, km1 as f64)
    };
    let dead = dead_state(canon.len());
    let robots = canon.task.robots();
    let mut table = CountTable::new();
    let mut h = [0u32; CHUNK];
    let mut drained = Vec::new();
    let mut out = Vec::with_capacity(spans.len());
    for sp in spans {
        let end = sp.start + sp.steps as usize * robots;
        let mut a = sp.start;
        while a < end {
            let len = CHUNK.min(end - a);
            let hs = &mut h[..len];
            hasher.hash(rows, dead, a, hs);
            for (j, &v) in hs.iter().enumerate() {
                table.add_first(v, (a - sp.start + j) as u32);
            }
            a += len;
        }
        table.drain_sorted_first(&mut drained);
        let mut levels = Vec::with_capacity(drained.len() * canon.len());
        for &(state, _, first) in &drained {
            let at = levels.len();
            row_levels(
                rows,
                canon,
                km1 as f64,
                sp.start + first as usize,
                &mut levels,
            );
            debug_assert_eq!(jenkins_one_at_a_time(&levels[at..]), state);
        }
        out.push(SimStateLevels {
            count: SimStateCount {
                individual: sp.individual,
                sim: sp.sim,
                robot_steps: (end - sp.start) as u64,
                counts: drained.iter().map(|&(s, n, _)| (s, n)).collect(),
            },
            levels,
        });
    }
    Ok(out)
}

/// Enumerates every level vector u of [0, `km1`]^n within L1 distance ≤ `budget` of `v`,
/// in a fixed order (element by element, each element's change from −budget to +budget),
/// calling `f(hash of u, distance)`. `h` is the Jenkins state of `v[..i]`'s choices.
fn for_each_neighbour(
    v: &[u8],
    km1: i32,
    budget: u32,
    i: usize,
    h: u32,
    d: u32,
    f: &mut impl FnMut(u32, u32),
) {
    if i == v.len() {
        f(jenkins_finish(h), d);
        return;
    }
    let left = (budget - d) as i32;
    if left == 0 {
        // The rest of the vector is unchanged.
        let h = v[i..].iter().fold(h, |h, &b| jenkins_mix(h, b as u32));
        f(jenkins_finish(h), d);
        return;
    }
    let x = v[i] as i32;
    for delta in -left..=left {
        let y = x + delta;
        if (0..=km1).contains(&y) {
            let h = jenkins_mix(h, y as u32);
            for_each_neighbour(v, km1, budget, i + 1, h, d + delta.unsigned_abs(), f);
        }
    }
}

/// The smoothed map Za of a filtered state map a (DESIGN of the smoothed state count,
/// `docs/characterise.md`): Za[u] = Σ_s a_s · z(‖v_u − v_s‖₁) over every level vector u
/// of [0, K−1]^n within L1 distance < R of some state s of a, with the triangular kernel
/// z(d) = max(0, 1 − d/R), computed as (R − d)/R; u is keyed by the Jenkins hash of its
/// bytes, as the state count keys states. The dead state (n bytes 0xFF) is similar only
/// to itself. Neighbourhoods are enumerated exactly (levels stay in 0..K−1); every Za[u]
/// is summed in the order of the states s of `states` (sorted by hash), so the result is
/// byte-stable; a neighbour whose hash collides with another's merges its mass with it,
/// as in the state count. R = 1 returns `states` bit for bit (z(0) = 1).
///
/// `states` is sorted by state with positive counts; `levels` holds n bytes per state,
/// in the same order (`n` is the dimension: 12 or 17 for the tasks, anything ≥ 1 here).
///
/// # Panics
/// If `levels.len() != n · states.len()`, or `radius` is 0.
pub fn smooth_state_counts(
    states: &[(u32, f64)],
    levels: &[u8],
    n: usize,
    k: u32,
    radius: u32,
) -> StateCounts {
    assert_eq!(levels.len(), n * states.len(), "n level bytes per state");
    assert!(radius >= 1, "radius ≥ 1");
    let km1 = k.clamp(2, 255) as i32 - 1;
    let r = radius as f64;
    let weights: Vec<f64> = (0..radius).map(|d| (radius - d) as f64 / r).collect();
    let mut contrib: Vec<(u32, f64)> = Vec::new();
    for (&(s, a), v) in states.iter().zip(levels.chunks_exact(n.max(1))) {
        if v.iter().all(|&b| b == 0xFF) {
            contrib.push((s, a));
            continue;
        }
        for_each_neighbour(v, km1, radius - 1, 0, 0, 0, &mut |u, d| {
            contrib.push((u, a * weights[d as usize]));
        });
    }
    // Stable: the contributions to one u stay in the order of the states s.
    contrib.sort_by_key(|&(u, _)| u);
    let mut out: Vec<(u32, f64)> = Vec::with_capacity(contrib.len());
    for (u, c) in contrib {
        match out.last_mut() {
            Some((lu, lc)) if *lu == u => *lc += c,
            _ => out.push((u, c)),
        }
    }
    StateCounts { states: out }
}

/// Merges one individual's simulations into the smoothed state count: the state count's
/// merge and filter ([`merge_state_counts`] with K, T and the filter stage of `p`, the
/// same bits), then [`smooth_state_counts`] of the filtered map at radius R, each kept
/// state with the level vector of the first simulation (in the order given) holding it.
/// `n` is the canonical vector's length.
pub fn merge_state_levels(
    sims: &[SimStateLevels],
    robots: usize,
    n: usize,
    p: &SmoothedStateCountParams,
) -> StateCounts {
    let counts: Vec<SimStateCount> = sims.iter().map(|s| s.count.clone()).collect();
    let a = merge_state_counts(&counts, robots, &p.state_count());
    let mut levels = Vec::with_capacity(a.states.len() * n);
    for &(h, _) in &a.states {
        let v = sims
            .iter()
            .find_map(|s| {
                let i = s.count.counts.binary_search_by_key(&h, |c| c.0).ok()?;
                s.levels.get(i * n..(i + 1) * n)
            })
            .expect("every merged state comes from a simulation that holds its levels");
        levels.extend_from_slice(v);
    }
    smooth_state_counts(&a.states, &levels, n, p.k, p.radius)
}

/// The smoothed state count of one individual's simulations in `rows`: the combined
/// state count (same discretisation, hash, dead state, counts, merge and filter), then
/// each kept state's mass spread over the states within L1 distance < R of it with the
/// triangular kernel ([`smooth_state_counts`]). Its distance is Bray-Curtis over the
/// smoothed maps, which credits similar states, not only identical ones.
pub fn smoothed_state_count(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &SmoothedStateCountParams,
) -> Result<StateCounts, InputError> {
    let sims = sim_state_levels(rows, canon, p.k)?;
    one_individual_sims(&sims.iter().map(|s| s.count.individual).collect::<Vec<_>>())?;
    Ok(merge_state_levels(
        &sims,
        canon.task.robots(),
        canon.len(),
        p,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::testing::{blank, bytes_of, set, two_simulations};
    use crate::characterise::{
        Characterisation, DistanceKind, Measure, characterise, merge_partials, sim_partials,
        sim_state_counts, state_count,
    };
    use crate::model::task::Task;
    use std::collections::BTreeMap;

    /// A map of `(level vector, count)` as the smoothing function takes it: sorted by
    /// hash, with the level bytes in the same order.
    fn levelled(states: &[(&[u8], f64)]) -> (Vec<(u32, f64)>, Vec<u8>) {
        let mut v: Vec<(u32, &[u8], f64)> = states
            .iter()
            .map(|&(l, c)| (jenkins_one_at_a_time(l), l, c))
            .collect();
        v.sort_by_key(|x| x.0);
        (
            v.iter().map(|x| (x.0, x.2)).collect(),
            v.iter().flat_map(|x| x.1.iter().copied()).collect(),
        )
    }

    fn sorted_map(states: &[(&[u8], f64)]) -> Vec<(u32, f64)> {
        let mut v: Vec<(u32, f64)> = states
            .iter()
            .map(|&(l, c)| (jenkins_one_at_a_time(l), c))
            .collect();
        v.sort_by_key(|x| x.0);
        v
    }

    #[test]
    fn smoothing_two_tiny_maps_by_hand() {
        // n = 2 elements, K = 3 (levels 0, 1, 2), R = 2: z(0) = 1, z(1) = 1/2, z(≥2) = 0.
        const DEAD: &[u8] = &[0xFF, 0xFF];
        let (a, la) = levelled(&[(&[0, 1], 2.0), (&[1, 1], 1.0), (DEAD, 0.5)]);
        let (b, lb) = levelled(&[(&[2, 1], 1.0), (&[0, 1], 1.0)]);
        let za = smooth_state_counts(&a, &la, 2, 3, 2);
        let zb = smooth_state_counts(&b, &lb, 2, 3, 2);
        // a: [0,1] (on the boundary level 0: neighbours [1,1], [0,0], [0,2], no [-1,1])
        // with 2; [1,1] (neighbours [0,1], [2,1], [1,0], [1,2]) with 1; dead with 0.5,
        // similar only to itself.
        //   Za[0,1] = 2·1 + 1·½ = 2.5     Za[1,1] = 2·½ + 1·1 = 2
        //   Za[0,0] = Za[0,2] = 2·½ = 1   Za[2,1] = Za[1,0] = Za[1,2] = 1·½ = 0.5
        //   Za[dead] = 0.5                Σ Za = 8.5
        let want_a = sorted_map(&[
            (&[0, 1], 2.5),
            (&[1, 1], 2.0),
            (&[0, 0], 1.0),
            (&[0, 2], 1.0),
            (&[2, 1], 0.5),
            (&[1, 0], 0.5),
            (&[1, 2], 0.5),
            (DEAD, 0.5),
        ]);
        assert_eq!(za.states, want_a);
        // b: [2,1] (boundary level 2: neighbours [1,1], [2,0], [2,2]) with 1; [0,1] with 1.
        //   Zb[2,1] = 1   Zb[0,1] = 1   Zb[1,1] = ½ + ½ = 1
        //   Zb[2,0] = Zb[2,2] = Zb[0,0] = Zb[0,2] = 0.5       Σ Zb = 5
        let want_b = sorted_map(&[
            (&[2, 1], 1.0),
            (&[0, 1], 1.0),
            (&[1, 1], 1.0),
            (&[2, 0], 0.5),
            (&[2, 2], 0.5),
            (&[0, 0], 0.5),
            (&[0, 2], 0.5),
        ]);
        assert_eq!(zb.states, want_b);
        // (The distance of these two maps, by hand, is in `crate::distance`'s tests.)
        // R = 1 is the identity: the maps bit for bit.
        assert_eq!(smooth_state_counts(&a, &la, 2, 3, 1).states, a);
        assert_eq!(smooth_state_counts(&b, &lb, 2, 3, 1).states, b);
        // R = 3 on [0,1] alone: d = 1 weighs 2/3, d = 2 weighs 1/3: [0,1] 1; [1,1], [0,0],
        // [0,2] 2/3; [2,1], [1,0], [1,2] 1/3 (two steps); nothing else within distance 2.
        let (c, lc) = levelled(&[(&[0, 1], 1.0)]);
        let zc = smooth_state_counts(&c, &lc, 2, 3, 3);
        let (t1, t2) = (2.0 / 3.0, 1.0 / 3.0);
        assert_eq!(
            zc.states,
            sorted_map(&[
                (&[0, 1], 1.0),
                (&[1, 1], t1),
                (&[0, 0], t1),
                (&[0, 2], t1),
                (&[2, 1], t2),
                (&[1, 0], t2),
                (&[1, 2], t2),
            ])
        );
    }

    #[test]
    fn neighbourhoods_of_seventeen_elements_are_counted_exactly() {
        let count = |v: &[u8], r: u32| {
            let (m, l) = levelled(&[(v, 1.0)]);
            smooth_state_counts(&m, &l, 17, 3, r)
        };
        // The middle of [0, 2]^17: 2n = 34 neighbours at distance 1; at distance 2,
        // C(17, 2)·4 = 544 (±1 on two elements; ±2 leaves the range).
        let mid = [1u8; 17];
        let z2 = count(&mid, 2);
        assert_eq!(z2.states.len(), 35);
        assert_eq!(z2.states.iter().map(|s| s.1).sum::<f64>(), 1.0 + 34.0 * 0.5);
        assert_eq!(count(&mid, 3).states.len(), 1 + 34 + 544);
        // A corner: one neighbour per element at distance 1.
        assert_eq!(count(&[0u8; 17], 2).states.len(), 18);
        // The dead state has no neighbour.
        assert_eq!(count(&[0xFF; 17], 3).states, vec![(dead_state(17), 1.0)]);
    }

    #[test]
    fn smoothed_state_count_of_a_trace_smooths_the_state_count() {
        let task = Task::ResourceSharing;
        let c = Canonical::for_task(task);
        // 2 sims of 3 steps; robot 2 dead after step 0 of sim 0; robot 0 of sim 1 with its
        // front wall at 0.8 at every step; one robot-step with energy 0.5.
        let mut b = blank(task, 4, 2, 3);
        let n = task.robots();
        for row in [n + 2, 2 * n + 2] {
            b.alive[row] = false;
            set(&mut b, task, row, "e_halt", 1.0);
        }
        for t in 0..3 {
            set(&mut b, task, 3 * n + t * n, "s_wall_0", 0.8);
        }
        set(&mut b, task, 1, "s_energy", 0.5);
        for filter_stage in [FilterStage::Merged, FilterStage::PerSim] {
            let p = SmoothedStateCountParams {
                k: 3,
                filter: 0.0,
                filter_stage,
                radius: 2,
            };
            let plain = state_count(&b, &c, &p.state_count()).unwrap();
            assert_eq!(plain.states.len(), 4);
            // The level vector of every state, from the definition (row by row).
            let mut levels_of: BTreeMap<u32, Vec<u8>> = BTreeMap::new();
            for r in 0..b.len() {
                let (h, l) = if b.alive[r] {
                    let l = bytes_of(&c, &b, r, 3);
                    (jenkins_one_at_a_time(&l), l)
                } else {
                    (dead_state(17), vec![0xFF; 17])
                };
                levels_of.entry(h).or_insert(l);
            }
            let levels: Vec<u8> = plain
                .states
                .iter()
                .flat_map(|s| levels_of[&s.0].clone())
                .collect();
            let want = smooth_state_counts(&plain.states, &levels, 17, 3, 2);
            let got = smoothed_state_count(&b, &c, &p).unwrap();
            assert_eq!(got, want);
            // Zero [0; 17] and its 17 neighbours; the wall state (wall_front at 2) adds
            // itself and 16 (its neighbour [1, 0, …] is zero's); the energy state (level
            // 1) adds [0, …, 2, …] and 16; and the dead state: 18 + 17 + 17 + 1.
            assert_eq!(got.states.len(), 53);
            assert_eq!(
                smoothed_state_count(&b, &c, &SmoothedStateCountParams { radius: 1, ..p }).unwrap(),
                plain
            );
            let ch = characterise(&b, &c, &Measure::SmoothedStateCount(p)).unwrap();
            assert_eq!(ch, Characterisation::StateCounts(got));
        }
    }

    #[test]
    fn state_levels_count_as_the_state_count_and_hash_to_their_states() {
        for task in Task::ALL {
            let b = two_simulations(task, 12, 50, 300);
            let c = Canonical::for_task(task);
            for k in [2, 3, 10] {
                let plain = sim_state_counts(&b, &c, k).unwrap();
                let levelled = sim_state_levels(&b, &c, k).unwrap();
                for (p, l) in plain.iter().zip(&levelled) {
                    assert_eq!(p, &l.count, "{task} K {k}");
                    assert_eq!(l.levels.len(), l.count.counts.len() * c.len());
                    for (&(h, _), v) in l.count.counts.iter().zip(l.levels.chunks(c.len())) {
                        assert_eq!(jenkins_one_at_a_time(v), h, "{task} K {k}");
                    }
                }
                for radius in 1..=3 {
                    let m = Measure::SmoothedStateCount(SmoothedStateCountParams {
                        k,
                        radius,
                        ..SmoothedStateCountParams::default()
                    });
                    let parts = sim_partials(&b, &c, &m).unwrap();
                    assert_eq!(
                        merge_partials(&parts, task, &m),
                        characterise(&b, &c, &m).unwrap()
                    );
                }
            }
        }
    }

    #[test]
    fn smoothed_params_validate() {
        let ok = SmoothedStateCountParams::default();
        assert_eq!(ok.radius, 2);
        assert_eq!(ok.state_count(), StateCountParams::default());
        assert!(ok.validate().is_ok());
        for radius in [0, 4] {
            let e = SmoothedStateCountParams { radius, ..ok }
                .validate()
                .unwrap_err();
            assert!(e.to_string().contains("radius"), "{e}");
        }
        let m = Measure::SmoothedStateCount(ok);
        assert_eq!(m.name(), "smoothed-state-count");
        assert_eq!(m.distance(), DistanceKind::BrayCurtis);
        assert_eq!(m.params_json()["radius"], 2);
        let j = serde_json::to_value(m).unwrap();
        assert_eq!(j["measure"], "smoothed-state-count");
        assert_eq!(serde_json::from_value::<Measure>(j).unwrap(), m);
    }
}
