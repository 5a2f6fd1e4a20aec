//! `swarmtrace export genome`: a genome as portable JSON (the genome itself plus its
//! network, nodes named by sensor and effector, links classified) or as a Graphviz DOT
//! graph of its network.
//!
//! Link classes follow the network's evaluation rule (crate::controller::network): taking the
//! enabled links in innovation order, a link is *recurrent* when it is a self link or
//! would close a directed cycle among the feed-forward links accepted before it (it reads
//! its source's previous activation); the others are *feed-forward*; disabled links are
//! not expressed. The classification is recomputed here from the genome.

use std::collections::BTreeMap;
use std::fmt::Write;

use serde_json::json;

use crate::controller::genome::{Genome, NodeKind};
use crate::model::task::{EFFECTOR_NAMES, Task};

/// How a link of a genome is expressed in its network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkClass {
    /// Read in the same network update.
    FeedForward,
    /// A self link or one closing a cycle: reads the previous update's activation.
    Recurrent,
    /// Not expressed.
    Disabled,
}

impl LinkClass {
    /// `feed-forward`, `recurrent` or `disabled`.
    pub fn name(self) -> &'static str {
        match self {
            LinkClass::FeedForward => "feed-forward",
            LinkClass::Recurrent => "recurrent",
            LinkClass::Disabled => "disabled",
        }
    }
}

/// The class of every link of `g`, in the order of `g.links`.
pub fn classify_links(g: &Genome) -> Vec<LinkClass> {
    let mut order: Vec<usize> = (0..g.links.len()).filter(|&i| g.links[i].enabled).collect();
    order.sort_by_key(|&i| g.links[i].innovation);
    let mut succ: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    let mut out = vec![LinkClass::Disabled; g.links.len()];
    for i in order {
        let (s, t) = (g.links[i].source, g.links[i].target);
        if s == t || reaches(&succ, t, s) {
            out[i] = LinkClass::Recurrent;
        } else {
            succ.entry(s).or_default().push(t);
            out[i] = LinkClass::FeedForward;
        }
    }
    out
}

fn reaches(succ: &BTreeMap<u32, Vec<u32>>, from: u32, to: u32) -> bool {
    let mut stack = vec![from];
    let mut seen = std::collections::BTreeSet::new();
    while let Some(n) = stack.pop() {
        if n == to {
            return true;
        }
        if seen.insert(n) {
            stack.extend(succ.get(&n).into_iter().flatten());
        }
    }
    false
}

/// The task whose sensors match the genome's inputs.
pub fn task_of(g: &Genome) -> Option<Task> {
    Task::ALL.into_iter().find(|t| t.n_inputs() == g.n_inputs())
}

/// The name of node `id`: its sensor (inputs), effector (outputs) or `h<id>` (hidden).
pub fn node_name(g: &Genome, task: Task, id: u32) -> String {
    let n_in = task.n_inputs() as u32;
    match g.nodes.iter().find(|n| n.id == id).map(|n| n.kind) {
        Some(NodeKind::Input) => task.sensor_names()[id as usize].to_string(),
        Some(NodeKind::Output) => EFFECTOR_NAMES[(id - n_in) as usize].to_string(),
        _ => format!("h{id}"),
    }
}

/// The portable JSON export: `{"format": "swarmtrace-genome-export/1", "task", "hash",
/// "genome": <the genome, loadable as is>, "network": {"nodes": [...], "links": [...]},
/// "counts": {...}}`, nodes with their names, links with their class.
pub fn to_json(g: &Genome, task: Task) -> String {
    let classes = classify_links(g);
    let nodes: Vec<_> = g
        .nodes
        .iter()
        .map(|n| {
            json!({"id": n.id, "kind": n.kind, "name": node_name(g, task, n.id), "bias": n.bias})
        })
        .collect();
    let links: Vec<_> = g
        .links
        .iter()
        .zip(&classes)
        .map(|(l, c)| {
            json!({
                "innovation": l.innovation, "source": l.source, "target": l.target,
                "source_name": node_name(g, task, l.source), "target_name": node_name(g, task, l.target),
                "weight": l.weight, "enabled": l.enabled, "class": c.name(),
            })
        })
        .collect();
    let count = |k: NodeKind| g.nodes.iter().filter(|n| n.kind == k).count();
    let v = json!({
        "format": "swarmtrace-genome-export/1",
        "task": task.name(),
        "hash": g.hash(),
        "genome": g,
        "network": {"nodes": nodes, "links": links},
        "counts": {
            "inputs": count(NodeKind::Input),
            "hidden": count(NodeKind::Hidden),
            "outputs": count(NodeKind::Output),
            "links": g.links.len(),
            "feed_forward": classes.iter().filter(|&&c| c == LinkClass::FeedForward).count(),
            "recurrent": classes.iter().filter(|&&c| c == LinkClass::Recurrent).count(),
            "disabled": classes.iter().filter(|&&c| c == LinkClass::Disabled).count(),
        },
    });
    serde_json::to_string_pretty(&v).expect("export serialises") + "\n"
}

fn dot_str(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}

/// The Graphviz DOT export: inputs, hidden and output nodes in three clusters (inputs
/// and outputs each on one rank), feed-forward links solid, recurrent links dashed and
/// without rank constraint, disabled links omitted (or dotted grey with
/// `show_disabled`). Colour gives the weight's sign (blue positive, vermilion negative),
/// pen width its magnitude; graphs of at most [`MAX_LABELLED_LINKS`] links also print
/// the weight on each link.
pub fn to_dot(g: &Genome, task: Task, show_disabled: bool) -> String {
    let classes = classify_links(g);
    let mut o = String::new();
    let count = |c: LinkClass| classes.iter().filter(|&&x| x == c).count();
    let _ = writeln!(o, "digraph genome {{");
    let _ = writeln!(
        o,
        "  // swarmtrace genome {} (task {}): {} nodes, {} feed-forward, {} recurrent (dashed) and {} disabled links{}",
        g.hash(),
        task.name(),
        g.nodes.len(),
        count(LinkClass::FeedForward),
        count(LinkClass::Recurrent),
        count(LinkClass::Disabled),
        if show_disabled {
            " (dotted)"
        } else {
            " (not drawn)"
        }
    );
    o.push_str("  rankdir=LR;\n  newrank=true;\n  node [fontsize=10, fixedsize=false];\n  edge [arrowsize=0.6];\n");
    for (kind, cluster, label, shape, extra) in [
        (
            NodeKind::Input,
            "cluster_inputs",
            "inputs",
            "box",
            "rank=same; ",
        ),
        (NodeKind::Hidden, "cluster_hidden", "hidden", "circle", ""),
        (
            NodeKind::Output,
            "cluster_outputs",
            "outputs",
            "doublecircle",
            "rank=same; ",
        ),
    ] {
        let nodes: Vec<_> = g.nodes.iter().filter(|n| n.kind == kind).collect();
        if nodes.is_empty() {
            continue;
        }
        let _ = writeln!(
            o,
            "  subgraph {cluster} {{\n    label={}; style=rounded; color=\"#bbbbbb\"; {extra}",
            dot_str(label)
        );
        for n in nodes {
            let name = node_name(g, task, n.id);
            // `\n` is a line break in a DOT label.
            let label = if kind == NodeKind::Input {
                dot_str(&name)
            } else {
                format!(
                    "{}\\nb={:.3}\"",
                    dot_str(&name).trim_end_matches('"'),
                    n.bias
                )
            };
            let _ = writeln!(o, "    n{} [label={label}, shape={shape}];", n.id);
        }
        o.push_str("  }\n");
    }
    // Weights are written on the links of small graphs; beyond, only colour and width
    // (and the tooltip) show them.
    let drawn = classes
        .iter()
        .filter(|&&c| c != LinkClass::Disabled || show_disabled)
        .count();
    let labelled = drawn <= MAX_LABELLED_LINKS;
    for (l, c) in g.links.iter().zip(&classes) {
        let colour = if l.weight < 0.0 { "#D55E00" } else { "#0072B2" };
        let width = 0.5 + 2.5 * l.weight.abs().min(3.0) / 3.0;
        let style = match c {
            LinkClass::FeedForward => String::new(),
            LinkClass::Recurrent => ", style=dashed, constraint=false".into(),
            LinkClass::Disabled if show_disabled => {
                ", style=dotted, constraint=false, color=\"#aaaaaa\"".into()
            }
            LinkClass::Disabled => continue,
        };
        let colour = if *c == LinkClass::Disabled {
            String::new()
        } else {
            format!(", color=\"{colour}\"")
        };
        let label = if labelled {
            format!("label=\"{:.3}\", ", l.weight)
        } else {
            String::new()
        };
        let _ = writeln!(
            o,
            "  n{} -> n{} [{label}penwidth={:.2}{colour}{style}, tooltip=\"innovation {}, weight {}\"];",
            l.source, l.target, width, l.innovation, l.weight
        );
    }
    o.push_str("}\n");
    o
}

/// Graphs with more links than this are drawn without weight labels.
pub const MAX_LABELLED_LINKS: usize = 40;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::genome::{LinkGene, NodeGene};

    fn link(innovation: u32, source: u32, target: u32, enabled: bool) -> LinkGene {
        LinkGene {
            innovation,
            source,
            target,
            weight: if innovation.is_multiple_of(2) {
                0.5
            } else {
                -1.5
            },
            enabled,
        }
    }

    /// Aggregation genome plus hidden nodes 20 and 21: 0→20→17, 20→21→20 (closes a
    /// cycle), 21→21 (self), 17→20 (closes 20→17), disabled 3→21.
    fn genome() -> Genome {
        let mut g = Genome::random(Task::Aggregation, 1);
        g.nodes.push(NodeGene {
            id: 20,
            kind: NodeKind::Hidden,
            bias: 0.1,
            activation: None,
        });
        g.nodes.push(NodeGene {
            id: 21,
            kind: NodeKind::Hidden,
            bias: -0.2,
            activation: None,
        });
        let extra = [
            link(100, 0, 20, true),
            link(101, 20, 17, true),
            link(102, 20, 21, true),
            link(103, 21, 20, true),
            link(104, 21, 21, true),
            link(105, 17, 20, true),
            link(106, 3, 21, false),
        ];
        g.links.extend(extra);
        g.validate(Task::Aggregation, "test").unwrap();
        g
    }

    #[test]
    fn links_closing_cycles_in_innovation_order_are_recurrent() {
        let g = genome();
        let c = classify_links(&g);
        let base = 17 * 3;
        assert!(c[..base].iter().all(|&x| x == LinkClass::FeedForward));
        assert_eq!(
            &c[base..],
            [
                LinkClass::FeedForward,
                LinkClass::FeedForward,
                LinkClass::FeedForward,
                LinkClass::Recurrent,
                LinkClass::Recurrent,
                LinkClass::Recurrent,
                LinkClass::Disabled
            ]
        );
    }

    #[test]
    fn dot_draws_recurrent_links_dashed_and_omits_disabled_ones() {
        let g = genome();
        let d = to_dot(&g, Task::Aggregation, false);
        assert!(d.starts_with("digraph genome {"));
        assert!(
            d.contains("subgraph cluster_inputs")
                && d.contains("subgraph cluster_hidden")
                && d.contains("subgraph cluster_outputs")
        );
        assert!(d.contains("n0 [label=\"s_wall_0\", shape=box]"));
        assert!(d.contains("n17 [label=\"e_left\\nb="));
        assert!(
            d.contains("n21 -> n21 [")
                && d.lines()
                    .find(|l| l.contains("n21 -> n21"))
                    .unwrap()
                    .contains("style=dashed, constraint=false")
        );
        assert!(
            d.lines()
                .find(|l| l.contains("n0 -> n20"))
                .unwrap()
                .contains("color=\"#0072B2\"")
        );
        assert!(!d.contains("n3 -> n21"));
        let d = to_dot(&g, Task::Aggregation, true);
        assert!(
            d.lines()
                .find(|l| l.contains("n3 -> n21"))
                .unwrap()
                .contains("style=dotted")
        );
    }

    #[test]
    fn json_holds_the_loadable_genome_and_the_classes() {
        let g = genome();
        let v: serde_json::Value = serde_json::from_str(&to_json(&g, Task::Aggregation)).unwrap();
        assert_eq!(v["task"], "aggregation");
        assert_eq!(v["counts"]["recurrent"], 3);
        assert_eq!(v["counts"]["hidden"], 2);
        let back: Genome = serde_json::from_value(v["genome"].clone()).unwrap();
        assert_eq!(back, g);
        let l = &v["network"]["links"][17 * 3 + 4];
        assert_eq!(
            (l["class"].as_str(), l["source_name"].as_str()),
            (Some("recurrent"), Some("h21"))
        );
        assert_eq!(v["network"]["nodes"][16]["name"], "s_near");
    }
}
