//! The `neat4j` NEAT flavour end to end (docs/neat4j.md): selected from a pipeline file,
//! a short run reproducible byte for byte, and the default flavour's run directory
//! unchanged from before the flavour existed (pinned from main's build).

use std::path::Path;

use swarmtrace::controller::genome::{Activation, Genome, NodeKind};
use swarmtrace::evolve::neat::Flavour;
use swarmtrace::evolve::{self, Quiet};
use swarmtrace::experiment::pipeline::Pipeline;

mod common;
use common::Tmp;
use swarmtrace::model::task::Task;

/// The pipeline the pinned main run used, with `extra` appended to its `[neat]` table.
fn pipeline(generations: u32, population: u32, extra: &str) -> String {
    format!(
        r#"name = "neat4j-pin"
seed = 5
runs = 1

[tasks.aggregation]
generations = {generations}

[evaluation]
sims = 1
steps = 20
post_sims = 1

[treatments.Fit]
measure = "fitness"

[neat]
population = {population}
{extra}
"#
    )
}

fn b3(path: &Path) -> String {
    blake3::hash(&std::fs::read(path).unwrap())
        .to_hex()
        .to_string()
}

fn run(text: &str, dir: &Path) -> swarmtrace::evolve::spec::RunSpec {
    let spec = Pipeline::parse(text, Path::new("p.toml"))
        .unwrap()
        .run_spec(Task::Aggregation, "Fit", 0)
        .unwrap();
    evolve::run(&spec, dir, false, &mut Quiet).unwrap();
    spec
}

/// Main's build (before the flavour existed) on this pipeline gave this spec hash, this
/// manifest (the hashes of every artefact) and this state.json.
#[test]
fn default_flavour_run_directory_is_unchanged() {
    let t = Tmp::new("default");
    let out = t.0.join("out");
    let spec = run(&pipeline(1, 4, ""), &out);
    assert_eq!(spec.neat.flavour, Flavour::Stanley);
    assert_eq!(
        spec.hash(),
        "2a5f89895d1b4bfbccf5218950ee22d2ce5d459eadb7733392f429be757e21ee"
    );
    let manifest = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert_eq!(
        manifest,
        include_str!("fixtures/neat4j-default-flavour-manifest.json")
    );
    assert_eq!(
        b3(&out.join("state.json")),
        "dd863358c1dcc0f9311a7e2ee9a613cbb14f38b4ec443bd05684753fc9ad1823"
    );
}

#[test]
fn neat4j_run_is_selected_by_the_pipeline_and_reproducible() {
    let text = pipeline(
        3,
        12,
        "flavour = \"neat4j\"\nadd_node_rate = 0.5\n\n[neat.neat4j]\ntournament_size = 3\n",
    );
    let (a, b) = (Tmp::new("a"), Tmp::new("b"));
    let spec = run(&text, &a.0.join("out"));
    assert_eq!(spec.neat.flavour, Flavour::Neat4j);
    assert_eq!(spec.neat.neat4j.tournament_size, 3);
    assert_ne!(
        spec.hash(),
        "2a5f89895d1b4bfbccf5218950ee22d2ce5d459eadb7733392f429be757e21ee"
    );
    run(&text, &b.0.join("out"));
    for f in ["manifest.json", "state.json", "run.json"] {
        assert_eq!(
            std::fs::read(a.0.join("out").join(f)).unwrap(),
            std::fs::read(b.0.join("out").join(f)).unwrap(),
            "{f}"
        );
    }
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.0.join("out/state.json")).unwrap()).unwrap();
    let pop = state["population"].as_array().unwrap();
    assert_eq!(pop.len(), 12);
    let mut tanh = 0;
    for m in pop {
        let g = Genome::from_json(&m["genome"].to_string(), "state").unwrap();
        g.validate(Task::Aggregation, "state").unwrap();
        for n in &g.nodes {
            match n.kind {
                NodeKind::Output => {
                    assert!(matches!(n.activation, Some(Activation::Sigmoid(_))))
                }
                NodeKind::Hidden => {
                    assert_eq!(n.activation, Some(Activation::Tanh));
                    tanh += 1;
                }
                NodeKind::Input => assert_eq!(n.activation, None),
            }
        }
    }
    assert!(
        tanh > 0,
        "add_node_rate 0.5 made no hidden node in 3 generations"
    );
    // A bad neat4j key is refused naming it.
    let e = Pipeline::parse(
        &pipeline(
            1,
            4,
            "flavour = \"neat4j\"\n[neat.neat4j]\nage_penalty = -1.0\n",
        ),
        Path::new("p.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("neat4j.age_penalty"), "{e}");
}
