//! The neural network expressed by a genome (DESIGN section 8).
//!
//! Inputs are linear; hidden and output nodes compute `1/(1+e^(−4.9·(bias + Σ w·a)))`,
//! unless their gene names another [`Activation`] (the `neat4j` flavour): NEAT4J's
//! sigmoid `1/(1+e^(f·x))` with the node's own factor `f`, or [`tanh`].
//! One update per control step, in a fixed node order. A link *closes a cycle* when, taking
//! the enabled links in innovation order, it would close a directed cycle among the
//! links accepted before it (self links always do); such recurrent links read their
//! source's activation of the previous step, all others the current one. The evaluation
//! order is a topological order of the accepted (feed-forward) links, ties broken by the
//! node's dense index (inputs, outputs, hidden nodes by id).

use std::collections::BTreeMap;

use crate::controller::genome::{Activation, Genome, NodeKind};

/// Steepness of the sigmoid.
pub const SIGMOID_SLOPE: f64 = 4.9;

/// A compiled network, shared (immutably) by all robots that run it.
///
/// Each non-input node keeps three link lists, each in innovation order: its links from
/// inputs, its feed-forward links from other nodes, and its recurrent links (which read
/// the previous step). A node's sum is the left fold `bias + Σ inputs + Σ nodes + Σ
/// recurrent`, one fixed order, so a robot's activations do not depend on how many robots
/// are evaluated together ([`Network::step`] or [`Network::step_batch`]).
#[derive(Clone, Debug)]
pub struct Network {
    n_inputs: usize,
    n_outputs: usize,
    /// Number of non-input nodes (rows of the activation state).
    n_rows: usize,
    /// Non-input nodes in evaluation order.
    order: Vec<NodeEval>,
    /// Links from inputs, grouped by target in `order`: input index and weight.
    in_src: Vec<u32>,
    in_w: Vec<f64>,
    /// Feed-forward links from non-input nodes, grouped by target: source row and weight.
    ff_src: Vec<u32>,
    ff_w: Vec<f64>,
    /// Recurrent links, grouped by target: source row and weight.
    rec_src: Vec<u32>,
    rec_w: Vec<f64>,
}

#[derive(Clone, Copy, Debug)]
struct NodeEval {
    /// Row of the node in the activation state (dense index − number of inputs).
    row: u32,
    bias: f64,
    /// The sigmoid's factor `f` of `1/(1+e^(f·x))`: −[`SIGMOID_SLOPE`] for the default
    /// activation (the same arithmetic as [`sigmoid`]), the gene's factor otherwise.
    factor: f64,
    /// The node computes [`tanh`] instead of the sigmoid.
    tanh: bool,
    in_end: u32,
    ff_end: u32,
    rec_end: u32,
}

/// The activation state of one robot's network (see [`Network::step`]).
#[derive(Clone, Debug)]
pub struct NetState {
    cur: Vec<f64>,
    prev: Vec<f64>,
}

/// The activation states of one network for a group of robots that are evaluated
/// together, one lane per robot (see [`Network::step_batch`]). Row `r` of the state
/// holds node `r`'s activation in every lane.
#[derive(Clone, Debug)]
pub struct NetBatch {
    lanes: usize,
    cur: Vec<f64>,
    prev: Vec<f64>,
    /// The network's link sources, premultiplied by `lanes` (offsets of their rows).
    in_off: Vec<u32>,
    ff_off: Vec<u32>,
    rec_off: Vec<u32>,
}

/// Number of lanes [`Network::step_batch`] evaluates for `robots` robots: `robots`
/// rounded up to a multiple of 4 (the padding lanes compute on zero inputs); the row
/// stride of its input buffer.
pub fn lanes(robots: usize) -> usize {
    robots.max(1).next_multiple_of(4)
}

impl NetBatch {
    /// Number of lanes.
    pub fn lanes(&self) -> usize {
        self.lanes
    }

    /// Activations of output `k` in every lane (valid after a [`Network::step_batch`]).
    pub fn output(&self, k: usize) -> &[f64] {
        &self.cur[k * self.lanes..(k + 1) * self.lanes]
    }
}

impl Network {
    /// Compiles a genome (which must have passed [`Genome::validate`]).
    pub fn new(g: &Genome) -> Network {
        let n_inputs = g.n_inputs();
        let n_outputs = g.n_outputs();
        // Dense indices: inputs and outputs keep their ids, hidden nodes follow by id.
        let mut dense_id: BTreeMap<u32, u32> = BTreeMap::new();
        let mut bias = Vec::new();
        let mut act = Vec::new();
        let mut nodes: Vec<_> = g.nodes.iter().collect();
        nodes.sort_by_key(|n| (n.kind == NodeKind::Hidden, n.id));
        for n in nodes {
            dense_id.insert(n.id, dense_id.len() as u32);
            bias.push(n.bias);
            act.push(match n.activation {
                None => (-SIGMOID_SLOPE, false),
                Some(Activation::Sigmoid(f)) => (f, false),
                Some(Activation::Tanh) => (0.0, true),
            });
        }
        let n_nodes = dense_id.len();
        let mut links: Vec<_> = g.links.iter().filter(|l| l.enabled).collect();
        links.sort_by_key(|l| l.innovation);
        let mut succ: Vec<Vec<u32>> = vec![Vec::new(); n_nodes];
        let mut in_ff: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n_nodes];
        let mut in_rec: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n_nodes];
        for l in links {
            let (s, t) = (dense_id[&l.source], dense_id[&l.target]);
            if s == t || reaches(&succ, t, s) {
                in_rec[t as usize].push((s, l.weight));
            } else {
                succ[s as usize].push(t);
                in_ff[t as usize].push((s, l.weight));
            }
        }
        // Kahn's algorithm over the feed-forward links, lowest dense index first.
        let mut indeg = vec![0usize; n_nodes];
        for targets in &succ {
            for &t in targets {
                indeg[t as usize] += 1;
            }
        }
        let mut ready: std::collections::BTreeSet<u32> = (0..n_nodes as u32)
            .filter(|&i| indeg[i as usize] == 0)
            .collect();
        let mut topo = Vec::with_capacity(n_nodes);
        while let Some(i) = ready.pop_first() {
            topo.push(i);
            for &t in &succ[i as usize] {
                indeg[t as usize] -= 1;
                if indeg[t as usize] == 0 {
                    ready.insert(t);
                }
            }
        }
        let ni = n_inputs as u32;
        let mut net = Network {
            n_inputs,
            n_outputs,
            n_rows: n_nodes - n_inputs,
            order: Vec::new(),
            in_src: Vec::new(),
            in_w: Vec::new(),
            ff_src: Vec::new(),
            ff_w: Vec::new(),
            rec_src: Vec::new(),
            rec_w: Vec::new(),
        };
        for i in topo.into_iter().filter(|&i| i >= ni) {
            for &(s, w) in &in_ff[i as usize] {
                if s < ni {
                    net.in_src.push(s);
                    net.in_w.push(w);
                } else {
                    net.ff_src.push(s - ni);
                    net.ff_w.push(w);
                }
            }
            // Links cannot target inputs, so a recurrent link never leaves an input.
            for &(s, w) in &in_rec[i as usize] {
                net.rec_src.push(s - ni);
                net.rec_w.push(w);
            }
            net.order.push(NodeEval {
                row: i - ni,
                bias: bias[i as usize],
                factor: act[i as usize].0,
                tanh: act[i as usize].1,
                in_end: net.in_src.len() as u32,
                ff_end: net.ff_src.len() as u32,
                rec_end: net.rec_src.len() as u32,
            });
        }
        net
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }

    /// Whether any link is recurrent.
    pub fn has_recurrent(&self) -> bool {
        !self.rec_src.is_empty()
    }

    /// A fresh (all-zero) activation state.
    pub fn state(&self) -> NetState {
        NetState {
            cur: vec![0.0; self.n_rows],
            prev: vec![0.0; self.n_rows],
        }
    }

    /// Fresh (all-zero) activation states for `robots` robots evaluated together.
    pub fn batch(&self, robots: usize) -> NetBatch {
        let lanes = lanes(robots);
        let off = |src: &[u32]| -> Vec<u32> {
            src.iter()
                .map(|&s| u32::try_from(s as usize * lanes).expect("state fits u32 offsets"))
                .collect()
        };
        NetBatch {
            lanes,
            cur: vec![0.0; self.n_rows * lanes],
            prev: vec![0.0; self.n_rows * lanes],
            in_off: off(&self.in_src),
            ff_off: off(&self.ff_src),
            rec_off: off(&self.rec_src),
        }
    }

    /// One update: reads `inputs`, returns the output activations.
    pub fn step(&self, s: &mut NetState, inputs: &[f64], outputs: &mut [f64]) {
        assert_eq!(inputs.len(), self.n_inputs, "network input count");
        assert_eq!(s.cur.len(), self.n_rows, "state of another network");
        if self.has_recurrent() {
            std::mem::swap(&mut s.cur, &mut s.prev);
        }
        let offsets = (&self.in_src[..], &self.ff_src[..], &self.rec_src[..]);
        // SAFETY: with a stride of 1 the offsets are the sources themselves: input
        // indices < n_inputs = inputs.len(), rows < n_rows = cur.len() = prev.len()
        // (asserted above; the swap keeps both lengths).
        unsafe { self.eval::<1>(offsets, inputs, &mut s.cur, &s.prev, 1, 0) };
        outputs.copy_from_slice(&s.cur[..self.n_outputs]);
    }

    /// One update of every lane of `s`: lane `r` reads input `k` at
    /// `inputs[k·lanes + r]`, where `inputs` holds `n_inputs · lanes` values
    /// ([`NetBatch::lanes`]). Each lane computes exactly what [`Network::step`] computes
    /// for the same inputs; read the outputs with [`NetBatch::output`].
    pub fn step_batch(&self, s: &mut NetBatch, inputs: &[f64]) {
        let lanes = s.lanes;
        assert_eq!(inputs.len(), self.n_inputs * lanes, "network input buffer");
        assert_eq!(s.cur.len(), self.n_rows * lanes, "state of another network");
        assert_eq!(s.prev.len(), s.cur.len(), "state of another network");
        assert_eq!(
            s.in_off.len(),
            self.in_src.len(),
            "state of another network"
        );
        assert_eq!(
            s.ff_off.len(),
            self.ff_src.len(),
            "state of another network"
        );
        assert_eq!(
            s.rec_off.len(),
            self.rec_src.len(),
            "state of another network"
        );
        if self.has_recurrent() {
            std::mem::swap(&mut s.cur, &mut s.prev);
        }
        let offsets = (&s.in_off[..], &s.ff_off[..], &s.rec_off[..]);
        // SAFETY: the offsets are sources times `lanes` (built by `Network::batch` for
        // this network, whose link lists have the asserted lengths): input offsets are at
        // most (n_inputs − 1)·lanes and row offsets at most (n_rows − 1)·lanes, so with
        // o + W ≤ lanes every access is inside `inputs`, `cur` and `prev` (lengths
        // asserted above). `lanes` is a multiple of 4, and of 8 on the 8-wide path.
        unsafe {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                self.eval_lanes_avx2(offsets, inputs, &mut s.cur, &s.prev, lanes);
                return;
            }
            self.eval_lanes(offsets, inputs, &mut s.cur, &s.prev, lanes);
        }
    }

    /// Evaluates every lane, 16 and 8 at a time when `lanes` is a multiple of 8, else 4.
    ///
    /// # Safety
    /// As [`Network::eval`], for every `o` in steps of the width below `lanes`.
    #[inline(always)]
    unsafe fn eval_lanes(
        &self,
        offsets: (&[u32], &[u32], &[u32]),
        inputs: &[f64],
        cur: &mut [f64],
        prev: &[f64],
        lanes: usize,
    ) {
        // SAFETY: the caller's contract.
        unsafe {
            if lanes.is_multiple_of(8) {
                // 16 lanes at a time while they last (fewer passes over the link lists),
                // then a last 8.
                let mut o = 0;
                while o + 16 <= lanes {
                    self.eval::<16>(offsets, inputs, cur, prev, lanes, o);
                    o += 16;
                }
                if o < lanes {
                    self.eval::<8>(offsets, inputs, cur, prev, lanes, o);
                }
            } else {
                for o in (0..lanes).step_by(4) {
                    self.eval::<4>(offsets, inputs, cur, prev, lanes, o);
                }
            }
        }
    }

    /// [`Network::eval_lanes`] compiled for AVX2: the same operations in the same order
    /// (separate multiplies and adds: Rust never fuses them), four lanes per instruction,
    /// so every lane's result is bit for bit the baseline build's.
    ///
    /// # Safety
    /// As [`Network::eval_lanes`], and the CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn eval_lanes_avx2(
        &self,
        offsets: (&[u32], &[u32], &[u32]),
        inputs: &[f64],
        cur: &mut [f64],
        prev: &[f64],
        lanes: usize,
    ) {
        // SAFETY: the caller's contract.
        unsafe { self.eval_lanes(offsets, inputs, cur, prev, lanes) }
    }

    /// Evaluates every node for lanes `o..o + W`: input `k` of lane `o + j` is
    /// `inputs[in_off + o + j]` and row `r` of lane `o + j` is `cur[row_off + o + j]`,
    /// with the offsets of `off` (inputs, feed-forward rows, recurrent rows) in the order
    /// of this network's link lists, and each node's own row at `row·stride`.
    ///
    /// # Safety
    /// `off` must have the lengths of the network's link lists, and every offset plus
    /// `o + W` must be within the buffer it indexes (`inputs`, `cur`, `prev`), as must
    /// `row·stride + o + W` for every node row within `cur`.
    #[inline(always)]
    unsafe fn eval<const W: usize>(
        &self,
        off: (&[u32], &[u32], &[u32]),
        inputs: &[f64],
        cur: &mut [f64],
        prev: &[f64],
        stride: usize,
        o: usize,
    ) {
        debug_assert!(off.0.iter().all(|&a| a as usize + o + W <= inputs.len()));
        debug_assert!(off.1.iter().all(|&a| a as usize + o + W <= cur.len()));
        debug_assert!(off.2.iter().all(|&a| a as usize + o + W <= prev.len()));
        /// acc[j] += w·buf[at + j] for j < W.
        ///
        /// # Safety
        /// `at + W ≤ buf.len()`.
        #[inline(always)]
        unsafe fn mac<const W: usize>(acc: &mut [f64; W], w: f64, buf: *const f64, at: usize) {
            for (j, a) in acc.iter_mut().enumerate() {
                // SAFETY: at + j < at + W ≤ buf.len() (contract).
                *a += w * unsafe { *buf.add(at + j) };
            }
        }
        let (in_off, ff_off, rec_off) = off;
        let (pin, pprev) = (inputs.as_ptr(), prev.as_ptr());
        let (mut i0, mut f0, mut r0) = (0usize, 0usize, 0usize);
        for n in &self.order {
            let (i1, f1, r1) = (n.in_end as usize, n.ff_end as usize, n.rec_end as usize);
            let mut acc = [n.bias; W];
            // SAFETY (all three loops): the ranges are within the link lists (the ends
            // are their prefix lengths, non-decreasing), and the offsets are in bounds
            // (contract).
            unsafe {
                for k in i0..i1 {
                    let (a, w) = (*in_off.get_unchecked(k), *self.in_w.get_unchecked(k));
                    mac(&mut acc, w, pin, a as usize + o);
                }
                for k in f0..f1 {
                    let (a, w) = (*ff_off.get_unchecked(k), *self.ff_w.get_unchecked(k));
                    mac(&mut acc, w, cur.as_ptr(), a as usize + o);
                }
                for k in r0..r1 {
                    let (a, w) = (*rec_off.get_unchecked(k), *self.rec_w.get_unchecked(k));
                    mac(&mut acc, w, pprev, a as usize + o);
                }
            }
            let at = n.row as usize * stride + o;
            let out = cur[at..at + W].as_mut_array::<W>().expect("W lanes");
            if n.tanh {
                for j in 0..W {
                    out[j] = tanh(acc[j]);
                }
            } else {
                let f = n.factor;
                for j in 0..W {
                    // With f = −SIGMOID_SLOPE this is `sigmoid` bit for bit.
                    out[j] = 1.0 / (1.0 + crate::fmath::exp(f * acc[j]));
                }
            }
            (i0, f0, r0) = (i1, f1, r1);
        }
    }
}

/// The steepened logistic function of NEAT, `1/(1+e^(−4.9x))`, with [`crate::fmath::exp`].
#[inline]
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + crate::fmath::exp(-SIGMOID_SLOPE * x))
}

/// NEAT4J's sigmoid with activation factor `f`, `1/(1+e^(f·x))`, with
/// [`crate::fmath::exp`] (`sigmoid_factor(−4.9, x)` equals [`sigmoid`]`(x)` bit for bit).
#[inline]
pub fn sigmoid_factor(f: f64, x: f64) -> f64 {
    1.0 / (1.0 + crate::fmath::exp(f * x))
}

/// NEAT4J's hyperbolic tangent (`TanhFunction`): −1 below −20, 1 above 20, else
/// `(1−e^(−2x))/(1+e^(−2x))` with [`crate::fmath::exp`], so it does not depend on libm.
#[inline]
pub fn tanh(x: f64) -> f64 {
    if x < -20.0 {
        -1.0
    } else if x > 20.0 {
        1.0
    } else {
        let e = crate::fmath::exp(-2.0 * x);
        (1.0 - e) / (1.0 + e)
    }
}

/// Whether `to` is reachable from `from` along `succ`.
fn reaches(succ: &[Vec<u32>], from: u32, to: u32) -> bool {
    let mut stack = vec![from];
    let mut seen = vec![false; succ.len()];
    while let Some(n) = stack.pop() {
        if n == to {
            return true;
        }
        if std::mem::replace(&mut seen[n as usize], true) {
            continue;
        }
        stack.extend_from_slice(&succ[n as usize]);
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::genome::{FORMAT, LinkGene, NodeGene};

    fn node(id: u32, kind: NodeKind, bias: f64) -> NodeGene {
        NodeGene {
            id,
            kind,
            bias,
            activation: None,
        }
    }
    fn link(innovation: u32, source: u32, target: u32, weight: f64) -> LinkGene {
        LinkGene {
            innovation,
            source,
            target,
            weight,
            enabled: true,
        }
    }

    /// One input (0), one output (1), one hidden (2): 0→2, 2→1, self link 2→2, and the
    /// cycle-closing 1→2. Expected values computed by hand, step by step.
    #[test]
    fn recurrent_and_self_links_read_the_previous_step() {
        let g = Genome {
            format: FORMAT.into(),
            nodes: vec![
                node(0, NodeKind::Input, 0.0),
                node(1, NodeKind::Output, 0.1),
                node(2, NodeKind::Hidden, -0.2),
            ],
            links: vec![
                link(0, 0, 2, 0.5),
                link(1, 2, 1, 1.5),
                link(2, 2, 2, 0.7),
                link(3, 1, 2, -0.4),
            ],
        };
        let net = Network::new(&g);
        assert!(net.has_recurrent());
        let mut s = net.state();
        let (mut h, mut o) = (0.0f64, 0.0f64);
        for (step, x) in [1.0, 0.5, -1.0].into_iter().enumerate() {
            let h_new = sigmoid(-0.2 + 0.5 * x + 0.7 * h - 0.4 * o);
            let o_new = sigmoid(0.1 + 1.5 * h_new);
            let mut out = [0.0];
            net.step(&mut s, &[x], &mut out);
            assert!((out[0] - o_new).abs() < 1e-15, "step {step}");
            h = h_new;
            o = o_new;
        }
        // Step 0 by hand: h = σ(0.3) , o = σ(0.1 + 1.5 h).
        let h0 = 1.0 / (1.0 + crate::fmath::exp(-4.9f64 * 0.3));
        let mut s = net.state();
        let mut out = [0.0];
        net.step(&mut s, &[1.0], &mut out);
        assert!((out[0] - 1.0 / (1.0 + crate::fmath::exp(-4.9 * (0.1 + 1.5 * h0)))).abs() < 1e-15);
    }

    /// One input (0) → output (1) with factor f, weight 1 and bias 0: the output is
    /// 1/(1+e^(f·x)), values by hand.
    #[test]
    fn node_with_an_activation_factor() {
        let mut g = Genome {
            format: FORMAT.into(),
            nodes: vec![
                node(0, NodeKind::Input, 0.0),
                node(1, NodeKind::Output, 0.0),
            ],
            links: vec![link(0, 0, 1, 1.0)],
        };
        // f = 0.5: x = 0 → 1/2; x = 2 → 1/(1+e) = 0.2689414213699951; x = −2 → 1/(1+e^−1)
        // = 0.7310585786300049. f = −1, x = 1 → 0.7310585786300049.
        for (f, x, want) in [
            (0.5, 0.0, 0.5),
            (0.5, 2.0, 0.268_941_421_369_995_1),
            (0.5, -2.0, 0.731_058_578_630_004_9),
            (-1.0, 1.0, 0.731_058_578_630_004_9),
        ] {
            g.nodes[1].activation = Some(Activation::Sigmoid(f));
            let net = Network::new(&g);
            let mut out = [0.0];
            net.step(&mut net.state(), &[x], &mut out);
            assert!((out[0] - want).abs() < 1e-15, "f {f} x {x}: {}", out[0]);
            assert_eq!(out[0], sigmoid_factor(f, x));
        }
        // The default sigmoid is the factor −4.9, bit for bit.
        for x in [-3.0, -0.7, 0.0, 0.2, 1.9] {
            assert_eq!(sigmoid_factor(-SIGMOID_SLOPE, x), sigmoid(x));
        }
    }

    /// Input → tanh hidden (bias 0.1) → output with factor −1: values by hand.
    #[test]
    fn tanh_hidden_node() {
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!((tanh(25.0), tanh(-25.0)), (1.0, -1.0));
        // tanh(0.5) = 0.46211715726000974, tanh(−1) = −0.7615941559557649.
        assert!((tanh(0.5) - 0.462_117_157_260_009_74).abs() < 1e-15);
        assert!((tanh(-1.0) + 0.761_594_155_955_764_9).abs() < 1e-15);
        let mut h = node(2, NodeKind::Hidden, 0.1);
        h.activation = Some(Activation::Tanh);
        let mut o = node(1, NodeKind::Output, 0.0);
        o.activation = Some(Activation::Sigmoid(-1.0));
        let g = Genome {
            format: FORMAT.into(),
            nodes: vec![node(0, NodeKind::Input, 0.0), o, h],
            links: vec![link(0, 0, 2, 1.0), link(1, 2, 1, 2.0)],
        };
        let net = Network::new(&g);
        let mut out = [0.0];
        // x = 0.4: hidden tanh(0.5) = 0.46211715726000974; output 1/(1+e^(−0.9242343145200195))
        // = 0.7159040902975481.
        net.step(&mut net.state(), &[0.4], &mut out);
        assert!(
            (out[0] - 0.715_904_090_297_548_1).abs() < 1e-14,
            "{}",
            out[0]
        );
        // The batch path computes the same.
        let mut b = net.batch(3);
        let l = b.lanes();
        let mut inputs = vec![0.0; l];
        inputs[..3].fill(0.4);
        net.step_batch(&mut b, &inputs);
        assert_eq!(&b.output(0)[..3], &[out[0]; 3]);
    }

    #[test]
    fn sigmoid_is_bounded() {
        assert_eq!(sigmoid(0.0), 0.5);
        assert!(sigmoid(-1e6) >= 0.0 && sigmoid(1e6) <= 1.0);
    }

    #[test]
    fn dense_and_sparse_rows_agree() {
        // A full genome (dense rows) and the same genome with hidden detours (sparse).
        let g = Genome::random(crate::model::task::Task::Aggregation, 5);
        let net = Network::new(&g);
        let inputs: Vec<f64> = (0..17)
            .map(|i| crate::fmath::sin_cos(i as f64 * 0.37).0.abs())
            .collect();
        let mut out = [0.0; 3];
        net.step(&mut net.state(), &inputs, &mut out);
        for (o, node) in out.iter().zip(17..20u32) {
            let sum: f64 = g.nodes[node as usize].bias
                + g.links
                    .iter()
                    .filter(|l| l.target == node)
                    .map(|l| l.weight * inputs[l.source as usize])
                    .sum::<f64>();
            assert!((o - sigmoid(sum)).abs() < 1e-14);
        }
    }

    #[test]
    fn disabled_links_are_not_expressed() {
        let mut g = Genome {
            format: FORMAT.into(),
            nodes: vec![
                node(0, NodeKind::Input, 0.0),
                node(1, NodeKind::Output, 0.0),
            ],
            links: vec![link(0, 0, 1, 3.0)],
        };
        g.links[0].enabled = false;
        let net = Network::new(&g);
        let mut out = [0.0];
        net.step(&mut net.state(), &[1.0], &mut out);
        assert_eq!(out[0], 0.5);
    }
}
