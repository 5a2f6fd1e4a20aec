//! The files of a generation directory other than traces (`population.parquet`,
//! `genomes.parquet`, `champion.json`, `post-evaluation.parquet`, and for a treatment with
//! a measure `characterisations.parquet`, `distances.parquet`, `archive.parquet`), their
//! schemas, and the writer of every run artefact table.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, ListBuilder};
use arrow_array::{ArrayRef, Float64Array, RecordBatch, StringArray, UInt32Array};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde_json::json;

use super::combine::{Combine, Decision};
use super::generation::PostEvaluation;
use super::neat::{GenomeId, SpeciesId};
use super::spec::RunSpec;
use super::{EvolveError, RunState, io_err, stage};
use crate::characterise::io::{CharMeta, CharWriter, SourceInfo};
use crate::characterise::{Characterisation, DistanceKind, ExternalMeasure, Measure};
use crate::controller::genome::Genome;
use crate::trace::{AtomicFile, created_by};

/// Writer properties of run artefacts other than traces.
pub(crate) fn props(kv: Vec<KeyValue>) -> WriterProperties {
    WriterProperties::builder()
        .set_created_by(created_by())
        .set_compression(Compression::ZSTD(
            ZstdLevel::try_new(3).expect("zstd level"),
        ))
        .set_key_value_metadata(Some(kv))
        .build()
}

/// Writes one record batch as a Parquet file (atomically), with `metadata` under
/// `swarmtrace.<kind>`.
pub(super) fn write_table(
    path: &Path,
    kind: &str,
    schema: SchemaRef,
    cols: Vec<ArrayRef>,
    metadata: serde_json::Value,
) -> Result<(), EvolveError> {
    let (file, handle) = AtomicFile::create(path).map_err(stage)?;
    let kv = vec![KeyValue::new(
        format!("swarmtrace.{kind}"),
        metadata.to_string(),
    )];
    let rb = RecordBatch::try_new(schema.clone(), cols).map_err(stage)?;
    let mut w = ArrowWriter::try_new(handle, schema, Some(props(kv))).map_err(stage)?;
    w.write(&rb).map_err(stage)?;
    let handle: File = w.into_inner().map_err(stage)?;
    handle.sync_all().map_err(io_err(path))?;
    drop(handle);
    file.commit().map_err(stage)
}

fn list_f64(values: &[Vec<f64>]) -> ArrayRef {
    let mut b = ListBuilder::new(Float64Builder::new()).with_field(Arc::new(Field::new(
        "item",
        DataType::Float64,
        false,
    )));
    for v in values {
        b.values().append_slice(v);
        b.append(true);
    }
    Arc::new(b.finish())
}

/// Schema of `population.parquet` of the blend, fitness-only and random treatments.
pub fn population_schema() -> Schema {
    population_schema_for(&Combine::Blend)
}

/// Schema of `population.parquet` of a treatment combining by `combine`: that of
/// [`population_schema`], with `criterion` (PMCNS, the progressive blend) or `front`,
/// `crowding` and, with the genotypic objective, `diversity` (NSGA-II, whose `species` is
/// null for an individual its selection did not keep) after `score`.
pub fn population_schema_for(combine: &Combine) -> Schema {
    let nsga2 = matches!(combine, Combine::Nsga2(_));
    let mut fields = vec![
        Field::new("generation", DataType::UInt32, false),
        Field::new("genome_id", DataType::UInt32, false),
        Field::new("origin", DataType::Utf8, true),
        Field::new("parent", DataType::UInt32, true),
        Field::new("mate", DataType::UInt32, true),
        Field::new("species", DataType::UInt32, nsga2),
        Field::new(
            "fitness_sims",
            DataType::List(Arc::new(Field::new("item", DataType::Float64, false))),
            false,
        ),
        Field::new("fitness", DataType::Float64, false),
        Field::new("novelty", DataType::Float64, true),
        Field::new("score", DataType::Float64, false),
    ];
    match combine {
        Combine::Pmcns(_) | Combine::ProgressiveBlend(_) => {
            fields.push(Field::new("criterion", DataType::Float64, false));
        }
        Combine::Nsga2(p) => {
            fields.push(Field::new("front", DataType::UInt32, false));
            fields.push(Field::new("crowding", DataType::Float64, false));
            if p.diversity.is_some() {
                fields.push(Field::new("diversity", DataType::Float64, false));
            }
        }
        Combine::Blend | Combine::Random => {}
    }
    Schema::new(fields)
}

/// Schema of `genomes.parquet`.
pub fn genomes_schema() -> Schema {
    Schema::new(vec![
        Field::new("genome_id", DataType::UInt32, false),
        Field::new("genome", DataType::Utf8, false),
    ])
}

/// Schema of `archive.parquet`.
pub fn archive_schema() -> Schema {
    Schema::new(vec![
        Field::new("position", DataType::UInt32, false),
        Field::new("genome_id", DataType::UInt32, false),
        Field::new("joined", DataType::UInt32, false),
    ])
}

/// Schema of `post-evaluation.parquet`.
pub fn post_schema() -> Schema {
    Schema::new(vec![
        Field::new("generation", DataType::UInt32, false),
        Field::new("genome_id", DataType::UInt32, false),
        Field::new(
            "fitness_sims",
            DataType::List(Arc::new(Field::new("item", DataType::Float64, false))),
            false,
        ),
        Field::new("harmonic_mean", DataType::Float64, false),
        Field::new("arithmetic_mean", DataType::Float64, false),
    ])
}

/// Everything a generation's tables are made of.
pub(super) struct GenerationTables<'a> {
    /// The run.
    pub spec: &'a RunSpec,
    /// The generation.
    pub g: u32,
    /// The run's state: the evaluated population with its lineage, and the archive
    /// after the update.
    pub state: &'a RunState,
    /// Its ids and genomes, in order.
    pub population: &'a [(GenomeId, &'a Genome)],
    /// The champion's index.
    pub best: usize,
    /// Per individual, its fitness in each simulation.
    pub fitness_sims: &'a [Vec<f64>],
    /// Per individual, the harmonic mean of those.
    pub fitness: &'a [f64],
    /// Per individual, its novelty (with a measure).
    pub novelty: Option<&'a [f64]>,
    /// What the combination decided: per individual the score selection used, and the
    /// columns that recompute it.
    pub decision: &'a Decision,
    /// Per individual, its species (`None`: not kept by NSGA-II's selection).
    pub species: &'a [Option<SpeciesId>],
    /// The champion's post-evaluation.
    pub post: &'a PostEvaluation,
    /// Per individual, its characterisation (empty for fitness-only).
    pub chars: &'a [Characterisation],
    /// The distance matrix (with a measure).
    pub matrix: Option<&'a [f64]>,
    /// The archive's members before the update (the matrix's last columns).
    pub archive_before: &'a [GenomeId],
}

impl GenerationTables<'_> {
    fn ids(&self) -> UInt32Array {
        UInt32Array::from(
            self.population
                .iter()
                .map(|(id, _)| id.0)
                .collect::<Vec<_>>(),
        )
    }

    /// The metadata of `population.parquet`, `genomes.parquet` and the
    /// characterisations' source.
    fn meta(&self) -> serde_json::Value {
        let tr = &self.spec.treatment;
        let (name, params) = match (&tr.measure, &tr.external) {
            (Some(m), _) => (Some(m.name()), Some(m.params_json())),
            (None, Some(x)) => (Some(ExternalMeasure::NAME), Some(x.params_json())),
            (None, None) => (None, None),
        };
        let mut v = json!({
            "experiment": self.spec.experiment, "treatment": tr.name,
            "run": self.spec.run, "generation": self.g, "task": self.spec.task.name(),
            "software": created_by(),
            "measure": name, "params": params,
        });
        // The blend's files keep their bytes: its combination is not written.
        if !tr.combine.is_blend() {
            v["combine"] = serde_json::to_value(tr.combine).expect("combine serialises");
        }
        v
    }
}

/// Writes the generation's tables into `tmp` (the directory of generation `name`).
pub(super) fn write_generation(
    t: &GenerationTables<'_>,
    tmp: &Path,
    name: &str,
) -> Result<(), EvolveError> {
    write_population(t, tmp)?;
    write_table(
        &tmp.join("genomes.parquet"),
        "genomes",
        Arc::new(genomes_schema()),
        vec![
            Arc::new(t.ids()),
            Arc::new(StringArray::from(
                t.population
                    .iter()
                    .map(|(_, g)| g.to_json())
                    .collect::<Vec<_>>(),
            )),
        ],
        t.meta(),
    )?;
    write_champion(&tmp.join("champion.json"), t.population[t.best].1)?;
    write_table(
        &tmp.join("post-evaluation.parquet"),
        "post-evaluation",
        Arc::new(post_schema()),
        vec![
            Arc::new(UInt32Array::from(vec![t.g])),
            Arc::new(UInt32Array::from(vec![t.population[t.best].0.0])),
            list_f64(&t.post.fitness_sims),
            Arc::new(Float64Array::from(vec![t.post.harmonic_mean])),
            Arc::new(Float64Array::from(vec![t.post.arithmetic_mean])),
        ],
        json!({"generation": t.g, "condition_seeds": t.post.conditions, "software": created_by()}),
    )?;
    if let (Some(kind), Some(d)) = (t.spec.treatment.distance(), t.matrix) {
        let path = tmp.join("characterisations.parquet");
        match (&t.spec.treatment.measure, &t.spec.treatment.external) {
            (Some(m), _) => write_characterisations(t, m, &path, name)?,
            (None, Some(x)) => write_external_characterisations(t, x, &path, name)?,
            (None, None) => unreachable!("a distance without a measure"),
        }
        write_distances(t, kind, d, &tmp.join("distances.parquet"))?;
        write_archive(t, &tmp.join("archive.parquet"))?;
    }
    Ok(())
}

/// `population.parquet`: per individual its lineage, species, fitness, novelty, score,
/// and what the combination decided ([`population_schema_for`]).
fn write_population(t: &GenerationTables<'_>, tmp: &Path) -> Result<(), EvolveError> {
    let n = t.population.len();
    let members = &t.state.population;
    let combine = &t.spec.treatment.combine;
    let species: UInt32Array = if matches!(combine, Combine::Nsga2(_)) {
        t.species.iter().map(|s| s.map(|s| s.0)).collect()
    } else {
        UInt32Array::from(
            t.species
                .iter()
                .map(|s| s.map_or(0, |s| s.0))
                .collect::<Vec<_>>(),
        )
    };
    let mut cols: Vec<ArrayRef> = vec![
        Arc::new(UInt32Array::from(vec![t.g; n])),
        Arc::new(t.ids()),
        Arc::new(StringArray::from(
            members
                .iter()
                .map(|m| m.origin.map(|o| format!("{o:?}").to_lowercase()))
                .collect::<Vec<_>>(),
        )),
        Arc::new(UInt32Array::from(
            members
                .iter()
                .map(|m| m.parent.map(|p| p.0))
                .collect::<Vec<_>>(),
        )),
        Arc::new(UInt32Array::from(
            members
                .iter()
                .map(|m| m.mate.map(|p| p.0))
                .collect::<Vec<_>>(),
        )),
        Arc::new(species),
        list_f64(t.fitness_sims),
        Arc::new(Float64Array::from(t.fitness.to_vec())),
        Arc::new(Float64Array::from(
            (0..n).map(|i| t.novelty.map(|v| v[i])).collect::<Vec<_>>(),
        )),
        Arc::new(Float64Array::from(t.decision.score.to_vec())),
    ];
    if let Some(c) = t.decision.criterion {
        cols.push(Arc::new(Float64Array::from(vec![c; n])));
    }
    if let Some(r) = &t.decision.nsga2 {
        cols.push(Arc::new(UInt32Array::from(r.front.clone())));
        cols.push(Arc::new(Float64Array::from(r.crowding.clone())));
        if let Some(d) = &r.diversity {
            cols.push(Arc::new(Float64Array::from(d.clone())));
        }
    }
    write_table(
        &tmp.join("population.parquet"),
        "population",
        Arc::new(population_schema_for(combine)),
        cols,
        t.meta(),
    )
}

/// `champion.json`: the champion's genome.
fn write_champion(p: &Path, genome: &Genome) -> Result<(), EvolveError> {
    use std::io::Write;
    let mut f = File::create(p).map_err(io_err(p))?;
    f.write_all(genome.to_json().as_bytes())
        .map_err(io_err(p))?;
    f.write_all(b"\n").map_err(io_err(p))
}

/// `characterisations.parquet`: each individual's characterisation by `m`.
fn write_characterisations(
    t: &GenerationTables<'_>,
    m: &Measure,
    path: &Path,
    name: &str,
) -> Result<(), EvolveError> {
    let task = t.spec.task;
    let mut w = CharWriter::create(path, m, m.vector_len(task)).map_err(stage)?;
    for ((id, _), c) in t.population.iter().zip(t.chars) {
        w.push(id.0, c).map_err(stage)?;
    }
    w.finish(CharMeta {
        measure: (*m).into(),
        distance: m.distance(),
        task,
        elements: m
            .element_names(task)
            .iter()
            .map(|s| s.to_string())
            .collect(),
        length: m.vector_len(task),
        bits_per_robot_step: m.bits_per_robot_step(task),
        individuals: Vec::new(),
        software: created_by(),
        source: SourceInfo {
            file: format!("{name}/traces (in memory)"),
            blake3: String::new(),
            metadata: t.meta(),
        },
    })
    .map_err(stage)?;
    Ok(())
}

/// `characterisations.parquet` of an external measure: each individual's characterisation
/// as its program wrote it (checked, in population order).
fn write_external_characterisations(
    t: &GenerationTables<'_>,
    x: &ExternalMeasure,
    path: &Path,
    name: &str,
) -> Result<(), EvolveError> {
    let ids: Vec<u32> = t.population.iter().map(|(id, _)| id.0).collect();
    let source = SourceInfo {
        file: format!("{name}/traces (in memory, handed to the program)"),
        blake3: String::new(),
        metadata: t.meta(),
    };
    write_external_chars(path, x, t.spec.task, &ids, t.chars, source)
}

/// Writes the characterisation file of an external measure `x` at `path`: `chars[i]` of
/// individual `ids[i]`, from the traces `source` describes (the run's generations, and
/// `recharacterise` of its kept traces).
pub fn write_external_chars(
    path: &Path,
    x: &ExternalMeasure,
    task: crate::model::task::Task,
    ids: &[u32],
    chars: &[Characterisation],
    source: SourceInfo,
) -> Result<(), EvolveError> {
    crate::characterise::io::write_external(path, x, task, ids, chars, source)
        .map(drop)
        .map_err(stage)
}

/// `distances.parquet`: the matrix of the population against population ∪ archive (the
/// archive as it was before the update), one row per cell.
fn write_distances(
    t: &GenerationTables<'_>,
    kind: DistanceKind,
    d: &[f64],
    path: &Path,
) -> Result<(), EvolveError> {
    let n = t.population.len();
    let cols = n + t.archive_before.len();
    let col_ids: Vec<u32> = t
        .population
        .iter()
        .map(|(id, _)| id.0)
        .chain(t.archive_before.iter().map(|id| id.0))
        .collect();
    write_table(
        path,
        "distances",
        Arc::new(crate::distance::batch::distances_schema()),
        vec![
            Arc::new(UInt32Array::from(
                (0..n * cols).map(|c| (c / cols) as u32).collect::<Vec<_>>(),
            )),
            Arc::new(UInt32Array::from(
                (0..n * cols).map(|c| (c % cols) as u32).collect::<Vec<_>>(),
            )),
            Arc::new(Float64Array::from(d.to_vec())),
        ],
        json!({
            "distance": kind.name(), "rows": n, "cols": cols,
            "row_individuals": &col_ids[..n], "col_individuals": col_ids,
            "generation": t.g, "software": created_by(),
        }),
    )
}

/// `archive.parquet`: the archive after the update, in archive order.
fn write_archive(t: &GenerationTables<'_>, path: &Path) -> Result<(), EvolveError> {
    let am = t.state.archive.members();
    write_table(
        path,
        "archive",
        Arc::new(archive_schema()),
        vec![
            Arc::new(UInt32Array::from((0..am.len() as u32).collect::<Vec<_>>())),
            Arc::new(UInt32Array::from(
                am.iter().map(|m| m.id.0).collect::<Vec<_>>(),
            )),
            Arc::new(UInt32Array::from(
                am.iter().map(|m| m.generation).collect::<Vec<_>>(),
            )),
        ],
        json!({"generation": t.g, "after_update": true, "software": created_by()}),
    )
}
