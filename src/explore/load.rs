//! Reading a run directory for the explorer: its spec (`run.json`), and for every complete
//! generation the population, the archive, the post-evaluation, the stored distance
//! matrix and, where kept, the traces.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::ExploreError;
use crate::characterise::Characterisation;
use crate::evolve::generation_dir;
use crate::evolve::spec::RunSpec;
use crate::report::load::{
    check_generation, f64s, nullable_f64s, nullable_u32s, read_batches, read_post, u32s,
};
use crate::store::layout::RunJson;

/// One individual of a population, as `population.parquet` records it.
#[derive(Clone, Debug, PartialEq)]
pub struct Individual {
    /// Genome id (unique in the run).
    pub id: u32,
    /// Its species (`None`: an individual NSGA-II's selection did not keep).
    pub species: Option<u32>,
    /// Harmonic mean of its simulations' fitness.
    pub fitness: f64,
    /// Its novelty (`None` for fitness-only).
    pub novelty: Option<f64>,
    /// Its NSGA-II front, from 1, and crowding distance within it (infinite at a front's
    /// ends): `combine = "nsga2"` only.
    pub front: Option<(u32, f64)>,
}

/// One complete generation of a run.
#[derive(Clone, Debug)]
pub struct Generation {
    /// Its index.
    pub g: u32,
    /// The population, in file order.
    pub pop: Vec<Individual>,
    /// The post-evaluation of its best: (genome id, harmonic mean).
    pub post: (u32, f64),
    /// The criterion on fitness of PMCNS or the progressive blend, when the run has one.
    pub criterion: Option<f64>,
    /// The archive at the end of the generation: (genome id, generation it joined).
    pub archive: Vec<(u32, u32)>,
    /// The stored distances (`None` for fitness-only).
    pub dist: Option<Distances>,
    /// The population's traces, when kept.
    pub traces: Option<PathBuf>,
}

/// A run directory read for the explorer.
#[derive(Clone, Debug)]
pub struct Run {
    /// The directory.
    pub dir: PathBuf,
    /// Its spec.
    pub spec: RunSpec,
    /// Its complete generations, from 0 (those before the first missing one).
    pub generations: Vec<Generation>,
}

fn read_err(path: &Path) -> impl Fn(String) -> ExploreError + '_ {
    move |what| ExploreError::Read {
        path: path.to_path_buf(),
        what,
    }
}

/// Reads the run in `dir`: every generation directory from `gen-0000` up to the first
/// missing one (a run still going is explored as far as it got).
pub fn read_run(dir: &Path) -> Result<Run, ExploreError> {
    let rj = dir.join("run.json");
    if !rj.is_file() {
        return Err(ExploreError::NotARun {
            dir: dir.to_path_buf(),
            what: "it has no run.json (not a run directory made by `swarmtrace evolve` or `run`)"
                .into(),
        });
    }
    let text = crate::store::read_text(&rj).map_err(|e| read_err(&rj)(e.to_string()))?;
    let v: RunJson<serde_json::Value> =
        serde_json::from_str(&text).map_err(|e| read_err(&rj)(format!("not valid JSON: {e}")))?;
    let spec: RunSpec = serde_json::from_value(v.spec)
        .map_err(|e| read_err(&rj)(format!("field `spec` is not a run spec: {e}")))?;
    let mut generations: Vec<Generation> = Vec::new();
    let mut archived = BTreeMap::new();
    // The distance of the treatment's measure, built-in or external (none: fitness-only).
    let kind = spec.treatment.measure.map(|m| m.distance()).or(spec
        .treatment
        .external
        .as_ref()
        .map(|x| x.distance));
    for g in 0..spec.generations {
        let gd = dir.join(generation_dir(g));
        if !gd.is_dir() {
            break;
        }
        let mut gn = read_generation(&gd, g, kind.is_some())?;
        if let Some(kind) = kind
            && gn.dist.is_none()
        {
            let start: &[(u32, u32)] = generations.last().map_or(&[], |p| &p.archive);
            gn.dist = Some(recompute(&gd, &gn, start, kind, &mut archived)?);
        }
        generations.push(gn);
    }
    if generations.is_empty() {
        return Err(ExploreError::NotARun {
            dir: dir.to_path_buf(),
            what: format!(
                "it has no complete generation ({} is missing)",
                generation_dir(0)
            ),
        });
    }
    Ok(Run {
        dir: dir.to_path_buf(),
        spec,
        generations,
    })
}

/// The distances of generation `gn` (directory `gd`) against population ∪ the archive at
/// its start (`start`), recomputed from the stored characterisations as evolution
/// computed them (`evolve::distance_matrix`); `archived` keeps the characterisations of
/// the archive's members by genome id, and is updated with those joining in `gn`.
fn recompute(
    gd: &Path,
    gn: &Generation,
    start: &[(u32, u32)],
    kind: crate::distance::DistanceKind,
    archived: &mut BTreeMap<u32, Characterisation>,
) -> Result<Distances, ExploreError> {
    use crate::characterise::io::reader::read_characterisations;
    let cp = gd.join("characterisations.parquet");
    let err = read_err(&cp);
    let cf = read_characterisations(&cp).map_err(|e| err(e.to_string()))?;
    let pop = cf.chars.into_each();
    let rows: Vec<u32> = gn.pop.iter().map(|i| i.id).collect();
    if cf.meta.individuals != rows {
        return Err(err(format!(
            "its individuals are not the population of generation {} in order",
            gn.g
        )));
    }
    let mut arch = Vec::with_capacity(start.len());
    let mut cols = rows.clone();
    for &(id, joined) in start {
        let c = archived.get(&id).ok_or_else(|| {
            err(format!(
                "archive member {id} (joined in generation {joined}) has no characterisation before generation {}",
                gn.g
            ))
        })?;
        arch.push(c.clone());
        cols.push(id);
    }
    let values = crate::evolve::distance_matrix(kind, &pop, &arch);
    let keep: std::collections::BTreeSet<u32> = gn.archive.iter().map(|&(id, _)| id).collect();
    for (id, c) in rows.iter().zip(pop) {
        if keep.contains(id) {
            archived.insert(*id, c);
        }
    }
    archived.retain(|id, _| keep.contains(id));
    Ok(Distances {
        meta: DistancesMeta {
            rows: rows.len() as u32,
            cols: cols.len() as u32,
            row_individuals: rows,
            col_individuals: cols,
            distance: kind.name().to_string(),
        },
        values,
        recomputed: true,
    })
}

/// Reads generation `g` from its directory `gd`.
fn read_generation(gd: &Path, g: u32, novelty: bool) -> Result<Generation, ExploreError> {
    let pp = gd.join("population.parquet");
    let (pop, criterion) = read_population(&pp, g, novelty)?;
    let post_path = gd.join("post-evaluation.parquet");
    let post = read_post(&post_path, g).map_err(read_err(&post_path))?;
    let (archive, dist) = if novelty {
        let ap = gd.join("archive.parquet");
        let b = read_batches(&ap).map_err(read_err(&ap))?;
        let ids = u32s(&b, "genome_id").map_err(read_err(&ap))?;
        let joined = u32s(&b, "joined").map_err(read_err(&ap))?;
        let dp = gd.join("distances.parquet");
        // A pruned run (scripts/replicate.sh --prune) keeps no distances: they are
        // recomputed from the characterisations by `read_run`.
        let d = if dp.is_file() || !gd.join("characterisations.parquet").is_file() {
            let d = read_distances(&dp)?;
            let rows: Vec<u32> = pop.iter().map(|i| i.id).collect();
            if d.meta.row_individuals != rows {
                return Err(read_err(&dp)(format!(
                    "its row individuals are not the population of {} in order",
                    pp.display()
                )));
            }
            Some(d)
        } else {
            None
        };
        (ids.into_iter().zip(joined).collect(), d)
    } else {
        (Vec::new(), None)
    };
    let tp = gd.join("traces.parquet");
    Ok(Generation {
        g,
        pop,
        post: (post.genome_id, post.harmonic_mean),
        criterion,
        archive,
        dist,
        traces: tp.is_file().then_some(tp),
    })
}

/// The metadata of a generation's `distances.parquet` (key `swarmtrace.distances`).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
pub struct DistancesMeta {
    /// Matrix rows: the population.
    pub rows: u32,
    /// Matrix columns: the population, then the archive at the start of the generation.
    pub cols: u32,
    /// The rows' genome ids.
    pub row_individuals: Vec<u32>,
    /// The columns' genome ids.
    pub col_individuals: Vec<u32>,
    /// The distance's name.
    pub distance: String,
}

/// A generation's stored distance matrix.
#[derive(Clone, Debug, PartialEq)]
pub struct Distances {
    /// Its metadata.
    pub meta: DistancesMeta,
    /// `rows × cols` cells, row-major.
    pub values: Vec<f64>,
    /// Recomputed from the characterisations (the run's `distances.parquet` was pruned).
    pub recomputed: bool,
}

/// Reads a generation's `distances.parquet`: its metadata, then every cell once, in
/// row-major order, finite and ≥ 0.
pub fn read_distances(path: &Path) -> Result<Distances, ExploreError> {
    let err = read_err(path);
    let f = crate::store::open_input(path).map_err(|e| err(e.to_string()))?;
    let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .map_err(|e| err(format!("not readable Parquet: {e}")))?;
    let raw = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .and_then(|kv| kv.iter().find(|k| k.key == "swarmtrace.distances"))
        .and_then(|k| k.value.clone())
        .ok_or_else(|| err("no file metadata `swarmtrace.distances`".into()))?;
    let meta: DistancesMeta = serde_json::from_str(&raw)
        .map_err(|e| err(format!("file metadata `swarmtrace.distances`: {e}")))?;
    let (rows, cols) = (meta.rows as usize, meta.cols as usize);
    if meta.row_individuals.len() != rows
        || meta.col_individuals.len() != cols
        || cols < rows
        || meta.col_individuals[..rows] != meta.row_individuals[..]
    {
        return Err(err(format!(
            "file metadata `swarmtrace.distances`: not a {rows} × {cols} matrix of the population against population ∪ archive"
        )));
    }
    let b = read_batches(path).map_err(&err)?;
    let (r, c) = (
        u32s(&b, "row").map_err(&err)?,
        u32s(&b, "col").map_err(&err)?,
    );
    let values = f64s(&b, "distance").map_err(&err)?;
    if values.len() != rows * cols {
        return Err(err(format!(
            "{} cells, expected {rows} × {cols}",
            values.len()
        )));
    }
    for (k, ((&ri, &ci), &v)) in r.iter().zip(&c).zip(&values).enumerate() {
        if ri as usize != k / cols || ci as usize != k % cols {
            return Err(err(format!(
                "cell {k} is ({ri}, {ci}), expected ({}, {}) (row-major)",
                k / cols,
                k % cols
            )));
        }
        if v < 0.0 {
            return Err(err(format!("cell ({ri}, {ci}) is negative ({v})")));
        }
    }
    Ok(Distances {
        meta,
        values,
        recomputed: false,
    })
}

/// Reads `population.parquet`: ids, species, fitness and (for a treatment with a measure)
/// novelty, each finite.
fn read_population(
    path: &Path,
    g: u32,
    novelty: bool,
) -> Result<(Vec<Individual>, Option<f64>), ExploreError> {
    let err = read_err(path);
    let b = read_batches(path).map_err(&err)?;
    check_generation(&b, g).map_err(&err)?;
    let ids = u32s(&b, "genome_id").map_err(&err)?;
    // NSGA-II leaves `species` null for an individual its selection did not keep.
    let species = nullable_u32s(&b, "species").map_err(&err)?;
    let fitness = f64s(&b, "fitness").map_err(&err)?;
    if ids.is_empty() {
        return Err(err("no rows".into()));
    }
    let nov = nullable_f64s(&b, "novelty").map_err(&err)?;
    for (i, x) in nov.iter().enumerate() {
        match x {
            Some(x) if !x.is_finite() => {
                return Err(err(format!("column `novelty` holds {x} (row {i})")));
            }
            None if novelty => {
                return Err(err(format!(
                    "column `novelty` is null in row {i}, but the treatment has a measure"
                )));
            }
            _ => {}
        }
    }
    let front = nsga2_front(&b).map_err(&err)?;
    let criterion = match b.first().and_then(|rb| rb.column_by_name("criterion")) {
        None => None,
        Some(_) => {
            let c = f64s(&b, "criterion").map_err(&err)?;
            if c.iter().any(|&x| x != c[0]) {
                return Err(err("column `criterion` differs between rows".into()));
            }
            Some(c[0])
        }
    };
    let pop = (0..ids.len())
        .map(|i| Individual {
            id: ids[i],
            species: species[i],
            fitness: fitness[i],
            novelty: nov[i],
            front: front.as_ref().map(|f| f[i]),
        })
        .collect();
    Ok((pop, criterion))
}

/// The `front` and `crowding` columns of an NSGA-II run's population (`None` when the
/// file has neither); crowding may be infinite (a front's ends), never NaN or negative.
fn nsga2_front(b: &[arrow_array::RecordBatch]) -> Result<Option<Vec<(u32, f64)>>, String> {
    let has = |c: &str| b.first().is_some_and(|rb| rb.column_by_name(c).is_some());
    match (has("front"), has("crowding")) {
        (false, false) => return Ok(None),
        (true, true) => {}
        (f, _) => {
            let (with, without) = if f {
                ("front", "crowding")
            } else {
                ("crowding", "front")
            };
            return Err(format!("column `{with}` without column `{without}`"));
        }
    }
    let front = u32s(b, "front")?;
    let crowding = nullable_f64s(b, "crowding")?
        .into_iter()
        .enumerate()
        .map(|(i, c)| c.ok_or_else(|| format!("column `crowding` is null in row {i}")))
        .collect::<Result<Vec<f64>, String>>()?;
    if let Some(i) = crowding.iter().position(|x| x.is_nan() || *x < 0.0) {
        return Err(format!("column `crowding` holds {} (row {i})", crowding[i]));
    }
    if let Some(i) = front.iter().position(|&f| f == 0) {
        return Err(format!(
            "column `front` holds 0 (row {i}); fronts count from 1"
        ));
    }
    Ok(Some(front.into_iter().zip(crowding).collect()))
}
