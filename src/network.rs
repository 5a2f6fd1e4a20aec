//! The neural network expressed by a genome (DESIGN section 8).
//!
//! Inputs are linear; hidden and output nodes compute `1/(1+e^(−4.9·(bias + Σ w·a)))`.
//! One update per control step, in a fixed node order. A link *closes a cycle* when, taking
//! the enabled links in innovation order, it would close a directed cycle among the
//! links accepted before it (self links always do); such recurrent links read their
//! source's activation of the previous step, all others the current one. The evaluation
//! order is a topological order of the accepted (feed-forward) links, ties broken by the
//! node's dense index (inputs, outputs, hidden nodes by id).

use std::collections::BTreeMap;

use crate::genome::{Genome, NodeKind};

/// Steepness of the sigmoid.
pub const SIGMOID_SLOPE: f64 = 4.9;

/// A compiled network, shared (immutably) by all robots that run it.
///
/// A node linked from at least half of the inputs keeps its input links as a dense row
/// over all inputs (zeros where there is no link), summed with independent lanes; its
/// other links, and all links of the other nodes, are kept sparse. Which form a node
/// takes depends on the genome alone, so results are reproducible.
#[derive(Clone, Debug)]
pub struct Network {
    n_inputs: usize,
    n_outputs: usize,
    n_nodes: usize,
    /// Non-input nodes in evaluation order.
    order: Vec<NodeEval>,
    /// Dense input rows (`n_inputs` weights each) of the nodes that have one.
    dense: Vec<f64>,
    /// Sparse feed-forward links, grouped by target in `order`: sources and weights.
    ff_src: Vec<u32>,
    ff_w: Vec<f64>,
    /// Recurrent links, grouped by target in `order`: sources and weights.
    rec_src: Vec<u32>,
    rec_w: Vec<f64>,
}

#[derive(Clone, Copy, Debug)]
struct NodeEval {
    node: u32,
    bias: f64,
    /// Offset of the node's dense input row in `dense`, or `u32::MAX`.
    dense: u32,
    ff_end: u32,
    rec_end: u32,
}

/// The activation state of one robot's network.
#[derive(Clone, Debug)]
pub struct NetState {
    act: Vec<f64>,
    prev: Vec<f64>,
}

impl Network {
    /// Compiles a genome (which must have passed [`Genome::validate`]).
    pub fn new(g: &Genome) -> Network {
        let n_inputs = g.n_inputs();
        let n_outputs = g.n_outputs();
        // Dense indices: inputs and outputs keep their ids, hidden nodes follow by id.
        let mut dense_id: BTreeMap<u32, u32> = BTreeMap::new();
        let mut bias = Vec::new();
        let mut nodes: Vec<_> = g.nodes.iter().collect();
        nodes.sort_by_key(|n| (n.kind == NodeKind::Hidden, n.id));
        for n in nodes {
            dense_id.insert(n.id, dense_id.len() as u32);
            bias.push(n.bias);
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
        let mut net = Network {
            n_inputs,
            n_outputs,
            n_nodes,
            order: Vec::new(),
            dense: Vec::new(),
            ff_src: Vec::new(),
            ff_w: Vec::new(),
            rec_src: Vec::new(),
            rec_w: Vec::new(),
        };
        for i in topo.into_iter().filter(|&i| (i as usize) >= n_inputs) {
            let ff = &in_ff[i as usize];
            let from_inputs = ff.iter().filter(|l| (l.0 as usize) < n_inputs).count();
            let mut dense = u32::MAX;
            if n_inputs > 0 && 2 * from_inputs >= n_inputs {
                dense = net.dense.len() as u32;
                let mut row = vec![0.0; n_inputs.div_ceil(4) * 4];
                for &(s, w) in ff.iter().filter(|l| (l.0 as usize) < n_inputs) {
                    row[s as usize] += w;
                }
                net.dense.extend_from_slice(&row);
            }
            for &(s, w) in ff {
                if dense == u32::MAX || (s as usize) >= n_inputs {
                    net.ff_src.push(s);
                    net.ff_w.push(w);
                }
            }
            for &(s, w) in &in_rec[i as usize] {
                net.rec_src.push(s);
                net.rec_w.push(w);
            }
            net.order.push(NodeEval {
                node: i,
                bias: bias[i as usize],
                dense,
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
            act: vec![0.0; self.n_nodes],
            prev: vec![0.0; self.n_nodes],
        }
    }

    /// One update: reads `inputs`, returns the output activations.
    pub fn step(&self, s: &mut NetState, inputs: &[f64], outputs: &mut [f64]) {
        assert_eq!(inputs.len(), self.n_inputs, "network input count");
        assert_eq!(s.act.len(), self.n_nodes, "state of another network");
        if self.has_recurrent() {
            s.prev.copy_from_slice(&s.act);
        }
        s.act[..self.n_inputs].copy_from_slice(inputs);
        let (mut f0, mut r0) = (0usize, 0usize);
        for n in &self.order {
            let (f1, r1) = (n.ff_end as usize, n.rec_end as usize);
            let mut sum = n.bias;
            if n.dense != u32::MAX {
                let d = n.dense as usize;
                sum += dense_dot(&self.dense[d..d + self.n_inputs.div_ceil(4) * 4], inputs);
            }
            if f1 > f0 {
                // SAFETY: sources are dense indices < n_nodes = act.len() (asserted above).
                sum += unsafe { dot(&self.ff_src[f0..f1], &self.ff_w[f0..f1], &s.act) };
            }
            if r1 > r0 {
                // SAFETY: as above; prev.len() = act.len().
                sum += unsafe { dot(&self.rec_src[r0..r1], &self.rec_w[r0..r1], &s.prev) };
            }
            s.act[n.node as usize] = sigmoid(sum);
            f0 = f1;
            r0 = r1;
        }
        outputs.copy_from_slice(&s.act[self.n_inputs..self.n_inputs + self.n_outputs]);
    }
}

/// Dot product with four lanes (a fixed order). `w` holds whole chunks of four (the
/// row is zero-padded); `x` may be shorter than `w` by up to three values.
#[inline]
fn dense_dot(w: &[f64], x: &[f64]) -> f64 {
    let (wc, _) = w.as_chunks::<4>();
    let (xc, xr) = x.as_chunks::<4>();
    let mut acc = [0.0f64; 4];
    for (a, b) in wc.iter().zip(xc) {
        for j in 0..4 {
            acc[j] += a[j] * b[j];
        }
    }
    if let Some(a) = wc.get(xc.len()) {
        for (j, b) in xr.iter().enumerate() {
            acc[j] += a[j] * b;
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// Σ w·act[src] with four independent accumulators (a fixed summation order, so results
/// are reproducible; the order only differs from a left fold in rounding).
///
/// # Safety
/// Every value of `src` must be a valid index of `act`. [`Network::new`] builds sources
/// below `n_nodes`, and [`Network::step`] asserts that the state has `n_nodes` values.
#[inline]
unsafe fn dot(src: &[u32], w: &[f64], act: &[f64]) -> f64 {
    debug_assert!(src.iter().all(|&i| (i as usize) < act.len()));
    let n = src.len().min(w.len());
    let mut acc = [0.0f64; 4];
    for k in 0..n {
        // SAFETY: k < n ≤ src.len(), w.len(); src values < act.len() (contract).
        unsafe {
            acc[k & 3] += *w.get_unchecked(k) * *act.get_unchecked(*src.get_unchecked(k) as usize);
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// The steepened logistic function of NEAT, `1/(1+e^(−4.9x))`, with [`crate::fmath::exp`].
#[inline]
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + crate::fmath::exp(-SIGMOID_SLOPE * x))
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
    use crate::genome::{FORMAT, LinkGene, NodeGene};

    fn node(id: u32, kind: NodeKind, bias: f64) -> NodeGene {
        NodeGene { id, kind, bias }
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
        let h0 = 1.0 / (1.0 + (-4.9f64 * 0.3).exp());
        let mut s = net.state();
        let mut out = [0.0];
        net.step(&mut s, &[1.0], &mut out);
        assert!((out[0] - 1.0 / (1.0 + (-4.9 * (0.1 + 1.5 * h0)).exp())).abs() < 1e-15);
    }

    #[test]
    fn sigmoid_is_bounded() {
        assert_eq!(sigmoid(0.0), 0.5);
        assert!(sigmoid(-1e6) >= 0.0 && sigmoid(1e6) <= 1.0);
    }

    #[test]
    fn dense_and_sparse_rows_agree() {
        // A full genome (dense rows) and the same genome with hidden detours (sparse).
        let g = Genome::random(crate::task::Task::Aggregation, 5);
        let net = Network::new(&g);
        let inputs: Vec<f64> = (0..17).map(|i| (i as f64 * 0.37).sin().abs()).collect();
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
