//! The portable genome format (JSON) and initial-population genomes.
//!
//! ```json
//! {"format": "swarmtrace-genome/1",
//!  "nodes": [{"id": 0, "kind": "input", "bias": 0.0}, ...],
//!  "links": [{"innovation": 0, "source": 0, "target": 17, "weight": 0.31, "enabled": true}, ...]}
//! ```
//!
//! Input nodes carry the task's sensors in order (ids 0..n_in), output nodes `left`,
//! `right`, `halt` (ids n_in..n_in+3); hidden nodes take any other id.
//!
//! A hidden or output node may carry `"activation": {"sigmoid": f}` or
//! `"activation": "tanh"` ([`Activation`], the `neat4j` flavour); without it (every
//! genome of the default flavour, whose JSON is unchanged) the node uses the default
//! sigmoid.

use std::collections::BTreeSet;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::model::task::{N_OUTPUTS, Task};
use crate::rng::{Purpose, stream};

/// Format tag written in every genome file.
pub const FORMAT: &str = "swarmtrace-genome/1";

/// Errors reading or checking a genome.
#[derive(Debug, thiserror::Error)]
pub enum GenomeError {
    /// The genome file could not be read.
    #[error("genome file {path}: {source}")]
    Io {
        /// File at fault.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file is not valid genome JSON.
    #[error("genome file {path}: malformed genome JSON: {message}")]
    Malformed {
        /// File at fault.
        path: String,
        /// What the JSON parser said.
        message: String,
    },
    /// The genome is well-formed but inconsistent, or does not fit the task.
    #[error("genome {source_name}: {what}")]
    Invalid {
        /// File or origin of the genome.
        source_name: String,
        /// What is wrong.
        what: String,
    },
    /// A `random:SEED` spec with a bad seed.
    #[error("genome spec `{0}`: expected FILE.json or random:SEED with SEED an unsigned integer")]
    BadSpec(String),
}

/// The role of a node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeKind {
    /// A sensor value; linear, no bias.
    Input,
    /// A hidden neuron.
    Hidden,
    /// An effector.
    Output,
}

/// The activation function of a hidden or output node other than the default
/// `1/(1+e^(−4.9x))` (the `neat4j` flavour, see `docs/neat4j.md`).
///
/// JSON: `{"sigmoid": f}` or `"tanh"`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// NEAT4J's sigmoid with its own activation factor `f`: `1/(1+e^(f·x))` (so
    /// `f = −4.9` is the default sigmoid; a positive `f` gives a decreasing function).
    Sigmoid(f64),
    /// The hyperbolic tangent (NEAT4J's hidden nodes): −1 below x = −20, 1 above 20,
    /// else `(1−e^(−2x))/(1+e^(−2x))`.
    Tanh,
}

/// What [`Genome::initial_neat4j`] asks its draw for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InitialDraw {
    /// A link weight.
    Weight,
    /// An output node's bias.
    Bias,
    /// An output node's activation factor.
    Factor,
}

/// One node gene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeGene {
    /// Node id, unique in the genome.
    pub id: u32,
    /// Role of the node.
    pub kind: NodeKind,
    /// Bias added before the activation (ignored for inputs).
    pub bias: f64,
    /// The node's own activation function; absent (the default, and not written in the
    /// JSON) means `1/(1+e^(−4.9x))`. Ignored for inputs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub activation: Option<Activation>,
}

/// One link gene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkGene {
    /// Global innovation number of the structural mutation that made this link.
    pub innovation: u32,
    /// Source node id.
    pub source: u32,
    /// Target node id.
    pub target: u32,
    /// Connection weight.
    pub weight: f64,
    /// Disabled links are kept for crossover but not expressed.
    pub enabled: bool,
}

/// A NEAT genome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Genome {
    /// Format tag, [`FORMAT`].
    pub format: String,
    /// Node genes, ordered by id.
    pub nodes: Vec<NodeGene>,
    /// Link genes, ordered by innovation.
    pub links: Vec<LinkGene>,
}

impl Genome {
    /// Number of input nodes.
    pub fn n_inputs(&self) -> usize {
        self.nodes
            .iter()
            .filter(|n| n.kind == NodeKind::Input)
            .count()
    }

    /// Number of output nodes.
    pub fn n_outputs(&self) -> usize {
        self.nodes
            .iter()
            .filter(|n| n.kind == NodeKind::Output)
            .count()
    }

    /// The initial-population genome of `random:SEED`: every input linked to every output,
    /// weights and biases uniform in [−1, 1), drawn from the seed's own stream.
    pub fn random(task: Task, seed: u64) -> Genome {
        let mut rng = stream(seed, Purpose::Genome, &[]);
        Genome::initial(task, &mut || rng.uniform(-1.0, 1.0))
    }

    /// A fully connected input→output genome whose weights and biases come from `draw`
    /// (links first, in innovation order, then the output biases).
    pub fn initial(task: Task, draw: &mut dyn FnMut() -> f64) -> Genome {
        let n_in = task.n_inputs() as u32;
        let mut links = Vec::with_capacity((n_in as usize) * N_OUTPUTS);
        for o in 0..N_OUTPUTS as u32 {
            for i in 0..n_in {
                links.push(LinkGene {
                    innovation: o * n_in + i,
                    source: i,
                    target: n_in + o,
                    weight: draw(),
                    enabled: true,
                });
            }
        }
        let mut nodes: Vec<NodeGene> = (0..n_in)
            .map(|id| NodeGene {
                id,
                kind: NodeKind::Input,
                bias: 0.0,
                activation: None,
            })
            .collect();
        for o in 0..N_OUTPUTS as u32 {
            nodes.push(NodeGene {
                id: n_in + o,
                kind: NodeKind::Output,
                bias: draw(),
                activation: None,
            });
        }
        Genome {
            format: FORMAT.to_string(),
            nodes,
            links,
        }
    }

    /// A NEAT4J initial genome (`NEATPopulation.individualFromTemplate`): every input
    /// linked to every output with a weight `draw(Weight)` (links in innovation order),
    /// then per output node (by id) a bias `draw(Bias)` and a sigmoid activation factor
    /// `draw(Factor)`. NEAT4J draws weights and factors in U[−1, 1) and *subtracts* a
    /// bias in U[0, 1); here biases are added, so `draw(Bias)` should be the negated draw.
    pub fn initial_neat4j(task: Task, draw: &mut dyn FnMut(InitialDraw) -> f64) -> Genome {
        let n_links = task.n_inputs() * N_OUTPUTS;
        let mut drawn = 0;
        let mut g = Genome::initial(task, &mut || {
            drawn += 1;
            if drawn <= n_links {
                draw(InitialDraw::Weight)
            } else {
                0.0
            }
        });
        for n in g.nodes.iter_mut().filter(|n| n.kind == NodeKind::Output) {
            n.bias = draw(InitialDraw::Bias);
            n.activation = Some(Activation::Sigmoid(draw(InitialDraw::Factor)));
        }
        g
    }

    /// Parses genome JSON; `source_name` names the origin in errors.
    pub fn from_json(text: &str, source_name: &str) -> Result<Genome, GenomeError> {
        serde_json::from_str(text).map_err(|e| GenomeError::Malformed {
            path: source_name.to_string(),
            message: e.to_string(),
        })
    }

    /// Reads a genome file.
    pub fn read(path: &Path) -> Result<Genome, GenomeError> {
        let name = path.display().to_string();
        let text = crate::store::read_text(path).map_err(|source| GenomeError::Io {
            path: name.clone(),
            source,
        })?;
        Genome::from_json(&text, &name)
    }

    /// Reads `FILE.json` or makes `random:SEED`, and checks it against the task.
    pub fn load(spec: &str, task: Task) -> Result<Genome, GenomeError> {
        let (g, name) = match spec.strip_prefix("random:") {
            Some(seed) => {
                let seed: u64 = seed
                    .parse()
                    .map_err(|_| GenomeError::BadSpec(spec.into()))?;
                (Genome::random(task, seed), spec.to_string())
            }
            None => (Genome::read(Path::new(spec))?, spec.to_string()),
        };
        g.validate(task, &name)?;
        Ok(g)
    }

    /// The canonical JSON text (compact, fields in declaration order).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("genome serialises")
    }

    /// blake3 hash (hex) of the canonical JSON text.
    pub fn hash(&self) -> String {
        blake3::hash(self.to_json().as_bytes()).to_hex().to_string()
    }

    /// Checks the genome's consistency and that it fits `task`.
    pub fn validate(&self, task: Task, source_name: &str) -> Result<(), GenomeError> {
        let bad = |what: String| GenomeError::Invalid {
            source_name: source_name.to_string(),
            what,
        };
        if self.format != FORMAT {
            return Err(bad(format!(
                "format `{}`, expected `{FORMAT}`",
                self.format
            )));
        }
        let n_in = task.n_inputs();
        if self.n_inputs() != n_in {
            return Err(bad(format!(
                "has {} input nodes but task {task} has {n_in} sensors",
                self.n_inputs()
            )));
        }
        if self.n_outputs() != N_OUTPUTS {
            return Err(bad(format!(
                "has {} output nodes but task {task} has {N_OUTPUTS} effectors",
                self.n_outputs()
            )));
        }
        let mut ids = BTreeSet::new();
        for n in &self.nodes {
            if !ids.insert(n.id) {
                return Err(bad(format!("node id {} appears twice", n.id)));
            }
            if !n.bias.is_finite() {
                return Err(bad(format!("node {} has a non-finite bias", n.id)));
            }
            if let Some(Activation::Sigmoid(f)) = n.activation
                && !f.is_finite()
            {
                return Err(bad(format!(
                    "node {} has a non-finite activation factor",
                    n.id
                )));
            }
            let expected = if (n.id as usize) < n_in {
                NodeKind::Input
            } else if (n.id as usize) < n_in + N_OUTPUTS {
                NodeKind::Output
            } else {
                NodeKind::Hidden
            };
            if n.kind != expected {
                return Err(bad(format!(
                    "node {} is {:?} but ids 0..{n_in} are inputs and {n_in}..{} outputs",
                    n.id,
                    n.kind,
                    n_in + N_OUTPUTS
                )));
            }
        }
        let mut innovations = BTreeSet::new();
        for l in &self.links {
            if !innovations.insert(l.innovation) {
                return Err(bad(format!("innovation {} appears twice", l.innovation)));
            }
            for end in [l.source, l.target] {
                if !ids.contains(&end) {
                    return Err(bad(format!(
                        "link {} refers to missing node {end}",
                        l.innovation
                    )));
                }
            }
            if (l.target as usize) < n_in {
                return Err(bad(format!(
                    "link {} targets input node {}",
                    l.innovation, l.target
                )));
            }
            if !l.weight.is_finite() {
                return Err(bad(format!(
                    "link {} has a non-finite weight",
                    l.innovation
                )));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_genome_is_full_and_reproducible() {
        let g = Genome::random(Task::Aggregation, 3);
        assert_eq!(g.links.len(), 17 * 3);
        assert!(
            g.links
                .iter()
                .all(|l| (-1.0..1.0).contains(&l.weight) && l.enabled)
        );
        assert_eq!(g, Genome::random(Task::Aggregation, 3));
        assert_ne!(g.hash(), Genome::random(Task::Aggregation, 4).hash());
        g.validate(Task::Aggregation, "t").unwrap();
        let back = Genome::from_json(&g.to_json(), "t").unwrap();
        assert_eq!(back, g);
    }

    /// Genomes without activation genes serialise exactly as before the field existed.
    #[test]
    fn default_genome_json_is_unchanged() {
        let g = Genome::random(Task::Aggregation, 3);
        let json = g.to_json();
        assert!(!json.contains("activation"), "{json}");
        assert!(
            json.contains(r#"{"id":17,"kind":"output","bias":"#),
            "{json}"
        );
        let node = NodeGene {
            id: 4,
            kind: NodeKind::Hidden,
            bias: 0.25,
            activation: None,
        };
        assert_eq!(
            serde_json::to_string(&node).unwrap(),
            r#"{"id":4,"kind":"hidden","bias":0.25}"#
        );
    }

    #[test]
    fn neat4j_genome_round_trips() {
        let mut k = 0.0;
        let mut g = Genome::initial_neat4j(Task::Aggregation, &mut |d| {
            k += 1.0;
            match d {
                InitialDraw::Weight => 0.5,
                InitialDraw::Bias => -0.25,
                InitialDraw::Factor => k / 100.0,
            }
        });
        assert!(g.links.iter().all(|l| l.weight == 0.5));
        let outs: Vec<&NodeGene> = g
            .nodes
            .iter()
            .filter(|n| n.kind == NodeKind::Output)
            .collect();
        // Draw order: 51 weights, then bias and factor per output.
        assert_eq!(outs[0].activation, Some(Activation::Sigmoid(0.53)));
        assert_eq!(outs[2].activation, Some(Activation::Sigmoid(0.57)));
        assert!(outs.iter().all(|n| n.bias == -0.25));
        assert!(
            g.nodes
                .iter()
                .filter(|n| n.kind == NodeKind::Input)
                .all(|n| n.activation.is_none() && n.bias == 0.0)
        );
        g.nodes.push(NodeGene {
            id: 20,
            kind: NodeKind::Hidden,
            bias: 0.1,
            activation: Some(Activation::Tanh),
        });
        g.validate(Task::Aggregation, "t").unwrap();
        let json = g.to_json();
        assert!(
            json.contains(
                r#"{"id":17,"kind":"output","bias":-0.25,"activation":{"sigmoid":0.53}}"#
            ),
            "{json}"
        );
        assert!(
            json.contains(r#"{"id":20,"kind":"hidden","bias":0.1,"activation":"tanh"}"#),
            "{json}"
        );
        let back = Genome::from_json(&json, "t").unwrap();
        assert_eq!(back, g);
        assert_eq!(back.hash(), g.hash());
        let mut bad = g.clone();
        bad.nodes[17].activation = Some(Activation::Sigmoid(f64::INFINITY));
        assert!(
            bad.validate(Task::Aggregation, "t")
                .unwrap_err()
                .to_string()
                .contains("activation factor")
        );
    }

    #[test]
    fn genome_for_the_other_task_is_refused() {
        let g = Genome::random(Task::ResourceSharing, 1);
        let e = g
            .validate(Task::Aggregation, "rs.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("rs.json") && e.contains("26 input") && e.contains("17"),
            "{e}"
        );
    }

    #[test]
    fn inconsistent_genomes_are_refused() {
        let mut g = Genome::random(Task::Aggregation, 1);
        g.links[0].target = 99;
        assert!(
            g.validate(Task::Aggregation, "x")
                .unwrap_err()
                .to_string()
                .contains("missing node 99")
        );
        let mut g = Genome::random(Task::Aggregation, 1);
        g.links[1].innovation = g.links[0].innovation;
        assert!(
            g.validate(Task::Aggregation, "x")
                .unwrap_err()
                .to_string()
                .contains("twice")
        );
        let mut g = Genome::random(Task::Aggregation, 1);
        g.links[0].target = 3;
        assert!(
            g.validate(Task::Aggregation, "x")
                .unwrap_err()
                .to_string()
                .contains("targets input")
        );
        assert!(
            Genome::from_json("{\"format\":1}", "f.json")
                .unwrap_err()
                .to_string()
                .contains("f.json")
        );
        assert!(matches!(
            Genome::load("random:x", Task::Aggregation),
            Err(GenomeError::BadSpec(_))
        ));
    }
}
