//! Genomes and helpers the unit tests of the NEAT stages share.

use crate::controller::genome::{FORMAT, Genome, LinkGene, NodeGene, NodeKind};
use crate::rng::{Purpose, Stream, stream};

pub(super) fn node(id: u32, kind: NodeKind, bias: f64) -> NodeGene {
    NodeGene {
        id,
        kind,
        bias,
        activation: None,
    }
}

pub(super) fn link(
    innovation: u32,
    source: u32,
    target: u32,
    weight: f64,
    enabled: bool,
) -> LinkGene {
    LinkGene {
        innovation,
        source,
        target,
        weight,
        enabled,
    }
}

pub(super) fn genome(nodes: Vec<NodeGene>, links: Vec<LinkGene>) -> Genome {
    Genome {
        format: FORMAT.into(),
        nodes,
        links,
    }
}

/// One input (0), one output (1), and the link 0→1 (innovation 0).
pub(super) fn minimal() -> Genome {
    genome(
        vec![
            node(0, NodeKind::Input, 0.0),
            node(1, NodeKind::Output, 0.2),
        ],
        vec![link(0, 0, 1, 0.5, true)],
    )
}

pub(super) fn rng(seed: u64) -> Stream {
    stream(seed, Purpose::Reproduction, &[])
}

/// Fitter parent A and other parent B, aligned by innovation:
///
/// ```text
/// innovation  0  1  2  3  4  5
/// A           x  x  x     x  x      (2 disabled)
/// B           x  x     x
/// ```
/// Matching 0, 1; disjoint 2 (A), 3 (B); excess 4, 5 (A).
pub(super) fn parents() -> (Genome, Genome) {
    let a = genome(
        vec![
            node(0, NodeKind::Input, 0.0),
            node(1, NodeKind::Output, 0.1),
            node(2, NodeKind::Hidden, 0.2),
            node(3, NodeKind::Hidden, 0.3),
        ],
        vec![
            link(0, 0, 1, 1.0, true),
            link(1, 0, 2, 2.0, true),
            link(2, 2, 1, 3.0, false),
            link(4, 0, 3, 4.0, true),
            link(5, 3, 1, 5.0, true),
        ],
    );
    let b = genome(
        vec![
            node(0, NodeKind::Input, 0.0),
            node(1, NodeKind::Output, -0.1),
            node(2, NodeKind::Hidden, -0.2),
            node(4, NodeKind::Hidden, -0.4),
        ],
        vec![
            link(0, 0, 1, -1.0, true),
            link(1, 0, 2, -2.0, true),
            link(3, 0, 4, -3.0, true),
        ],
    );
    (a, b)
}
