//! The file's schema against the trace schema of its task, and its provenance metadata
//! (`swarmtrace` and `swarmtrace.fitness`): the shape of the row groups, the condition
//! seeds from the seed, the setting, the genome hashes and the recorded fitness, gathered
//! in the [`Plan`] the rows are checked against.

use std::path::Path;

use parquet::arrow::arrow_reader::ArrowReaderMetadata;

use super::report::{AuditOptions, Finding, Sink};
use crate::model::task::Task;
use crate::sim::simulate::FITNESS_KEY;
use crate::trace::{META_KEY, TraceReader, schema};

/// Checks the file's Arrow schema against the trace schema of its task, field by field
/// (names, order, types, nullability, `role`/`min`/`max` metadata).
pub(super) fn check_schema(
    meta: &ArrowReaderMetadata,
    task: Task,
    file: &str,
    sink: &mut Sink,
) -> bool {
    let found = meta.schema();
    let expected = schema(task);
    let mut ok = true;
    let mut bad = |column: &str, message: String| {
        ok = false;
        sink.push(Finding {
            file: file.to_string(),
            row_group: None,
            row: None,
            file_row: None,
            column: Some(column.to_string()),
            message,
        });
    };
    if found.fields().len() != expected.fields().len() {
        let extra: Vec<&str> = found
            .fields()
            .iter()
            .map(|f| f.name().as_str())
            .filter(|n| expected.field_with_name(n).is_err())
            .collect();
        bad(
            extra.first().copied().unwrap_or("?"),
            format!(
                "the file has {} columns, the {} trace schema {} (unexpected: {extra:?})",
                found.fields().len(),
                task.name(),
                expected.fields().len()
            ),
        );
        return false;
    }
    for (g, f) in found.fields().iter().zip(expected.fields()) {
        if g.name() != f.name() {
            bad(
                g.name(),
                format!("column `{}` where the schema has `{}`", g.name(), f.name()),
            );
            continue;
        }
        if g.data_type() != f.data_type() || g.is_nullable() != f.is_nullable() {
            bad(
                g.name(),
                format!(
                    "type {} (nullable {}), expected {} (nullable {})",
                    g.data_type(),
                    g.is_nullable(),
                    f.data_type(),
                    f.is_nullable()
                ),
            );
        }
        for key in ["role", "min", "max"] {
            let (want, got) = (f.metadata().get(key), g.metadata().get(key));
            let same = match (want, got) {
                (Some(a), Some(b)) if key == "role" => a == b,
                (Some(a), Some(b)) => a.parse::<f64>().ok() == b.parse::<f64>().ok(),
                (None, None) => true,
                _ => false,
            };
            if !same {
                bad(
                    g.name(),
                    format!("field metadata `{key}` is {got:?}, the schema says {want:?}"),
                );
            }
        }
    }
    ok
}

/// What the file metadata says the row groups must hold.
pub(super) struct Plan {
    /// Simulations per individual.
    pub(super) sims: usize,
    /// Steps per simulation.
    pub(super) steps: usize,
    /// Robots per step.
    pub(super) robots: usize,
    /// The individuals' ids, in row group order.
    pub(super) individuals: Vec<u32>,
    /// The condition seeds.
    pub(super) condition_seeds: Vec<u64>,
    /// Whether `condition_seeds` holds one seed per row group (per-individual
    /// conditions) rather than one per simulation index.
    pub(super) per_individual: bool,
    /// The genome hash of each individual.
    pub(super) genome_hashes: Vec<String>,
    /// The recorded fitness of each row group.
    pub(super) fitness: Vec<f64>,
    /// `simulate` traces carry their genomes in the file metadata.
    pub(super) inline_genomes: bool,
    /// The simulation setting recorded in the metadata.
    pub(super) setting: crate::model::setting::Setting,
}

impl Plan {
    /// The condition seed of row group `rg`.
    pub(super) fn condition_seed(&self, rg: usize) -> Option<u64> {
        crate::trace::row_group_seed(&self.condition_seeds, self.per_individual, rg, self.sims)
    }

    /// Whether the genomes are loaded: for `--replay`, or to check their hashes where
    /// they are at hand.
    pub(super) fn genomes_needed(&self, opts: &AuditOptions, path: &Path) -> bool {
        // The genome hashes are always checked where the genomes are at hand.
        opts.replay
            || self.inline_genomes
            || path
                .parent()
                .is_some_and(|d| d.join("genomes.parquet").exists())
    }
}

/// Checks the provenance metadata of the trace `path` and returns the plan of its row
/// groups, or `None` when structural problems leave nothing to check rows against.
pub(super) fn check_metadata(
    reader: &TraceReader,
    meta: &ArrowReaderMetadata,
    path: &Path,
    sink: &mut Sink,
) -> Option<Plan> {
    let md = reader.metadata();
    let task = reader.task();
    let mut bad = MetaFindings {
        file: path.display().to_string(),
        ok: true,
        sink,
    };
    let uint = |key: &str| md.get(key).and_then(serde_json::Value::as_u64);
    let sims = uint("sims").unwrap_or(0) as usize;
    let steps = uint("steps").unwrap_or(0) as usize;
    let robots = uint("robots").unwrap_or(0) as usize;
    if sims == 0 {
        bad.key("sims", "missing or zero".into());
    }
    if steps == 0 {
        bad.key("steps", "missing or zero".into());
    }
    if robots != task.robots() {
        bad.key(
            "robots",
            format!("{robots}, the {} task has {}", task.name(), task.robots()),
        );
    }
    let individuals = read_individuals(md, &mut bad);
    let (condition_seeds, per_individual) = read_conditions(md, sims, individuals.len(), &mut bad);
    check_condition_seeds(
        md,
        task,
        sims,
        &individuals,
        &condition_seeds,
        per_individual,
        &mut bad,
    );
    let setting = crate::model::setting::Setting::from_metadata(md).unwrap_or_else(|e| {
        bad.key("params", e);
        crate::model::setting::Setting::default()
    });
    let genome_hashes = read_genome_hashes(md, individuals.len(), &mut bad);
    let n_rg = meta.metadata().num_row_groups();
    if n_rg != individuals.len() * sims {
        bad.key(
            "sims",
            format!(
                "the file has {n_rg} row groups, {} individuals × {sims} simulations expected",
                individuals.len()
            ),
        );
    }
    let fitness = read_fitness(meta, n_rg, &mut bad);
    let plan = Plan {
        setting,
        sims,
        steps,
        robots: task.robots(),
        individuals,
        condition_seeds,
        per_individual,
        genome_hashes,
        fitness,
        inline_genomes: md.get("genomes").is_some(),
    };
    // Structural problems leave nothing to check rows against.
    (bad.ok || (sims > 0 && steps > 0 && robots == task.robots())).then_some(plan)
}

/// The findings of the file metadata, and whether there were none.
struct MetaFindings<'s, 'a> {
    file: String,
    ok: bool,
    sink: &'s mut Sink<'a>,
}

impl MetaFindings<'_, '_> {
    /// A problem with the file metadata entry `column`.
    fn column(&mut self, column: String, message: String) {
        self.ok = false;
        self.sink.push(Finding {
            file: self.file.clone(),
            row_group: None,
            row: None,
            file_row: None,
            column: Some(column),
            message,
        });
    }

    /// A problem with `key` of the provenance metadata.
    fn key(&mut self, key: &str, message: String) {
        self.column(format!("{META_KEY}.{key}"), message);
    }
}

/// The individuals' ids (one individual, 0, when the key is absent).
fn read_individuals(md: &serde_json::Value, bad: &mut MetaFindings) -> Vec<u32> {
    match md.get("individuals") {
        None => vec![0],
        Some(v) => match serde_json::from_value(v.clone()) {
            Ok(v) => v,
            Err(e) => {
                bad.key("individuals", format!("not a list of ids: {e}"));
                Vec::new()
            }
        },
    }
}

/// The condition seeds and whether they are per individual, their count checked against
/// `sims` simulations of `individuals` individuals.
fn read_conditions(
    md: &serde_json::Value,
    sims: usize,
    individuals: usize,
    bad: &mut MetaFindings,
) -> (Vec<u64>, bool) {
    let condition_seeds: Vec<u64> = serde_json::from_value(md["condition_seeds"].clone())
        .unwrap_or_else(|e| {
            bad.key("condition_seeds", format!("missing or malformed: {e}"));
            Vec::new()
        });
    let per_individual = match md.get("conditions") {
        None => false,
        Some(v) if v.as_str() == Some(crate::trace::PER_INDIVIDUAL) => true,
        Some(v) => {
            bad.key(
                "conditions",
                format!(
                    "{v}: expected \"{}\" or no key",
                    crate::trace::PER_INDIVIDUAL
                ),
            );
            false
        }
    };
    if per_individual {
        if condition_seeds.len() != sims * individuals {
            bad.key(
                "condition_seeds",
                format!(
                    "{} seeds for {} individuals × {sims} simulations of their own",
                    condition_seeds.len(),
                    individuals
                ),
            );
        }
    } else if condition_seeds.len() != sims {
        bad.key(
            "condition_seeds",
            format!("{} seeds for {sims} simulations", condition_seeds.len()),
        );
    }
    (condition_seeds, per_individual)
}

/// The condition seeds follow from the seed (the first that does not is reported).
fn check_condition_seeds(
    md: &serde_json::Value,
    task: Task,
    sims: usize,
    individuals: &[u32],
    condition_seeds: &[u64],
    per_individual: bool,
    bad: &mut MetaFindings,
) {
    let uint = |key: &str| md.get(key).and_then(serde_json::Value::as_u64);
    let Some(seed) = uint("seed") else {
        return;
    };
    let what = md["what"].as_str();
    for (j, &s) in condition_seeds.iter().enumerate() {
        // Per-individual seeds are listed by row group: individual j / sims,
        // simulation j % sims.
        let k = if per_individual { j % sims.max(1) } else { j };
        let expected = match what {
            None => Some(crate::sim::simulate::condition_seed(seed, k as u32)),
            Some("population") => match (uint("run"), uint("generation")) {
                (Some(r), Some(g)) if per_individual => {
                    individuals.get(j / sims.max(1)).map(|&id| {
                        crate::model::conditions::individual_condition(
                            seed, task, r as u32, g as u32, k as u32, id,
                        )
                    })
                }
                (Some(r), Some(g)) => Some(crate::model::conditions::generation_condition(
                    seed, task, r as u32, g as u32, k as u32,
                )),
                _ => None,
            },
            Some("post-evaluation") => Some(crate::model::conditions::post_condition(
                seed, task, k as u32,
            )),
            Some(_) => None,
        };
        if let Some(e) = expected
            && e != s
        {
            bad.key(
                "condition_seeds",
                format!("seed {j} is {s}, the seed {seed} gives {e}"),
            );
            break;
        }
    }
}

/// The genome hashes, one per individual.
fn read_genome_hashes(
    md: &serde_json::Value,
    individuals: usize,
    bad: &mut MetaFindings,
) -> Vec<String> {
    let genome_hashes: Vec<String> = serde_json::from_value(md["genome_hashes"].clone())
        .unwrap_or_else(|e| {
            bad.key("genome_hashes", format!("missing or malformed: {e}"));
            Vec::new()
        });
    if genome_hashes.len() != individuals {
        bad.key(
            "genome_hashes",
            format!(
                "{} hashes for {} individuals",
                genome_hashes.len(),
                individuals
            ),
        );
    }
    genome_hashes
}

/// The recorded fitness (`swarmtrace.fitness`), one value per row group of the `n_rg`
/// (none when the entry is missing or malformed).
fn read_fitness(meta: &ArrowReaderMetadata, n_rg: usize, bad: &mut MetaFindings) -> Vec<f64> {
    let kv = meta.metadata().file_metadata().key_value_metadata();
    match kv
        .and_then(|kv| kv.iter().find(|k| k.key == FITNESS_KEY))
        .and_then(|k| k.value.as_deref())
    {
        None => {
            bad.column(FITNESS_KEY.into(), "missing file metadata entry".into());
            Vec::new()
        }
        Some(text) => match serde_json::from_str::<Vec<f64>>(text) {
            Ok(v) if v.len() == n_rg => v,
            Ok(v) => {
                bad.column(
                    FITNESS_KEY.into(),
                    format!("{} values for {n_rg} row groups", v.len()),
                );
                Vec::new()
            }
            Err(e) => {
                bad.column(FITNESS_KEY.into(), format!("not a list of numbers: {e}"));
                Vec::new()
            }
        },
    }
}
