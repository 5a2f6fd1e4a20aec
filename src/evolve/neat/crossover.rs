//! Stanley-style crossover ([`crossover`]).

use std::collections::BTreeMap;

use super::NeatParams;
use crate::controller::genome::{Genome, LinkGene, NodeGene, NodeKind};
use crate::rng::Stream;

/// Crossover aligned by innovation. `fitter` is the fitter parent: the child has exactly
/// its link and node genes; a gene the other parent also has (matching) takes its weight,
/// or bias, from either parent with equal chance. A link disabled in either parent is
/// disabled in the child with probability `disabled_inheritance`, else enabled.
///
/// Draws, in order: per link of `fitter` by innovation, one draw when matching, one more
/// when disabled in a parent; then per hidden or output node of `fitter` by id that the
/// other parent has, one draw.
pub fn crossover(fitter: &Genome, other: &Genome, params: &NeatParams, rng: &mut Stream) -> Genome {
    let other_links: BTreeMap<u32, &LinkGene> =
        other.links.iter().map(|l| (l.innovation, l)).collect();
    let other_nodes: BTreeMap<u32, &NodeGene> = other.nodes.iter().map(|n| (n.id, n)).collect();
    let mut links: Vec<&LinkGene> = fitter.links.iter().collect();
    links.sort_by_key(|l| l.innovation);
    let links = links
        .into_iter()
        .map(|f| {
            let (mut gene, disabled) = match other_links.get(&f.innovation) {
                Some(&o) => {
                    let pick = if rng.chance(0.5) { f } else { o };
                    (pick.clone(), !f.enabled || !o.enabled)
                }
                None => (f.clone(), !f.enabled),
            };
            if disabled {
                gene.enabled = !rng.chance(params.disabled_inheritance);
            }
            gene
        })
        .collect();
    let mut nodes: Vec<NodeGene> = fitter.nodes.clone();
    nodes.sort_by_key(|n| n.id);
    for n in &mut nodes {
        if n.kind == NodeKind::Input {
            continue;
        }
        if let Some(o) = other_nodes.get(&n.id)
            && !rng.chance(0.5)
        {
            n.bias = o.bias;
        }
    }
    Genome {
        format: fitter.format.clone(),
        nodes,
        links,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolve::neat::test_util::{parents, rng};

    #[test]
    fn crossover_aligns_by_innovation() {
        let (a, b) = parents();
        let p = NeatParams::default();
        let (mut from_b, mut disabled, mut bias_from_b) = (0, 0, 0);
        let runs = 400;
        for seed in 0..runs {
            let c = crossover(&a, &b, &p, &mut rng(seed));
            let inns: Vec<u32> = c.links.iter().map(|l| l.innovation).collect();
            assert_eq!(
                inns,
                vec![0, 1, 2, 4, 5],
                "exactly the fitter parent's genes"
            );
            assert_eq!(
                c.nodes.iter().map(|n| n.id).collect::<Vec<_>>(),
                vec![0, 1, 2, 3]
            );
            for (l, la) in c.links.iter().zip(&a.links) {
                assert_eq!((l.source, l.target), (la.source, la.target));
            }
            // Matching genes come from either parent, whole.
            for i in 0..2 {
                let w = c.links[i].weight;
                assert!(w == a.links[i].weight || w == b.links[i].weight);
                from_b += (w == b.links[i].weight) as u32;
            }
            // Disjoint and excess genes come from the fitter parent.
            assert_eq!(c.links[2].weight, 3.0);
            assert_eq!((c.links[3].weight, c.links[4].weight), (4.0, 5.0));
            assert!(c.links[0].enabled && c.links[1].enabled && c.links[3].enabled);
            disabled += (!c.links[2].enabled) as u32;
            // Biases of shared nodes come from either parent; node 3 only from A.
            assert!(c.nodes[1].bias == 0.1 || c.nodes[1].bias == -0.1);
            bias_from_b += (c.nodes[1].bias == -0.1) as u32;
            assert_eq!(c.nodes[3].bias, 0.3);
        }
        let frac = |n: u32, of: u64| n as f64 / of as f64;
        assert!((0.4..0.6).contains(&frac(from_b, 2 * runs)), "{from_b}");
        assert!(
            (0.4..0.6).contains(&frac(bias_from_b, runs)),
            "{bias_from_b}"
        );
        assert!((0.68..0.82).contains(&frac(disabled, runs)), "{disabled}");
    }
}
