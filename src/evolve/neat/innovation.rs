//! Innovation numbers and node ids ([`InnovationTracker`]): within one generation the same
//! structural mutation gets the same numbers.

use serde::{Deserialize, Serialize};

use crate::controller::genome::{Genome, LinkGene};

/// The innovation number given to a new link (source, target) in the current generation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkInnovation {
    /// Source node id.
    pub source: u32,
    /// Target node id.
    pub target: u32,
    /// The innovation number.
    pub innovation: u32,
}

/// What splitting one link made in the current generation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Split {
    /// Innovation number of the link that was split.
    pub link: u32,
    /// Id of the new hidden node.
    pub node: u32,
    /// Innovation number of the link source → new node (weight 1).
    pub in_link: u32,
    /// Innovation number of the link new node → target (the old weight).
    pub out_link: u32,
}

/// Global innovation numbers and node ids of one run.
///
/// Numbers are handed out from run-wide counters; within one generation the same
/// structural mutation (add-link with the same source and target; add-node splitting the
/// same link) gets the same numbers, in a later generation new ones. So an innovation
/// number always stands for one (source, target) pair, and a node id for one split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InnovationTracker {
    generation: u32,
    next_innovation: u32,
    next_node: u32,
    /// This generation's new links, sorted by (source, target).
    links: Vec<LinkInnovation>,
    /// This generation's splits, sorted by the split link's innovation.
    splits: Vec<Split>,
}

impl InnovationTracker {
    /// A tracker whose next numbers follow everything in `genomes` (generation 0).
    pub fn from_genomes<'a>(genomes: impl IntoIterator<Item = &'a Genome>) -> Self {
        let (mut next_innovation, mut next_node) = (0u32, 0u32);
        for g in genomes {
            for l in &g.links {
                next_innovation = next_innovation.max(l.innovation + 1);
            }
            for n in &g.nodes {
                next_node = next_node.max(n.id + 1);
            }
        }
        InnovationTracker {
            generation: 0,
            next_innovation,
            next_node,
            links: Vec::new(),
            splits: Vec::new(),
        }
    }

    /// The generation whose mutations are being recorded.
    pub fn generation(&self) -> u32 {
        self.generation
    }

    /// The next unused innovation number.
    pub fn next_innovation(&self) -> u32 {
        self.next_innovation
    }

    /// The next unused node id.
    pub fn next_node(&self) -> u32 {
        self.next_node
    }

    /// Starts recording `generation`'s mutations; a different generation forgets the
    /// previous one's records (its numbers stay used).
    pub fn begin_generation(&mut self, generation: u32) {
        if generation != self.generation {
            self.generation = generation;
            self.links.clear();
            self.splits.clear();
        }
    }

    fn fresh_innovation(&mut self) -> u32 {
        let i = self.next_innovation;
        self.next_innovation = i.checked_add(1).expect("innovation numbers exhausted");
        i
    }

    fn record_link(&mut self, source: u32, target: u32, innovation: u32) {
        if let Err(at) = self
            .links
            .binary_search_by_key(&(source, target), |r| (r.source, r.target))
        {
            self.links.insert(
                at,
                LinkInnovation {
                    source,
                    target,
                    innovation,
                },
            );
        }
    }

    /// The innovation number of a new link source → target in this generation.
    pub fn link(&mut self, source: u32, target: u32) -> u32 {
        match self
            .links
            .binary_search_by_key(&(source, target), |r| (r.source, r.target))
        {
            Ok(i) => self.links[i].innovation,
            Err(_) => {
                let innovation = self.fresh_innovation();
                self.record_link(source, target, innovation);
                innovation
            }
        }
    }

    /// The node and link numbers of splitting `link` in this generation.
    pub fn split(&mut self, link: &LinkGene) -> Split {
        match self
            .splits
            .binary_search_by_key(&link.innovation, |s| s.link)
        {
            Ok(i) => self.splits[i],
            Err(at) => {
                let node = self.next_node;
                self.next_node = node.checked_add(1).expect("node ids exhausted");
                let in_link = self.fresh_innovation();
                let out_link = self.fresh_innovation();
                let s = Split {
                    link: link.innovation,
                    node,
                    in_link,
                    out_link,
                };
                self.splits.insert(at, s);
                self.record_link(link.source, node, in_link);
                self.record_link(node, link.target, out_link);
                s
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolve::neat::test_util::minimal;

    #[test]
    fn same_mutation_in_one_generation_gets_the_same_number() {
        let g = minimal();
        let mut t = InnovationTracker::from_genomes([&g]);
        assert_eq!((t.next_innovation(), t.next_node()), (1, 2));
        t.begin_generation(1);
        let a = t.link(0, 1);
        assert_eq!(a, 1);
        assert_eq!(t.link(0, 1), a);
        assert_eq!(t.link(1, 1), 2);
        let s = t.split(&g.links[0]);
        assert_eq!(
            s,
            Split {
                link: 0,
                node: 2,
                in_link: 3,
                out_link: 4
            }
        );
        assert_eq!(t.split(&g.links[0]), s);
        // The split's links are known as links too.
        assert_eq!(t.link(0, 2), 3);
        // A new generation gives new numbers to the same mutations.
        t.begin_generation(2);
        assert_eq!(t.link(0, 1), 5);
        assert_eq!(t.split(&g.links[0]).node, 3);
        // begin_generation on the current generation keeps its records.
        t.begin_generation(2);
        assert_eq!(t.link(0, 1), 5);
    }
}
