//! The Hamming measure (Doncieux and Mouret's generic behaviour distance): every sensor
//! and effector value of every sampled robot-step binarised at a threshold, the bits of a
//! whole evaluation concatenated, two individuals compared by the fraction of bits that
//! differ ([`crate::distance::hamming`]).
//!
//! The bits of one robot-step are one per sensor and effector column of the trace, in
//! trace schema order (the raw 8-sector arrays, not the canonical compressed vector):
//! aggregation `s_wall_0..7, s_robot_0..7, s_near, e_left, e_right, e_halt` (20 bits);
//! resource sharing puts `alive` first, then its 26 sensors and 3 effectors (30 bits). A
//! column's bit is 1 iff v' > threshold, v' = (v − min)/(max − min) in f64 from the stored
//! f32, with the field's `min`/`max` metadata (the ranges [`Canonical`] receives; clamping
//! v' to [0, 1] would not change a bit, as threshold ∈ [0, 1)). A dead robot's sensor and
//! effector bits are all 0 (only its `alive` bit says it is dead).
//!
//! Steps 0, stride, 2·stride, … of each simulation are sampled. The sequence is ordered
//! by (simulation, sampled step, robot, bit); a simulation's partial is its own bits and
//! the merge concatenates them in simulation order.

use serde::{Deserialize, Serialize};

use super::Measure;
use super::canonical::Canonical;
use super::input::{InputError, check_len, one_individual_sims, sim_spans};
use super::measure::{
    Characterisation, DistanceKind, MeasureDef, ParamError, ParamKeys, PartialKind, Shape,
    SimPartial,
};
use crate::model::task::{EFFECTOR_NAMES, Task};
use crate::trace::TraceBatch;

/// Parameters of the Hamming measure over binarised sensor-effector sequences (Doncieux
/// and Mouret's generic measure).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct HammingParams {
    /// Binarisation threshold on the normalised value, in [0, 1) (default 0.5): a sensor
    /// or effector value v gives bit 1 iff (v − min)/(max − min) > threshold.
    pub threshold: f64,
    /// Sampling stride in control steps, ≥ 1 (default 10, one sample per simulated
    /// second): steps 0, stride, 2·stride, … of each simulation are kept; 1 keeps every
    /// step. The characterisation's size and the distance's cost scale as 1/stride.
    pub stride: u32,
}

impl Default for HammingParams {
    fn default() -> Self {
        HammingParams {
            threshold: 0.5,
            stride: 10,
        }
    }
}

impl HammingParams {
    /// Checks threshold ∈ [0, 1) and stride ≥ 1.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(0.0..1.0).contains(&self.threshold) {
            return Err(ParamError::Range {
                name: "threshold",
                value: self.threshold.to_string(),
                expected: "a fraction in [0, 1)",
            });
        }
        if self.stride == 0 {
            return Err(ParamError::Range {
                name: "stride",
                value: "0".into(),
                expected: "an integer ≥ 1 (control steps between samples)",
            });
        }
        Ok(())
    }
}

impl MeasureDef for HammingParams {
    fn name(&self) -> &'static str {
        "hamming"
    }

    fn help(&self) -> &'static str {
        "Binarised sensor-effector sequence (flags --threshold, --stride); Hamming distance"
    }

    fn keys(&self) -> &'static [&'static str] {
        &["threshold", "stride"]
    }

    fn with_keys(&self, keys: &ParamKeys) -> Measure {
        Measure::Hamming(HammingParams {
            threshold: keys.threshold.unwrap_or(self.threshold),
            stride: keys.stride.unwrap_or(self.stride),
        })
    }

    fn params_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("params serialise")
    }

    fn validate(&self) -> Result<(), ParamError> {
        HammingParams::validate(self)
    }

    fn setting_name(&self) -> String {
        format!("hamming-threshold{}-stride{}", self.threshold, self.stride)
    }

    fn distance(&self) -> DistanceKind {
        DistanceKind::Hamming
    }

    fn shape(&self) -> Shape {
        Shape::Bits
    }

    fn element_names(&self, task: Task) -> &'static [&'static str] {
        hamming_bit_names(task)
    }

    fn columns(&self, task: Task) -> Vec<&'static str> {
        let mut cols = Vec::new();
        if task.has_energy() {
            cols.push("alive");
        }
        cols.extend(task.sensor_names());
        cols.extend(EFFECTOR_NAMES);
        cols
    }

    fn partial_kind(&self) -> PartialKind {
        PartialKind {
            pass: "hamming",
            params: [self.threshold.to_bits(), self.stride as u64],
        }
    }

    fn sim_partials(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Vec<SimPartial>, InputError> {
        Ok(sim_bits(rows, canon, self)?
            .into_iter()
            .map(SimPartial::Bits)
            .collect())
    }

    fn merge_partials(&self, partials: &[SimPartial], _task: Task) -> Characterisation {
        let sims: Vec<&SimBits> = partials
            .iter()
            .filter_map(|s| match s {
                SimPartial::Bits(b) => Some(b),
                _ => None,
            })
            .collect();
        Characterisation::Bits(merge_bits(&sims))
    }

    fn characterise(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Characterisation, InputError> {
        Ok(Characterisation::Bits(hamming_bits(rows, canon, self)?))
    }
}

/// A packed bit sequence: bit i is bit `i % 64` of `words[i / 64]`; bits past `len` are 0.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BitSeq {
    /// Number of bits.
    pub len: u64,
    /// The bits, 64 to a word, least significant bit first; `⌈len / 64⌉` words.
    pub words: Vec<u64>,
}

impl BitSeq {
    /// `len` zero bits.
    pub fn zeros(len: u64) -> Self {
        BitSeq {
            len,
            words: vec![0; len.div_ceil(64) as usize],
        }
    }

    /// The sequence of `bits`, in order.
    pub fn from_bits(bits: &[bool]) -> Self {
        let mut s = BitSeq::zeros(bits.len() as u64);
        for (i, &b) in bits.iter().enumerate() {
            if b {
                s.set(i as u64);
            }
        }
        s
    }

    /// Sets bit `i` (< len) to 1.
    #[inline(always)]
    pub fn set(&mut self, i: u64) {
        debug_assert!(i < self.len);
        self.words[(i / 64) as usize] |= 1u64 << (i % 64);
    }

    /// Bit `i` (< len).
    #[inline(always)]
    pub fn get(&self, i: u64) -> bool {
        (self.words[(i / 64) as usize] >> (i % 64)) & 1 == 1
    }

    /// Number of 1 bits.
    pub fn count_ones(&self) -> u64 {
        self.words.iter().map(|w| w.count_ones() as u64).sum()
    }

    /// Appends `other`'s bits after this sequence's.
    pub fn append(&mut self, other: &BitSeq) {
        let shift = (self.len % 64) as u32;
        if shift == 0 {
            self.words.extend_from_slice(&other.words);
        } else {
            for &w in &other.words {
                *self.words.last_mut().expect("a partial word") |= w << shift;
                self.words.push(w >> (64 - shift));
            }
        }
        self.len += other.len;
        self.words.truncate(self.len.div_ceil(64) as usize);
    }

    /// The packed bytes, `⌈len / 8⌉` of them: bit i is bit `i % 8` (least significant
    /// first) of byte `i / 8`, the order of `numpy.unpackbits(..., bitorder="little")`.
    pub fn to_bytes(&self) -> Vec<u8> {
        let n = self.len.div_ceil(8) as usize;
        let mut out = Vec::with_capacity(self.words.len() * 8);
        for w in &self.words {
            out.extend_from_slice(&w.to_le_bytes());
        }
        out.truncate(n);
        out
    }

    /// The sequence of `len` bits packed in `bytes` as [`BitSeq::to_bytes`] writes them;
    /// an error says what is wrong (byte count, or a 1 bit past `len`).
    pub fn from_bytes(bytes: &[u8], len: u64) -> Result<Self, String> {
        let want = len.div_ceil(8);
        if bytes.len() as u64 != want {
            return Err(format!(
                "{} bytes, expected {want} for {len} bits",
                bytes.len()
            ));
        }
        let mut s = BitSeq::zeros(len);
        for (w, chunk) in s.words.iter_mut().zip(bytes.chunks(8)) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            *w = u64::from_le_bytes(b);
        }
        if !len.is_multiple_of(64)
            && let Some(&last) = s.words.last()
            && last >> (len % 64) != 0
        {
            return Err(format!("a 1 bit past the sequence's {len} bits"));
        }
        Ok(s)
    }
}

/// Bytes as lower-case hex, two digits a byte, high nibble first: how `state.json` stores
/// an archive's (compressed) packed bit sequences.
pub fn hex_encode(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(bytes.len() * 2);
    for &b in bytes {
        s.push(DIGITS[(b >> 4) as usize] as char);
        s.push(DIGITS[(b & 15) as usize] as char);
    }
    s
}

/// The bytes of [`hex_encode`]'s text; an odd digit count or a character that is not a
/// lower-case hex digit is an error saying so.
pub fn hex_decode(hex: &str) -> Result<Vec<u8>, String> {
    if !hex.len().is_multiple_of(2) {
        return Err(format!("{} hex digits, not an even number", hex.len()));
    }
    let digit = |c: u8| -> Result<u8, String> {
        match c {
            b'0'..=b'9' => Ok(c - b'0'),
            b'a'..=b'f' => Ok(c - b'a' + 10),
            _ => Err(format!("`{}` is not a lower-case hex digit", c as char)),
        }
    };
    hex.as_bytes()
        .chunks_exact(2)
        .map(|p| Ok((digit(p[0])? << 4) | digit(p[1])?))
        .collect()
}

/// Number of bits of one robot-step of `task`: its `alive` bit, sensors and effectors.
const fn bits_per_step(task: Task) -> usize {
    task.has_energy() as usize + task.n_inputs() + EFFECTOR_NAMES.len()
}

/// The bit names of one robot-step of `task`, derived at compile time from the task's
/// sensor names and [`EFFECTOR_NAMES`], so that they cannot drift from the trace schema.
const fn derive_bit_names<const N: usize>(task: Task) -> [&'static str; N] {
    assert!(
        N == bits_per_step(task),
        "bit-name table of the wrong length"
    );
    let mut out = [""; N];
    let mut i = 0;
    if task.has_energy() {
        out[0] = "alive";
        i = 1;
    }
    let sensors = task.sensor_names();
    let mut j = 0;
    while j < sensors.len() {
        out[i] = sensors[j];
        i += 1;
        j += 1;
    }
    let mut k = 0;
    while k < EFFECTOR_NAMES.len() {
        out[i] = EFFECTOR_NAMES[k];
        i += 1;
        k += 1;
    }
    out
}

const AGGREGATION_BITS: [&str; bits_per_step(Task::Aggregation)] =
    derive_bit_names(Task::Aggregation);
const RESOURCE_SHARING_BITS: [&str; bits_per_step(Task::ResourceSharing)] =
    derive_bit_names(Task::ResourceSharing);

/// Names of the bits of one robot-step of `task`, in order: `alive` first for a task
/// with energy, then every sensor and effector column in trace schema order.
pub fn hamming_bit_names(task: Task) -> &'static [&'static str] {
    match task {
        Task::Aggregation => &AGGREGATION_BITS,
        Task::ResourceSharing => &RESOURCE_SHARING_BITS,
    }
}

/// One simulation's bits before merging.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimBits {
    /// The individual.
    pub individual: u32,
    /// The simulation.
    pub sim: u32,
    /// Its bits, ordered by (sampled step, robot, bit).
    pub bits: BitSeq,
}

/// Per-simulation bit sequences of every simulation in `rows` (any individuals, ordered).
/// Reads the id columns, the sensors and effectors, and `alive` for a task with energy.
pub fn sim_bits(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &HammingParams,
) -> Result<Vec<SimBits>, InputError> {
    let task = canon.task;
    let robots = task.robots();
    let spans = sim_spans(rows, robots)?;
    canon.check_columns(rows)?;
    let energy = task.has_energy();
    if energy {
        check_len("alive", rows.alive.len(), rows.len())?;
    }
    let stride = p.stride.max(1) as usize;
    let thr = p.threshold;
    let per_step = hamming_bit_names(task).len();
    let columns: Vec<(&[f32], f64, f64)> = rows
        .sensors
        .iter()
        .chain(&rows.effectors)
        .zip(&canon.raw)
        .map(|(c, s)| (c.as_slice(), s.lo, s.span))
        .collect();
    debug_assert_eq!(columns.len() + energy as usize, per_step);
    let mut out = Vec::with_capacity(spans.len());
    for sp in spans {
        let samples = (sp.steps as usize).div_ceil(stride);
        let mut bits = BitSeq::zeros((samples * robots * per_step) as u64);
        let mut at = 0u64;
        for t in (0..sp.steps as usize).step_by(stride) {
            for r in 0..robots {
                let row = sp.start + t * robots + r;
                if energy {
                    let alive = rows.alive[row];
                    if !alive {
                        // `alive` 0 and every sensor and effector bit 0.
                        at += per_step as u64;
                        continue;
                    }
                    bits.set(at);
                    at += 1;
                }
                for &(c, lo, span) in &columns {
                    if (c[row] as f64 - lo) / span > thr {
                        bits.set(at);
                    }
                    at += 1;
                }
            }
        }
        debug_assert_eq!(at, bits.len);
        out.push(SimBits {
            individual: sp.individual,
            sim: sp.sim,
            bits,
        });
    }
    Ok(out)
}

/// One individual's sequence: its simulations' bits concatenated in the order given
/// (simulation order).
pub fn merge_bits(sims: &[&SimBits]) -> BitSeq {
    let mut out = BitSeq::zeros(0);
    for s in sims {
        out.append(&s.bits);
    }
    out
}

/// The Hamming bit sequence of one individual's simulations in `rows`.
pub fn hamming_bits(
    rows: &TraceBatch,
    canon: &Canonical,
    p: &HammingParams,
) -> Result<BitSeq, InputError> {
    let sims = sim_bits(rows, canon, p)?;
    one_individual_sims(&sims.iter().map(|s| s.individual).collect::<Vec<_>>())?;
    Ok(merge_bits(&sims.iter().collect::<Vec<_>>()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::task::EFFECTOR_NAMES;

    #[test]
    fn bit_names_are_the_trace_columns_in_schema_order() {
        for task in Task::ALL {
            let schema = crate::trace::schema(task);
            let mut want: Vec<&str> = Vec::new();
            if task.has_energy() {
                want.push("alive");
            }
            for f in schema.fields() {
                if matches!(
                    f.metadata().get("role").map(String::as_str),
                    Some("sensor" | "effector")
                ) {
                    want.push(f.name());
                }
            }
            assert_eq!(hamming_bit_names(task), &want[..], "{task}");
            assert_eq!(
                want.len(),
                task.n_inputs() + EFFECTOR_NAMES.len() + task.has_energy() as usize
            );
        }
        assert_eq!(hamming_bit_names(Task::Aggregation).len(), 20);
        assert_eq!(hamming_bit_names(Task::ResourceSharing).len(), 30);
    }

    /// One simulation of resource sharing (3 robots) of `steps` steps for individual
    /// `ind`: every value 0, every robot alive.
    fn blank(ind: u32, sim: u32, steps: u32) -> TraceBatch {
        let task = Task::ResourceSharing;
        let mut b = TraceBatch::with_capacity(task, 0);
        for t in 0..steps {
            for r in 0..task.robots() as u32 {
                b.individual.push(ind);
                b.sim.push(sim);
                b.step.push(t);
                b.robot.push(r);
                b.x.push(0.5);
                b.y.push(0.5);
                b.heading.push(0.0);
                b.energy.push(1000.0);
                b.alive.push(true);
                b.sensors.iter_mut().for_each(|c| c.push(0.0));
                b.effectors.iter_mut().for_each(|c| c.push(0.0));
            }
        }
        b
    }

    /// Sets column `name` of the row of (step, robot) of a one-simulation batch.
    fn set(b: &mut TraceBatch, step: usize, robot: usize, name: &str, v: f32) {
        let row = step * 3 + robot;
        let task = Task::ResourceSharing;
        match task.sensor_names().iter().position(|&n| n == name) {
            Some(i) => b.sensors[i][row] = v,
            None => {
                let i = EFFECTOR_NAMES.iter().position(|&n| n == name).unwrap();
                b.effectors[i][row] = v;
            }
        }
    }

    /// Bits from a string of `0`/`1` (spaces ignored).
    fn bits(text: &str) -> Vec<bool> {
        text.chars()
            .filter(|c| !c.is_whitespace())
            .map(|c| c == '1')
            .collect()
    }

    #[test]
    fn hand_built_sequences_and_their_distance() {
        let task = Task::ResourceSharing;
        // Every range [0, 1] but s_energy's, [0, 2].
        let mut ranges = std::collections::BTreeMap::new();
        for n in task.sensor_names().iter().chain(&EFFECTOR_NAMES) {
            ranges.insert(n.to_string(), (0.0, 1.0));
        }
        ranges.insert("s_energy".into(), (0.0, 2.0));
        let canon = Canonical::new(task, &ranges).unwrap();
        let p = HammingParams {
            threshold: 0.5,
            stride: 2,
        };
        // Individual A, 3 steps, stride 2: steps 0 and 2 are sampled.
        let mut a = blank(0, 0, 3);
        set(&mut a, 0, 0, "s_wall_0", 0.9); // 0.9 > 0.5: 1
        set(&mut a, 0, 0, "s_wall_3", 0.5); // exactly at the threshold: 0
        set(&mut a, 0, 0, "s_energy", 1.2); // 1.2 / 2 = 0.6: 1
        set(&mut a, 0, 0, "e_left", 0.51); // 1
        set(&mut a, 0, 1, "s_station_7", 0.7); // 1
        set(&mut a, 0, 1, "e_halt", 0.49); // 0
        set(&mut a, 0, 2, "s_wall_0", 0.9); // robot 2 is dead: 0
        a.alive[2] = false;
        set(&mut a, 1, 0, "s_robot_0", 1.0); // step 1 is not sampled
        set(&mut a, 2, 0, "s_on_station", 1.0); // 1
        set(&mut a, 2, 1, "e_right", 0.8); // 1
        a.alive[8] = false; // robot 2 still dead at step 2
        // Bits of a robot-step: alive | s_wall_0..7 | s_robot_0..7 | s_station_0..7 |
        // s_on_station s_energy e_left e_right e_halt.
        let want_a = bits(
            "1 10000000 00000000 00000000 01100 \
             1 00000000 00000000 00000001 00000 \
             0 00000000 00000000 00000000 00000 \
             1 00000000 00000000 00000000 10000 \
             1 00000000 00000000 00000000 00010 \
             0 00000000 00000000 00000000 00000",
        );
        assert_eq!(want_a.len(), 2 * 3 * 30);
        let got_a = hamming_bits(&a, &canon, &p).unwrap();
        assert_eq!(got_a, BitSeq::from_bits(&want_a));
        // Individual B: robot 2 alive at step 0, s_wall_3 just above the threshold, e_right
        // at step 2 exactly at it, and every value of step 1 changed (not sampled).
        let mut b = a.clone();
        b.individual.fill(1);
        b.alive[2] = true;
        set(&mut b, 0, 0, "s_wall_3", 0.500_000_1);
        set(&mut b, 2, 1, "e_right", 0.5);
        for r in 0..3 {
            for n in task.sensor_names().iter().chain(&EFFECTOR_NAMES) {
                set(&mut b, 1, r, n, 1.0);
            }
        }
        let want_b = bits(
            "1 10010000 00000000 00000000 01100 \
             1 00000000 00000000 00000001 00000 \
             1 10000000 00000000 00000000 00000 \
             1 00000000 00000000 00000000 10000 \
             1 00000000 00000000 00000000 00000 \
             0 00000000 00000000 00000000 00000",
        );
        let got_b = hamming_bits(&b, &canon, &p).unwrap();
        assert_eq!(got_b, BitSeq::from_bits(&want_b));
        // They differ in 4 of 180 bits: s_wall_3 of (step 0, robot 0); alive and s_wall_0
        // of (step 0, robot 2); e_right of (step 2, robot 1). Distance 4 / 180 = 1 / 45
        // (`crate::distance` tests the distance of these two sequences; this stage may not
        // import it).
        let differ: Vec<u64> = (0..got_a.len)
            .filter(|&i| got_a.get(i) != got_b.get(i))
            .collect();
        assert_eq!(differ, vec![4, 60, 61, 4 * 30 + 28]);
        // Stride 1 keeps all 3 steps: 270 bits; step 1's are B's only difference there.
        let p1 = HammingParams { stride: 1, ..p };
        assert_eq!(hamming_bits(&a, &canon, &p1).unwrap().len, 270);
        // The generic entry point agrees.
        assert_eq!(
            crate::characterise::characterise(
                &a,
                &canon,
                &crate::characterise::Measure::Hamming(p)
            )
            .unwrap(),
            crate::characterise::Characterisation::Bits(got_a.clone())
        );
        // Two simulations: their bits concatenated in simulation order.
        let mut two = a.clone();
        let second = blank(0, 1, 3);
        two.individual.extend(&second.individual);
        two.sim.extend(&second.sim);
        two.step.extend(&second.step);
        two.robot.extend(&second.robot);
        two.alive.extend(&second.alive);
        for (d, c) in two.sensors.iter_mut().zip(&second.sensors) {
            d.extend(c);
        }
        for (d, c) in two.effectors.iter_mut().zip(&second.effectors) {
            d.extend(c);
        }
        let sims = sim_bits(&two, &canon, &p).unwrap();
        assert_eq!(sims.len(), 2);
        let mut want = want_a.clone();
        want.extend(bits(&"1 00000000 00000000 00000000 00000 ".repeat(6)));
        assert_eq!(
            hamming_bits(&two, &canon, &p).unwrap(),
            BitSeq::from_bits(&want)
        );
    }

    #[test]
    fn bit_sequences_append_pack_and_round_trip() {
        let pattern = |n: usize, seed: usize| -> Vec<bool> {
            (0..n).map(|i| (i * 7 + seed).is_multiple_of(3)).collect()
        };
        for (a, b) in [(0, 5), (5, 0), (63, 2), (64, 64), (70, 130), (1, 127)] {
            let (x, y) = (pattern(a, 1), pattern(b, 2));
            let mut s = BitSeq::from_bits(&x);
            s.append(&BitSeq::from_bits(&y));
            let all: Vec<bool> = x.iter().chain(&y).copied().collect();
            assert_eq!(s, BitSeq::from_bits(&all), "{a} + {b}");
            for (i, &bit) in all.iter().enumerate() {
                assert_eq!(s.get(i as u64), bit);
            }
            let bytes = s.to_bytes();
            assert_eq!(bytes.len(), all.len().div_ceil(8));
            assert_eq!(BitSeq::from_bytes(&bytes, s.len).unwrap(), s);
            assert_eq!(hex_decode(&hex_encode(&bytes)).unwrap(), bytes);
        }
        // Bit i is bit i % 8 of byte i / 8.
        let s = BitSeq::from_bits(&[true, false, false, false, false, false, false, false, true]);
        assert_eq!(s.to_bytes(), vec![0x01, 0x01]);
        assert_eq!(hex_encode(&s.to_bytes()), "0101");
        assert!(BitSeq::from_bytes(&[0x01], 9).is_err(), "too few bytes");
        assert!(
            BitSeq::from_bytes(&[0x01, 0x02], 9).is_err(),
            "a bit past len"
        );
        assert_eq!(hex_decode("00ff7a").unwrap(), vec![0x00, 0xff, 0x7a]);
        assert!(hex_decode("0G").is_err());
        assert!(hex_decode("0A").is_err(), "upper case is refused");
        assert!(hex_decode("010").is_err());
    }
}
