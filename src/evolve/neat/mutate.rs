//! Stanley-style mutation ([`mutate`], [`add_link`], [`add_node`]), and the pieces of a
//! link split that NEAT4J's add-node shares.

use std::collections::BTreeSet;

use super::{InnovationTracker, NeatParams, Split};
use crate::controller::genome::{Genome, LinkGene, NodeGene, NodeKind};
use crate::rng::Stream;

/// Mutates a genome in place, recording structural innovations in `tracker`.
///
/// In order: each link (by innovation) has its weight perturbed with probability
/// `weight_mutation_rate`; each hidden or output node (by id) its bias with probability
/// `bias_mutation_rate`; then with probability `add_link_rate` one link is added, and with
/// probability `add_node_rate` one enabled link is split. Links end sorted by innovation,
/// nodes by id.
pub fn mutate(
    g: &mut Genome,
    tracker: &mut InnovationTracker,
    params: &NeatParams,
    rng: &mut Stream,
) {
    g.links.sort_by_key(|l| l.innovation);
    g.nodes.sort_by_key(|n| n.id);
    for l in &mut g.links {
        if rng.chance(params.weight_mutation_rate) {
            l.weight += rng.uniform(-params.weight_perturbation, params.weight_perturbation);
        }
    }
    for n in &mut g.nodes {
        if n.kind != NodeKind::Input && rng.chance(params.bias_mutation_rate) {
            n.bias += rng.uniform(-params.bias_perturbation, params.bias_perturbation);
        }
    }
    if rng.chance(params.add_link_rate) {
        add_link(g, tracker, params, rng);
    }
    if rng.chance(params.add_node_rate) {
        add_node(g, tracker, rng);
    }
    g.links.sort_by_key(|l| l.innovation);
    g.nodes.sort_by_key(|n| n.id);
}

/// Adds one link chosen uniformly among the absent (source, target) pairs, source any
/// node, target a hidden or output node (so recurrent and self links are allowed), with a
/// weight uniform in ±`new_link_weight`. Returns false, drawing nothing more, when every
/// pair is already linked (enabled or not).
pub fn add_link(
    g: &mut Genome,
    tracker: &mut InnovationTracker,
    params: &NeatParams,
    rng: &mut Stream,
) -> bool {
    let present: BTreeSet<(u32, u32)> = g.links.iter().map(|l| (l.source, l.target)).collect();
    let sources: BTreeSet<u32> = g.nodes.iter().map(|n| n.id).collect();
    let targets: BTreeSet<u32> = g
        .nodes
        .iter()
        .filter(|n| n.kind != NodeKind::Input)
        .map(|n| n.id)
        .collect();
    let candidates = || {
        sources
            .iter()
            .flat_map(|&s| targets.iter().map(move |&t| (s, t)))
            .filter(|p| !present.contains(p))
    };
    let count = candidates().count();
    if count == 0 {
        return false;
    }
    let (source, target) = candidates()
        .nth(rng.below(count as u64) as usize)
        .expect("index below the count");
    let weight = rng.uniform(-params.new_link_weight, params.new_link_weight);
    g.links.push(LinkGene {
        innovation: tracker.link(source, target),
        source,
        target,
        weight,
        enabled: true,
    });
    true
}

/// Splits one enabled link, chosen uniformly in innovation order, with a new hidden node
/// (bias 0): source → node with weight 1, node → target with the old weight; the old link
/// is disabled. Returns false, drawing nothing, when no link is enabled.
pub fn add_node(g: &mut Genome, tracker: &mut InnovationTracker, rng: &mut Stream) -> bool {
    let enabled = enabled_in_innovation_order(g);
    if enabled.is_empty() {
        return false;
    }
    let at = enabled[rng.below(enabled.len() as u64) as usize];
    let old = g.links[at].clone();
    let split = tracker.split(&old);
    debug_assert!(
        g.nodes.iter().all(|n| n.id != split.node),
        "node split twice"
    );
    g.links[at].enabled = false;
    g.nodes.push(NodeGene {
        id: split.node,
        kind: NodeKind::Hidden,
        bias: 0.0,
        activation: None,
    });
    push_split_links(g, &split, &old);
    true
}

/// The indices of `g`'s enabled links, in innovation order: the candidates of an add-node
/// mutation, of which one is drawn uniformly.
pub(super) fn enabled_in_innovation_order(g: &Genome) -> Vec<usize> {
    let mut enabled: Vec<usize> = (0..g.links.len()).filter(|&i| g.links[i].enabled).collect();
    enabled.sort_by_key(|&i| g.links[i].innovation);
    enabled
}

/// The two links of a split of `old`: source → new node with weight 1, then new node →
/// target with the old weight.
pub(super) fn push_split_links(g: &mut Genome, split: &Split, old: &LinkGene) {
    g.links.push(LinkGene {
        innovation: split.in_link,
        source: old.source,
        target: split.node,
        weight: 1.0,
        enabled: true,
    });
    g.links.push(LinkGene {
        innovation: split.out_link,
        source: split.node,
        target: old.target,
        weight: old.weight,
        enabled: true,
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolve::neat::test_util::{link, minimal, node, rng};

    fn always(rate_add_link: f64, rate_add_node: f64) -> NeatParams {
        NeatParams {
            add_link_rate: rate_add_link,
            add_node_rate: rate_add_node,
            ..NeatParams::default()
        }
    }

    #[test]
    fn mutations_of_different_genomes_share_numbers_within_a_generation() {
        // With 0→1 present, the only absent pair is the self link 1→1.
        let params = always(1.0, 0.0);
        let mut t = InnovationTracker::from_genomes([&minimal()]);
        t.begin_generation(0);
        let (mut a, mut b) = (minimal(), minimal());
        mutate(&mut a, &mut t, &params, &mut rng(1));
        mutate(&mut b, &mut t, &params, &mut rng(2));
        let new = |g: &Genome| g.links.iter().find(|l| l.innovation != 0).cloned().unwrap();
        assert_eq!((new(&a).source, new(&a).target), (1, 1));
        assert_eq!(new(&a).innovation, new(&b).innovation);
        t.begin_generation(1);
        let mut c = minimal();
        mutate(&mut c, &mut t, &params, &mut rng(3));
        assert_eq!((new(&c).source, new(&c).target), (1, 1));
        assert_ne!(new(&c).innovation, new(&a).innovation);
        // Nothing is left to add: add_link reports it and changes nothing.
        let before = a.clone();
        assert!(!add_link(&mut a, &mut t, &params, &mut rng(4)));
        assert_eq!(a, before);
    }

    #[test]
    fn add_node_splits_a_link() {
        let params = always(0.0, 1.0);
        let mut t = InnovationTracker::from_genomes([&minimal()]);
        let (mut a, mut b) = (minimal(), minimal());
        let p = NeatParams {
            weight_mutation_rate: 0.0,
            bias_mutation_rate: 0.0,
            ..params
        };
        mutate(&mut a, &mut t, &p, &mut rng(1));
        mutate(&mut b, &mut t, &p, &mut rng(2));
        assert_eq!(a, b, "same split in one generation, same node and numbers");
        assert_eq!(
            a.links,
            vec![
                link(0, 0, 1, 0.5, false),
                link(1, 0, 2, 1.0, true),
                link(2, 2, 1, 0.5, true)
            ]
        );
        assert_eq!(a.nodes[2], node(2, NodeKind::Hidden, 0.0));
        // No enabled link left after disabling them all: nothing to split.
        let mut c = minimal();
        c.links[0].enabled = false;
        assert!(!add_node(&mut c, &mut t, &mut rng(3)));
    }
}
