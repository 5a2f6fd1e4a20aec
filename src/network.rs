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
#[derive(Clone, Debug)]
pub struct Network {
    n_inputs: usize,
    n_outputs: usize,
    n_nodes: usize,
    /// Non-input nodes in evaluation order.
    order: Vec<NodeEval>,
    /// Feed-forward links as (source dense index, weight), grouped by target in `order`.
    ff: Vec<(u32, f64)>,
    /// Recurrent links as (source dense index, weight), grouped by target in `order`.
    rec: Vec<(u32, f64)>,
}

#[derive(Clone, Copy, Debug)]
struct NodeEval {
    node: u32,
    bias: f64,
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
        let mut dense: BTreeMap<u32, u32> = BTreeMap::new();
        let mut bias = Vec::new();
        let mut nodes: Vec<_> = g.nodes.iter().collect();
        nodes.sort_by_key(|n| (n.kind == NodeKind::Hidden, n.id));
        for n in nodes {
            dense.insert(n.id, dense.len() as u32);
            bias.push(n.bias);
        }
        let n_nodes = dense.len();
        let mut links: Vec<_> = g.links.iter().filter(|l| l.enabled).collect();
        links.sort_by_key(|l| l.innovation);
        let mut succ: Vec<Vec<u32>> = vec![Vec::new(); n_nodes];
        let mut in_ff: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n_nodes];
        let mut in_rec: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n_nodes];
        for l in links {
            let (s, t) = (dense[&l.source], dense[&l.target]);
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
        let mut ready: std::collections::BTreeSet<u32> =
            (0..n_nodes as u32).filter(|&i| indeg[i as usize] == 0).collect();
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
        let mut order = Vec::new();
        let (mut ff, mut rec) = (Vec::new(), Vec::new());
        for i in topo.into_iter().filter(|&i| (i as usize) >= n_inputs) {
            ff.extend_from_slice(&in_ff[i as usize]);
            rec.extend_from_slice(&in_rec[i as usize]);
            order.push(NodeEval {
                node: i,
                bias: bias[i as usize],
                ff_end: ff.len() as u32,
                rec_end: rec.len() as u32,
            });
        }
        Network {
            n_inputs,
            n_outputs,
            n_nodes,
            order,
            ff,
            rec,
        }
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }

    /// Whether any link is recurrent.
    pub fn has_recurrent(&self) -> bool {
        !self.rec.is_empty()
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
        debug_assert_eq!(inputs.len(), self.n_inputs);
        if !self.rec.is_empty() {
            s.prev.copy_from_slice(&s.act);
        }
        s.act[..self.n_inputs].copy_from_slice(inputs);
        let (mut f0, mut r0) = (0usize, 0usize);
        for n in &self.order {
            let (f1, r1) = (n.ff_end as usize, n.rec_end as usize);
            let mut sum = n.bias;
            for &(src, w) in &self.ff[f0..f1] {
                sum += w * s.act[src as usize];
            }
            for &(src, w) in &self.rec[r0..r1] {
                sum += w * s.prev[src as usize];
            }
            s.act[n.node as usize] = sigmoid(sum);
            f0 = f1;
            r0 = r1;
        }
        outputs.copy_from_slice(&s.act[self.n_inputs..self.n_inputs + self.n_outputs]);
    }
}

/// The steepened logistic function of NEAT.
#[inline]
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-SIGMOID_SLOPE * x).exp())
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
    fn disabled_links_are_not_expressed() {
        let mut g = Genome {
            format: FORMAT.into(),
            nodes: vec![node(0, NodeKind::Input, 0.0), node(1, NodeKind::Output, 0.0)],
            links: vec![link(0, 0, 1, 3.0)],
        };
        g.links[0].enabled = false;
        let net = Network::new(&g);
        let mut out = [0.0];
        net.step(&mut net.state(), &[1.0], &mut out);
        assert_eq!(out[0], 0.5);
    }
}
