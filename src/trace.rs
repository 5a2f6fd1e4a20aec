//! Sensor-effector traces: the in-memory columnar batch, its Arrow schema, and the
//! streaming Parquet writer and reader (DESIGN section 5).
//!
//! One row per (individual, sim, step, robot), ordered by those keys. The schema is
//! described in `schemas/trace.json`; `tests/schema.rs` checks this module against it.
//!
//! Data layer: imports only the base and [`crate::store`]. Must not simulate or
//! characterise.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, BooleanArray, Float32Array, RecordBatch, UInt32Array};
use arrow_schema::{DataType, Field, Metadata, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::arrow_writer::{ArrowColumnChunk, ArrowRowGroupWriterFactory, compute_leaves};
use parquet::basic::{Compression, Encoding, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::ColumnPath;
use rayon::prelude::*;

use crate::model::task::{EFFECTOR_NAMES, Task};

/// Errors of the trace stage; each names the file and, where it applies, the column or
/// row group at fault.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// The file could not be created, written or renamed into place.
    #[error("{path}: {source}")]
    Io {
        /// File at fault.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The Parquet or Arrow layer refused the file.
    #[error("{path}: Parquet: {message}")]
    Parquet {
        /// File at fault.
        path: PathBuf,
        /// What the Parquet layer said.
        message: String,
    },
    /// The file is Parquet but not a swarmtrace trace of the expected shape.
    #[error("{path}: {what}")]
    Schema {
        /// File at fault.
        path: PathBuf,
        /// What is wrong, naming the field or key.
        what: String,
    },
    /// A batch to be written holds a NaN or an infinity: nothing of it is written, and
    /// the file is not created.
    #[error("{path}: refusing to write row group {row_group}: {value}")]
    NonFinite {
        /// The file being written.
        path: PathBuf,
        /// The row group the batch would have become.
        row_group: usize,
        /// Where the value is.
        value: NonFinite,
    },
}

/// A non-finite value of a [`TraceBatch`]: its row (with the row's ids) and column.
#[derive(Clone, Debug, PartialEq)]
pub struct NonFinite {
    /// Row in the batch.
    pub row: usize,
    /// The row's individual, simulation, step and robot.
    pub ids: [u32; 4],
    /// The column's name.
    pub column: &'static str,
    /// The value (NaN or ±∞).
    pub value: f32,
}

impl std::fmt::Display for NonFinite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [i, k, t, r] = self.ids;
        write!(
            f,
            "row {} (individual {i}, sim {k}, step {t}, robot {r}): `{}` is {}; a trace holds finite values only",
            self.row, self.column, self.value
        )
    }
}

/// Names of the id columns.
pub const ID_COLUMNS: [&str; 4] = ["individual", "sim", "step", "robot"];

/// Key of the file metadata entry holding the trace's provenance (JSON).
pub const META_KEY: &str = "swarmtrace.trace";
/// Version string written as Parquet `created_by` (pinned, so files are byte-identical).
pub fn created_by() -> String {
    format!("swarmtrace {}", env!("CARGO_PKG_VERSION"))
}

/// A columnar batch of trace rows, as the simulator records them.
///
/// `energy` is empty for aggregation. `sensors` holds one column per name of
/// [`Task::sensor_names`], in that order; `effectors` the three of [`EFFECTOR_NAMES`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TraceBatch {
    /// Individual id (index in its population or file).
    pub individual: Vec<u32>,
    /// Simulation index of the individual.
    pub sim: Vec<u32>,
    /// Control step, from 0.
    pub step: Vec<u32>,
    /// Robot index.
    pub robot: Vec<u32>,
    /// Robot centre x, metres.
    pub x: Vec<f32>,
    /// Robot centre y, metres.
    pub y: Vec<f32>,
    /// Heading, radians in [0, 2π).
    pub heading: Vec<f32>,
    /// Energy units (resource sharing only).
    pub energy: Vec<f32>,
    /// Whether the robot is alive.
    pub alive: Vec<bool>,
    /// Sensor columns, in the task's sensor order.
    pub sensors: Vec<Vec<f32>>,
    /// Effector columns: left, right, halt.
    pub effectors: [Vec<f32>; 3],
}

impl TraceBatch {
    /// An empty batch for `task` with room for `rows` rows.
    pub fn with_capacity(task: Task, rows: usize) -> Self {
        let v = || Vec::with_capacity(rows);
        let u = || Vec::with_capacity(rows);
        TraceBatch {
            individual: u(),
            sim: u(),
            step: u(),
            robot: u(),
            x: v(),
            y: v(),
            heading: v(),
            energy: if task.has_energy() { v() } else { Vec::new() },
            alive: Vec::with_capacity(rows),
            sensors: (0..task.n_inputs()).map(|_| v()).collect(),
            effectors: [v(), v(), v()],
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.step.len()
    }

    /// Whether the batch has no rows.
    pub fn is_empty(&self) -> bool {
        self.step.is_empty()
    }

    /// The first non-finite value (NaN or ±∞) of the float columns, by row then column in
    /// schema order, named with `task`'s column names; `None` when all are finite.
    pub fn first_non_finite(&self, task: Task) -> Option<NonFinite> {
        let mut cols: Vec<(&'static str, &[f32])> =
            vec![("x", &self.x), ("y", &self.y), ("heading", &self.heading)];
        if task.has_energy() {
            cols.push(("energy", &self.energy));
        }
        cols.extend(
            task.sensor_names()
                .iter()
                .copied()
                .zip(self.sensors.iter().map(Vec::as_slice)),
        );
        cols.extend(
            EFFECTOR_NAMES
                .iter()
                .copied()
                .zip(self.effectors.iter().map(Vec::as_slice)),
        );
        // A branch-free pass (vectorised) first; the position only when one is found.
        if cols
            .iter()
            .all(|(_, c)| c.iter().fold(true, |ok, v| ok & v.is_finite()))
        {
            return None;
        }
        let (row, column, value) = cols
            .iter()
            .filter_map(|(name, c)| {
                c.iter()
                    .position(|v| !v.is_finite())
                    .map(|row| (row, *name, c[row]))
            })
            .min_by_key(|&(row, _, _)| row)?;
        Some(NonFinite {
            row,
            ids: [
                self.individual[row],
                self.sim[row],
                self.step[row],
                self.robot[row],
            ],
            column,
            value,
        })
    }

    /// Removes all rows, keeping the allocations.
    pub fn clear(&mut self) {
        for c in [
            &mut self.individual,
            &mut self.sim,
            &mut self.step,
            &mut self.robot,
        ] {
            c.clear();
        }
        for c in [
            &mut self.x,
            &mut self.y,
            &mut self.heading,
            &mut self.energy,
        ] {
            c.clear();
        }
        self.alive.clear();
        self.sensors.iter_mut().for_each(Vec::clear);
        self.effectors.iter_mut().for_each(Vec::clear);
    }

    /// Reserves room for `rows` more rows in every column (`energy` only when the task
    /// has it), so that appending them does not reallocate.
    pub fn reserve(&mut self, task: Task, rows: usize) {
        for c in [
            &mut self.individual,
            &mut self.sim,
            &mut self.step,
            &mut self.robot,
        ] {
            c.reserve(rows);
        }
        for c in [&mut self.x, &mut self.y, &mut self.heading] {
            c.reserve(rows);
        }
        if task.has_energy() {
            self.energy.reserve(rows);
        }
        self.alive.reserve(rows);
        self.sensors.iter_mut().for_each(|c| c.reserve(rows));
        self.effectors.iter_mut().for_each(|c| c.reserve(rows));
    }

    /// Index of a sensor or effector column by name (`s_…` or `e_…`).
    pub fn value_column(&self, task: Task, name: &str) -> Option<&[f32]> {
        if let Some(i) = task.sensor_names().iter().position(|&n| n == name) {
            return Some(&self.sensors[i]);
        }
        EFFECTOR_NAMES
            .iter()
            .position(|&n| n == name)
            .map(|i| &self.effectors[i][..])
    }

    /// The Arrow record batch of these rows (copies the columns).
    pub fn to_record_batch(&self, schema: &SchemaRef) -> RecordBatch {
        self.clone().into_record_batch(schema)
    }

    /// The Arrow record batch of these rows, moving the column buffers (no copy).
    pub fn into_record_batch(self, schema: &SchemaRef) -> RecordBatch {
        let has_energy = schema.field_with_name("energy").is_ok();
        let mut cols: Vec<ArrayRef> = Vec::with_capacity(schema.fields().len());
        for c in [self.individual, self.sim, self.step, self.robot] {
            cols.push(Arc::new(UInt32Array::from(c)));
        }
        for c in [self.x, self.y, self.heading] {
            cols.push(Arc::new(Float32Array::from(c)));
        }
        if has_energy {
            cols.push(Arc::new(Float32Array::from(self.energy)));
        }
        cols.push(Arc::new(BooleanArray::from(self.alive)));
        for c in self.sensors.into_iter().chain(self.effectors) {
            cols.push(Arc::new(Float32Array::from(c)));
        }
        RecordBatch::try_new(schema.clone(), cols).expect("trace batch matches its schema")
    }
}

/// Range metadata of one sensor or effector field.
fn value_field(name: &str, role: &str) -> Field {
    let md = Metadata::new()
        .with("role", role)
        .with("min", "0")
        .with("max", "1");
    Field::new(name, DataType::Float32, false).with_metadata(md)
}

/// The Arrow schema of a trace of `task` (without file metadata).
pub fn schema(task: Task) -> Schema {
    let mut fields: Vec<Field> = ID_COLUMNS
        .iter()
        .map(|n| Field::new(*n, DataType::UInt32, false))
        .collect();
    for n in ["x", "y", "heading"] {
        fields.push(Field::new(n, DataType::Float32, false));
    }
    if task.has_energy() {
        fields.push(Field::new("energy", DataType::Float32, false));
    }
    fields.push(Field::new("alive", DataType::Boolean, false));
    for n in task.sensor_names() {
        fields.push(value_field(n, "sensor"));
    }
    for n in EFFECTOR_NAMES {
        fields.push(value_field(n, "effector"));
    }
    Schema::new(fields)
}

/// Writer properties for traces: ZSTD level 1, pinned `created_by`, float and boolean
/// columns PLAIN without dictionary and without statistics, id columns
/// DELTA_BINARY_PACKED without dictionary and with chunk statistics (so readers can
/// prune row groups by individual and sim). `docs/trace-encoding.md` has the
/// measurements behind the choice (`swarmtrace bench --encodings`).
pub fn writer_properties(task: Task, kv: Vec<KeyValue>) -> WriterProperties {
    let mut b = WriterProperties::builder()
        .set_created_by(created_by())
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(1).expect("level 1")))
        .set_max_row_group_row_count(None)
        .set_statistics_enabled(EnabledStatistics::Chunk)
        .set_key_value_metadata((!kv.is_empty()).then_some(kv));
    let s = schema(task);
    for f in s.fields() {
        if matches!(f.data_type(), DataType::Float32 | DataType::Boolean) {
            let path = ColumnPath::from(f.name().as_str());
            b = b
                .set_column_dictionary_enabled(path.clone(), false)
                .set_column_encoding(path.clone(), Encoding::PLAIN)
                .set_column_statistics_enabled(path, EnabledStatistics::None);
        } else {
            let path = ColumnPath::from(f.name().as_str());
            b = b
                .set_column_dictionary_enabled(path.clone(), false)
                .set_column_encoding(path, Encoding::DELTA_BINARY_PACKED);
        }
    }
    b.build()
}

/// A file written beside its destination and renamed into place
/// ([`crate::store::AtomicFile`], with errors naming the destination): the one atomic
/// write of every artefact writer. Commit with [`AtomicFile::commit`]; dropped
/// uncommitted, the temporary file is removed. Two writers of one path write two
/// temporary files; the last rename wins with a complete file.
#[derive(Debug)]
pub struct AtomicFile(crate::store::AtomicFile);

impl AtomicFile {
    /// Creates the temporary file for `dest` and a handle to write it through.
    pub fn create(dest: &Path) -> Result<(Self, File), TraceError> {
        let io = |source| TraceError::Io {
            path: dest.to_path_buf(),
            source,
        };
        let (f, h) = crate::store::AtomicFile::create(dest).map_err(io)?;
        Ok((AtomicFile(f), h))
    }

    /// Flushes the temporary file to disk and renames it into place.
    pub fn commit(self) -> Result<(), TraceError> {
        let dest = self.0.dest().to_path_buf();
        self.0
            .commit()
            .map_err(|source| TraceError::Io { path: dest, source })
    }
}

/// Streams trace batches into a Parquet file, one row group per [`TraceWriter::write`].
///
/// The columns of a row group are encoded in parallel (rayon) and appended in schema
/// order, so the bytes do not depend on the thread count.
pub struct TraceWriter {
    writer: SerializedFileWriter<File>,
    factory: ArrowRowGroupWriterFactory,
    file: AtomicFile,
    schema: SchemaRef,
    task: Task,
    path: PathBuf,
    rows: u64,
    row_groups: usize,
}

impl TraceWriter {
    /// Opens `path` for a trace of `task`; `metadata` is stored under [`META_KEY`].
    pub fn create(
        path: &Path,
        task: Task,
        metadata: &serde_json::Value,
    ) -> Result<Self, TraceError> {
        Self::create_with(path, task, metadata, writer_properties(task, Vec::new()))
    }

    /// As [`TraceWriter::create`], with explicit writer properties (used by the encoding
    /// benchmark); `props` must not already carry the [`META_KEY`] entry.
    pub fn create_with(
        path: &Path,
        task: Task,
        metadata: &serde_json::Value,
        props: WriterProperties,
    ) -> Result<Self, TraceError> {
        let (file, handle) = AtomicFile::create(path)?;
        let schema = Arc::new(schema(task));
        let mut arrow = ArrowWriter::try_new(handle, schema.clone(), Some(props))
            .map_err(|e| parquet_err(path, e))?;
        arrow.append_key_value_metadata(KeyValue::new(META_KEY.to_string(), metadata.to_string()));
        let (writer, factory) = arrow
            .into_serialized_writer()
            .map_err(|e| parquet_err(path, e))?;
        Ok(TraceWriter {
            writer,
            factory,
            file,
            schema,
            task,
            path: path.to_path_buf(),
            rows: 0,
            row_groups: 0,
        })
    }

    /// Writes one batch as its own row group; a batch holding a non-finite value is
    /// refused ([`TraceError::NonFinite`]).
    pub fn write(&mut self, batch: TraceBatch) -> Result<(), TraceError> {
        if let Some(value) = batch.first_non_finite(self.task) {
            return Err(TraceError::NonFinite {
                path: self.path.clone(),
                row_group: self.row_groups,
                value,
            });
        }
        let rows = batch.len() as u64;
        let rb = batch.into_record_batch(&self.schema);
        let path = &self.path;
        let writers = self
            .factory
            .create_column_writers(self.row_groups)
            .map_err(|e| parquet_err(path, e))?;
        let chunks: Vec<ArrowColumnChunk> = writers
            .into_par_iter()
            .zip(rb.columns().par_iter())
            .zip(self.schema.fields().par_iter())
            .map(|((mut w, array), field)| {
                for leaf in compute_leaves(field, array)? {
                    w.write(&leaf)?;
                }
                w.close()
            })
            .collect::<Result<_, _>>()
            .map_err(|e| parquet_err(path, e))?;
        let mut rg = self
            .writer
            .next_row_group()
            .map_err(|e| parquet_err(path, e))?;
        for c in chunks {
            c.append_to_row_group(&mut rg)
                .map_err(|e| parquet_err(path, e))?;
        }
        rg.close().map_err(|e| parquet_err(path, e))?;
        self.rows += rows;
        self.row_groups += 1;
        Ok(())
    }

    /// Adds a file metadata entry (written in the footer by [`TraceWriter::finish`]).
    pub fn append_metadata(&mut self, key: &str, value: String) {
        self.writer
            .append_key_value_metadata(KeyValue::new(key.to_string(), value));
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Finishes the file and renames it into place; returns its size in bytes.
    pub fn finish(self) -> Result<u64, TraceError> {
        let TraceWriter {
            writer, file, path, ..
        } = self;
        let handle = writer.into_inner().map_err(|e| parquet_err(&path, e))?;
        handle.sync_all().map_err(|source| TraceError::Io {
            path: path.clone(),
            source,
        })?;
        let size = handle
            .metadata()
            .map_err(|source| TraceError::Io {
                path: path.clone(),
                source,
            })?
            .len();
        drop(handle);
        file.commit()?;
        Ok(size)
    }
}

/// Checks that every column chunk of a Parquet footer lies within the file's `file_len`
/// bytes, before a reader trusts it: the parquet crate panics on a negative offset or
/// size (`ColumnChunkMetaData::byte_range`) and allocates whatever size the footer claims.
pub fn check_chunk_ranges(
    meta: &parquet::file::metadata::ParquetMetaData,
    file_len: u64,
) -> Result<(), String> {
    for (g, rg) in meta.row_groups().iter().enumerate() {
        for c in rg.columns() {
            let start = c.dictionary_page_offset().unwrap_or(c.data_page_offset());
            let len = c.compressed_size();
            let inside = u64::try_from(start)
                .ok()
                .zip(u64::try_from(len).ok())
                .and_then(|(s, l)| s.checked_add(l))
                .is_some_and(|end| end <= file_len);
            if !inside {
                return Err(format!(
                    "row group {g}: column `{}` claims {len} bytes at offset {start}, outside \
                     the {file_len}-byte file",
                    c.column_path().string()
                ));
            }
        }
    }
    Ok(())
}

/// Checks every count a trace's provenance claims against what the file holds, before
/// any reader sizes a buffer by it (issue 32 item 6). Independent of how the rows are
/// grouped (a trace rewritten by another writer may hold several simulations in a row
/// group): the rows are a whole number of simulations of `steps` × robots rows, those
/// simulations `sims` per individual and `sims` for each `individuals` entry, and the
/// seeds and genome hashes as many as they describe.
fn check_claims(
    m: &TraceMeta,
    meta: &parquet::file::metadata::ParquetMetaData,
    task: Task,
) -> Result<(), String> {
    let rows = meta.file_metadata().num_rows().max(0) as u64;
    let robots = task.robots() as u64;
    let key = |k: &str| format!("file metadata `{META_KEY}`: key `{k}`");
    // Simulations in the file, when `steps` says how long one is.
    let mut simulations = None;
    if let Some(steps) = m.steps {
        let per_sim = steps.checked_mul(robots).filter(|&n| n > 0);
        match per_sim {
            Some(n) if rows.is_multiple_of(n) => simulations = Some(rows / n),
            _ => {
                return Err(format!(
                    "{} claims {steps} steps of {robots} robots per simulation, but the file's {rows} rows are not a whole number of such simulations",
                    key("steps")
                ));
            }
        }
    }
    if let (Some(sims), Some(total)) = (m.sims, simulations) {
        if sims == 0 || !total.is_multiple_of(sims) {
            return Err(format!(
                "{} claims {sims} simulations per individual, but the file holds {total} simulations",
                key("sims")
            ));
        }
        if let Some(ind) = &m.individuals
            && ind.len() as u64 * sims != total
        {
            return Err(format!(
                "{} lists {} individuals of {sims} simulations each, but the file holds {total} simulations",
                key("individuals"),
                ind.len()
            ));
        }
        if let Some(seeds) = &m.condition_seeds {
            let per_individual = m.conditions.as_deref() == Some(PER_INDIVIDUAL);
            let want = if per_individual { total } else { sims };
            if seeds.len() as u64 != want {
                return Err(format!(
                    "{} lists {} seeds, expected {want} ({})",
                    key("condition_seeds"),
                    seeds.len(),
                    if per_individual {
                        "one per simulation of the file"
                    } else {
                        "one per simulation index"
                    }
                ));
            }
        }
    }
    if let (Some(ind), Some(h)) = (&m.individuals, &m.genome_hashes)
        && ind.len() != h.len()
    {
        return Err(format!(
            "{} lists {} hashes for {} individuals",
            key("genome_hashes"),
            h.len(),
            ind.len()
        ));
    }
    Ok(())
}

fn parquet_err(path: &Path, e: impl std::fmt::Display) -> TraceError {
    TraceError::Parquet {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The fields of a trace's provenance (the JSON under [`META_KEY`]) that its readers use,
/// each optional: `simulate` and `evolve` write them all, a trace from elsewhere may lack
/// some, and each reader says which it needs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TraceMeta {
    /// `population` or `post-evaluation` (traces written by `evolve`).
    pub what: Option<String>,
    /// Simulations per individual.
    pub sims: Option<u64>,
    /// Control steps per simulation.
    pub steps: Option<u64>,
    /// The individuals, in row-group order (one per `sims` row groups).
    pub individuals: Option<Vec<u32>>,
    /// The condition seed of each simulation index (shared conditions), or of each row
    /// group (`conditions` = `per-individual`).
    pub condition_seeds: Option<Vec<u64>>,
    /// The blake3 of each individual's genome JSON.
    pub genome_hashes: Option<Vec<String>>,
    /// `per-individual` when each individual ran on its own conditions (`evolve` with
    /// `[evaluation] conditions = "per-individual"`); absent for shared conditions.
    pub conditions: Option<String>,
}

impl TraceMeta {
    /// The condition seed of row group `rg` (individual `rg / sims`, simulation
    /// `rg % sims`): the `rg`-th seed of per-individual conditions, else that of its
    /// simulation index.
    pub fn condition_seed(&self, rg: usize, sims: usize) -> Option<u64> {
        let per_individual = self.conditions.as_deref() == Some(PER_INDIVIDUAL);
        row_group_seed(self.condition_seeds.as_ref()?, per_individual, rg, sims)
    }
}

/// The condition seed of row group `rg` from a trace's `condition_seeds`: the `rg`-th seed
/// of per-individual conditions, else that of its simulation index `rg % sims`.
pub fn row_group_seed(seeds: &[u64], per_individual: bool, rg: usize, sims: usize) -> Option<u64> {
    let i = if per_individual { rg } else { rg % sims.max(1) };
    seeds.get(i).copied()
}

/// The `conditions` metadata value of a trace whose individuals each ran on their own
/// conditions.
pub const PER_INDIVIDUAL: &str = "per-individual";

impl TraceMeta {
    /// Reads the fields from a provenance JSON object; a field of the wrong type is an
    /// error naming its key.
    pub fn from_json(md: &serde_json::Value) -> Result<TraceMeta, String> {
        fn field<T: serde::de::DeserializeOwned>(
            md: &serde_json::Value,
            key: &str,
        ) -> Result<Option<T>, String> {
            match md.get(key) {
                None | Some(serde_json::Value::Null) => Ok(None),
                Some(v) => serde_json::from_value(v.clone())
                    .map(Some)
                    .map_err(|e| format!("file metadata `{META_KEY}`: key `{key}`: {e}")),
            }
        }
        if !md.is_object() {
            return Err(format!("file metadata `{META_KEY}` is not a JSON object"));
        }
        Ok(TraceMeta {
            what: field(md, "what")?,
            sims: field(md, "sims")?,
            steps: field(md, "steps")?,
            individuals: field(md, "individuals")?,
            condition_seeds: field(md, "condition_seeds")?,
            genome_hashes: field(md, "genome_hashes")?,
            conditions: field(md, "conditions")?,
        })
    }
}

/// A trace file opened for reading, row group by row group.
pub struct TraceReader {
    path: PathBuf,
    task: Task,
    metadata: serde_json::Value,
    ranges: BTreeMap<String, (f64, f64)>,
    builder_file: File,
    num_row_groups: usize,
}

impl TraceReader {
    /// Opens and validates a trace: its task, columns and `min`/`max` field metadata, and
    /// the counts its provenance claims against the row groups it holds (`steps`, `sims`,
    /// `individuals`, `condition_seeds`, `genome_hashes`).
    pub fn open(path: &Path) -> Result<Self, TraceError> {
        Self::open_with(path, true)
    }

    /// [`TraceReader::open`] without the check of the provenance's counts, for the audit,
    /// which checks every row against them itself and reports each mismatch at its row.
    pub fn open_unchecked_counts(path: &Path) -> Result<Self, TraceError> {
        Self::open_with(path, false)
    }

    fn open_with(path: &Path, counts: bool) -> Result<Self, TraceError> {
        let file = crate::store::open_input(path).map_err(|source| TraceError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let builder =
            ParquetRecordBatchReaderBuilder::try_new(file.try_clone().map_err(|source| {
                TraceError::Io {
                    path: path.to_path_buf(),
                    source,
                }
            })?)
            .map_err(|e| parquet_err(path, e))?;
        let schema_err = |what: String| TraceError::Schema {
            path: path.to_path_buf(),
            what,
        };
        let file_len = file
            .metadata()
            .map_err(|source| TraceError::Io {
                path: path.to_path_buf(),
                source,
            })?
            .len();
        check_chunk_ranges(builder.metadata(), file_len).map_err(|e| parquet_err(path, e))?;
        let kv = builder.metadata().file_metadata().key_value_metadata();
        let raw = kv
            .and_then(|kv| kv.iter().find(|k| k.key == META_KEY))
            .and_then(|k| k.value.clone())
            .ok_or_else(|| schema_err(format!("missing file metadata key `{META_KEY}`")))?;
        let metadata: serde_json::Value = serde_json::from_str(&raw)
            .map_err(|e| schema_err(format!("file metadata `{META_KEY}` is not JSON: {e}")))?;
        let task_name = metadata
            .get("task")
            .and_then(|t| t.as_str())
            .ok_or_else(|| schema_err(format!("file metadata `{META_KEY}` has no `task`")))?;
        let task = Task::from_name(task_name)
            .ok_or_else(|| schema_err(format!("unknown task `{task_name}` in file metadata")))?;
        let found = builder.schema().clone();
        let expected = schema(task);
        let mut ranges = BTreeMap::new();
        for f in expected.fields() {
            let g = found
                .field_with_name(f.name())
                .map_err(|_| schema_err(format!("missing column `{}`", f.name())))?;
            if g.data_type() != f.data_type() {
                return Err(schema_err(format!(
                    "column `{}` has type {}, expected {}",
                    f.name(),
                    g.data_type(),
                    f.data_type()
                )));
            }
            if f.metadata().contains_key("role") {
                let get = |key: &str| -> Result<f64, TraceError> {
                    let v = g.metadata().get(key).ok_or_else(|| {
                        schema_err(format!("column `{}` has no `{key}` metadata", f.name()))
                    })?;
                    v.parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| {
                            schema_err(format!(
                                "column `{}` has a non-numeric `{key}` metadata value `{v}`",
                                f.name()
                            ))
                        })
                };
                let (lo, hi) = (get("min")?, get("max")?);
                if hi <= lo {
                    return Err(schema_err(format!(
                        "column `{}` has `max` {hi} not above `min` {lo}",
                        f.name()
                    )));
                }
                ranges.insert(f.name().to_string(), (lo, hi));
            }
        }
        let num_row_groups = builder.metadata().num_row_groups();
        if counts {
            let claims = TraceMeta::from_json(&metadata).map_err(schema_err)?;
            check_claims(&claims, builder.metadata(), task).map_err(schema_err)?;
        }
        Ok(TraceReader {
            path: path.to_path_buf(),
            task,
            metadata,
            ranges,
            builder_file: file,
            num_row_groups,
        })
    }

    /// The trace's task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// The provenance stored under [`META_KEY`].
    pub fn metadata(&self) -> &serde_json::Value {
        &self.metadata
    }

    /// The provenance's fields that readers use, typed ([`TraceMeta::from_json`]); an
    /// error names the file and the key.
    pub fn meta(&self) -> Result<TraceMeta, TraceError> {
        TraceMeta::from_json(&self.metadata).map_err(|what| TraceError::Schema {
            path: self.path.clone(),
            what,
        })
    }

    /// `(min, max)` of every sensor and effector column, from its field metadata.
    pub fn ranges(&self) -> &BTreeMap<String, (f64, f64)> {
        &self.ranges
    }

    /// Number of row groups.
    pub fn num_row_groups(&self) -> usize {
        self.num_row_groups
    }

    /// Reads one row group into a batch.
    pub fn read_row_group(&self, index: usize) -> Result<TraceBatch, TraceError> {
        let path = &self.path;
        let file = self
            .builder_file
            .try_clone()
            .map_err(|source| TraceError::Io {
                path: path.clone(),
                source,
            })?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| parquet_err(path, e))?
            .with_row_groups(vec![index])
            .with_batch_size(1 << 20)
            .build()
            .map_err(|e| parquet_err(path, e))?;
        let mut out = TraceBatch::with_capacity(self.task, 0);
        for rb in reader {
            let rb = rb.map_err(|e| TraceError::Parquet {
                path: path.clone(),
                message: format!("row group {index}: {e}"),
            })?;
            append_record_batch(&mut out, self.task, &rb).map_err(|what| TraceError::Schema {
                path: path.clone(),
                what: format!("row group {index}: {what}"),
            })?;
        }
        Ok(out)
    }
}

fn append_record_batch(out: &mut TraceBatch, task: Task, rb: &RecordBatch) -> Result<(), String> {
    fn col<'a, T: 'static>(rb: &'a RecordBatch, name: &str) -> Result<&'a T, String> {
        rb.column_by_name(name)
            .ok_or_else(|| format!("missing column `{name}`"))?
            .as_any()
            .downcast_ref::<T>()
            .ok_or_else(|| format!("column `{name}` has the wrong type"))
    }
    fn f32s(rb: &RecordBatch, name: &str, dst: &mut Vec<f32>) -> Result<(), String> {
        let a = col::<Float32Array>(rb, name)?;
        if a.null_count() > 0 {
            return Err(format!("column `{name}` holds nulls"));
        }
        dst.extend_from_slice(a.values());
        Ok(())
    }
    for (name, dst) in ID_COLUMNS.iter().zip([
        &mut out.individual,
        &mut out.sim,
        &mut out.step,
        &mut out.robot,
    ]) {
        let a = col::<UInt32Array>(rb, name)?;
        if a.null_count() > 0 {
            return Err(format!("column `{name}` holds nulls"));
        }
        dst.extend_from_slice(a.values());
    }
    f32s(rb, "x", &mut out.x)?;
    f32s(rb, "y", &mut out.y)?;
    f32s(rb, "heading", &mut out.heading)?;
    if task.has_energy() {
        f32s(rb, "energy", &mut out.energy)?;
    }
    let alive = col::<BooleanArray>(rb, "alive")?;
    if alive.null_count() > 0 {
        return Err("column `alive` holds nulls".into());
    }
    out.alive.extend(alive.values().iter());
    for (name, dst) in task.sensor_names().iter().zip(out.sensors.iter_mut()) {
        f32s(rb, name, dst)?;
    }
    for (name, dst) in EFFECTOR_NAMES.iter().zip(out.effectors.iter_mut()) {
        f32s(rb, name, dst)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(task: Task, rows: usize) -> TraceBatch {
        let mut b = TraceBatch::with_capacity(task, rows);
        for r in 0..rows {
            b.individual.push(0);
            b.sim.push(0);
            b.step.push((r / task.robots()) as u32);
            b.robot.push((r % task.robots()) as u32);
            b.x.push(0.5);
            b.y.push(0.5);
            b.heading.push(0.0);
            if task.has_energy() {
                b.energy.push(1.0);
            }
            b.alive.push(true);
            for c in &mut b.sensors {
                c.push(0.0);
            }
            for c in &mut b.effectors {
                c.push(0.5);
            }
        }
        b
    }

    #[test]
    fn trace_metadata_is_read_typed_and_a_bad_key_is_named() {
        let m = TraceMeta::from_json(&serde_json::json!({
            "sims": 3, "steps": 10, "individuals": [4, 7], "condition_seeds": [1, 2, 3],
            "what": "population", "other": {"ignored": true},
        }))
        .unwrap();
        assert_eq!(m.sims, Some(3));
        assert_eq!(m.individuals, Some(vec![4, 7]));
        assert_eq!(m.genome_hashes, None);
        let e = TraceMeta::from_json(&serde_json::json!({"sims": "three"})).unwrap_err();
        assert!(e.contains("key `sims`"), "{e}");
        let e = TraceMeta::from_json(&serde_json::json!({"individuals": [1, -2]})).unwrap_err();
        assert!(e.contains("key `individuals`"), "{e}");
        assert!(TraceMeta::from_json(&serde_json::json!([1])).is_err());
    }

    #[test]
    fn a_batch_with_a_non_finite_value_is_not_written() {
        for task in Task::ALL {
            let rows = 2 * task.robots();
            assert_eq!(batch(task, rows).first_non_finite(task), None);
            let mut b = batch(task, rows);
            b.effectors[2][rows - 1] = f32::NEG_INFINITY;
            b.sensors[1][task.robots() + 1] = f32::NAN;
            let nf = b.first_non_finite(task).expect("found");
            // The earliest row wins, whatever the column order.
            assert_eq!(nf.row, task.robots() + 1);
            assert_eq!(nf.column, task.sensor_names()[1]);
            assert_eq!(nf.ids, [0, 0, 1, 1]);

            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("t.parquet");
            let mut w = TraceWriter::create(&path, task, &serde_json::json!({})).unwrap();
            w.write(batch(task, rows)).unwrap();
            let e = w.write(b).unwrap_err();
            assert!(
                matches!(e, TraceError::NonFinite { row_group: 1, .. }),
                "{e}"
            );
            assert!(
                e.to_string().contains("refusing to write row group 1"),
                "{e}"
            );
            drop(w);
            assert!(!path.exists(), "an unfinished trace never appears");
        }
    }
}
