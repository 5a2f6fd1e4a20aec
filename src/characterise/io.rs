//! Files of the characterisation stage: reading only the columns a measure needs from a
//! trace, and writing and reading characterisation files.
//!
//! A characterisation file is Parquet with one of three schemas (described in
//! `schemas/characterisation-state-count.json`, `schemas/characterisation-vector.json` and
//! `schemas/characterisation-bits.json`): state counts as long rows (`individual`,
//! `state`, `count`) sorted by individual then state; vectors as (`individual`,
//! `values`); Hamming bit sequences as (`individual`, `bits`), the packed bytes of
//! [`super::BitSeq::to_bytes`]. The file metadata key [`META_KEY`] holds a
//! [`CharMeta`] (measure, parameters, distance, element names, the individuals in file
//! order — an individual whose state map was filtered empty has no rows but is listed —
//! and the source trace's file name, blake3 hash and metadata summary).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{BinaryBuilder, Float64Builder, ListBuilder};
use arrow_array::{
    Array, ArrayRef, BinaryArray, Float64Array, ListArray, RecordBatch, UInt32Array,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};

use super::{BitSeq, Characterisation, Measure, Shape, StateCounts};
use crate::characterise::DistanceKind;
use crate::model::task::{EFFECTOR_NAMES, Task};
use crate::trace::{AtomicFile, ID_COLUMNS, TraceBatch, TraceError, created_by};

/// File metadata key of a characterisation file.
pub const META_KEY: &str = "swarmtrace.characterisation";

/// Errors of the characterisation stage; each names the file and, where it applies, the
/// row group, column or metadata field at fault.
#[derive(Debug, thiserror::Error)]
pub enum CharacteriseError {
    /// The output path is refused ([`crate::store::output`]).
    #[error(transparent)]
    OutputPath(#[from] crate::store::OutputError),
    /// The trace could not be opened or is not a swarmtrace trace.
    #[error(transparent)]
    Trace(#[from] TraceError),
    /// A file could not be read, created or renamed into place.
    #[error("{path}: {error}")]
    Io {
        /// File at fault.
        path: PathBuf,
        /// Underlying error (shown in the message, not chained).
        error: std::io::Error,
    },
    /// The Parquet layer refused the file.
    #[error("{path}: not a readable Parquet file: {message}")]
    Parquet {
        /// File at fault.
        path: PathBuf,
        /// What the Parquet layer said.
        message: String,
    },
    /// The file is readable but not of the expected shape.
    #[error("{path}: {what}")]
    Schema {
        /// File at fault.
        path: PathBuf,
        /// What is wrong, naming the column, field or key.
        what: String,
    },
    /// A row group's rows do not have the shape a characterisation needs.
    #[error("{path}: row group {row_group}: {error}")]
    Rows {
        /// File at fault.
        path: PathBuf,
        /// Row group at fault.
        row_group: usize,
        /// What is wrong.
        error: super::InputError,
    },
    /// A parameter is out of range.
    #[error(transparent)]
    Param(#[from] super::ParamError),
    /// The windows do not divide the trace's steps.
    #[error(
        "{path}: file metadata `{key}` field `steps` = {steps} is not divisible by \
         --windows {windows}"
    )]
    Windows {
        /// The trace.
        path: PathBuf,
        /// The metadata key.
        key: &'static str,
        /// Steps per simulation.
        steps: u64,
        /// Windows requested.
        windows: u32,
    },
    /// An output path is unusable.
    #[error("--out {path}: {what}")]
    Output {
        /// The path given.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

pub(crate) fn parquet_err(path: &Path, e: impl std::fmt::Display) -> CharacteriseError {
    CharacteriseError::Parquet {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CharacteriseError + '_ {
    move |error| CharacteriseError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// Refuses a directory or a path whose parent directory does not exist.
pub fn check_output_path(out: &Path) -> Result<(), CharacteriseError> {
    let err = |what: String| CharacteriseError::Output {
        path: out.to_path_buf(),
        what,
    };
    if out.is_dir() {
        return Err(err("is a directory, expected a .parquet file path".into()));
    }
    if let Some(p) = out.parent().filter(|p| !p.as_os_str().is_empty())
        && !p.is_dir()
    {
        return Err(err(format!("directory {} does not exist", p.display())));
    }
    Ok(())
}

/// blake3 hash (hex) of a file's bytes.
pub fn file_blake3(path: &Path) -> Result<String, CharacteriseError> {
    Ok(crate::store::hash_file(path).map_err(io_err(path))?.0)
}

/// The trace columns a measure reads: the id columns, then [`Measure::columns`].
pub fn measure_columns(task: Task, measure: &Measure) -> Vec<&'static str> {
    let mut cols: Vec<&'static str> = ID_COLUMNS.to_vec();
    cols.extend(measure.columns(task));
    cols
}

/// The most rows a batch is allocated for before any is decoded (a row group's row count
/// comes from the file's footer; a trace's row groups hold one simulation, some thousands
/// of rows).
pub const ROWS_HINT: usize = 1 << 20;

/// A trace opened for reading selected columns, row group by row group, from any thread.
///
/// The footer is parsed once; each [`ProjectedTrace::read_row_group`] opens its own file
/// handle (a shared handle's offset would race between threads).
pub struct ProjectedTrace {
    path: PathBuf,
    task: Task,
    meta: ArrowReaderMetadata,
    /// The file's size, which bounds what its footer may claim.
    file_len: u64,
    /// The columns read, with their leaf index in the Parquet schema.
    columns: Vec<(&'static str, usize)>,
}

impl ProjectedTrace {
    /// Opens `path` (already validated by [`crate::trace::TraceReader::open`]) to read
    /// `columns` of a trace of `task`.
    pub fn open(
        path: &Path,
        task: Task,
        columns: &[&'static str],
    ) -> Result<Self, CharacteriseError> {
        let file = crate::store::open_input(path).map_err(io_err(path))?;
        let file_len = file.metadata().map_err(io_err(path))?.len();
        let meta = ArrowReaderMetadata::load(&file, ArrowReaderOptions::new())
            .map_err(|e| parquet_err(path, e))?;
        crate::trace::check_chunk_ranges(meta.metadata(), file_len)
            .map_err(|e| parquet_err(path, e))?;
        let schema = meta.parquet_schema();
        let mut leaves = Vec::with_capacity(columns.len());
        for &name in columns {
            let leaf = (0..schema.num_columns())
                .find(|&i| schema.column(i).path().string() == name)
                .ok_or_else(|| CharacteriseError::Schema {
                    path: path.to_path_buf(),
                    what: format!("missing column `{name}`"),
                })?;
            leaves.push((name, leaf));
        }
        Ok(ProjectedTrace {
            path: path.to_path_buf(),
            task,
            meta,
            file_len,
            columns: leaves,
        })
    }

    /// Number of row groups.
    pub fn num_row_groups(&self) -> usize {
        self.meta.metadata().num_row_groups()
    }

    /// Rows of row group `index` (from the footer).
    pub fn row_group_rows(&self, index: usize) -> u64 {
        self.meta.metadata().row_group(index).num_rows() as u64
    }

    /// Reads row group `index` into `out` (cleared first; columns not projected stay
    /// empty), with parquet's column readers decoding straight into the batch's vectors
    /// (no Arrow arrays, no second copy). Float columns must be finite and no column may
    /// hold nulls.
    pub fn read_row_group(
        &self,
        index: usize,
        out: &mut TraceBatch,
    ) -> Result<(), CharacteriseError> {
        use parquet::column::reader::{ColumnReader, get_typed_column_reader};
        use parquet::data_type::{BoolType, FloatType, Int32Type};
        use parquet::file::metadata::page_index::RowGroupPageIndex;
        use parquet::file::properties::ReaderProperties;
        use parquet::file::reader::RowGroupReader;
        use parquet::file::serialized_reader::SerializedRowGroupReader;

        let path = &self.path;
        let perr = |e: parquet::errors::ParquetError| CharacteriseError::Parquet {
            path: path.clone(),
            message: format!("row group {index}: {e}"),
        };
        let serr = |what: String| CharacteriseError::Schema {
            path: path.clone(),
            what: format!("row group {index}: {what}"),
        };
        let file = Arc::new(crate::store::open_input(path).map_err(io_err(path))?);
        let meta = self.meta.metadata();
        let rg = meta.row_group(index);
        let rows = usize::try_from(rg.num_rows()).map_err(|_| serr("negative row count".into()))?;
        // Columns are read one after the other, so the parquet reader (for codecs other
        // than ZSTD) and the direct chunk reads below never interleave on the handle.
        let reader = SerializedRowGroupReader::new(
            file.clone(),
            rg,
            RowGroupPageIndex::new(index, None),
            Arc::new(ReaderProperties::builder().build()),
        )
        .map_err(perr)?;
        out.clear();
        if out.sensors.len() != self.task.n_inputs() {
            *out = TraceBatch::with_capacity(self.task, rows.min(ROWS_HINT));
        }
        let schema = meta.file_metadata().schema_descr();
        let mut ints: Vec<i32> = Vec::new();
        let mut defs: Vec<i16> = Vec::new();
        for &(name, leaf) in &self.columns {
            let max_def = schema.column(leaf).max_def_level();
            // A constant id column (min = max in its chunk statistics, no nulls, as traces
            // record `individual` and `sim`) is filled, not decoded.
            if matches!(name, "individual" | "sim")
                && schema.column(leaf).physical_type() == parquet::basic::Type::INT32
                && let Some(v) = constant_i32(rg.column(leaf).statistics())
            {
                let dst = if name == "individual" {
                    &mut out.individual
                } else {
                    &mut out.sim
                };
                dst.resize(rows, v as u32);
                continue;
            }
            let chunk = rg.column(leaf);
            let column = if matches!(chunk.compression(), parquet::basic::Compression::ZSTD(_)) {
                let (start, len) = chunk.byte_range();
                if start.checked_add(len).is_none_or(|end| end > self.file_len) {
                    return Err(serr(format!(
                        "column `{name}`: its chunk ({len} bytes at {start}) runs past the end \
                         of the {}-byte file",
                        self.file_len
                    )));
                }
                let mut data =
                    vec![0u8; usize::try_from(len).map_err(|_| serr("chunk size".into()))?];
                let mut f: &File = file.as_ref();
                f.seek(SeekFrom::Start(start)).map_err(io_err(path))?;
                f.read_exact(&mut data).map_err(|e| {
                    serr(format!(
                        "column `{name}`: cannot read its {len} bytes at {start}: {e}"
                    ))
                })?;
                parquet::column::reader::get_column_reader(
                    schema.column(leaf),
                    // Values of these columns take at most 4 bytes, levels 4 more.
                    Box::new(super::pages::ZstdPages::new(
                        data,
                        rows.saturating_mul(8).saturating_add(64 << 10),
                    )),
                )
            } else {
                reader.get_column_reader(leaf).map_err(perr)?
            };
            // Reads all rows of a column into `dst`, refusing nulls.
            macro_rules! read_all {
                ($ty:ty, $col:expr, $dst:expr) => {{
                    let mut r = get_typed_column_reader::<$ty>($col);
                    let mut records = 0;
                    while records < rows {
                        defs.clear();
                        let d = if max_def > 0 { Some(&mut defs) } else { None };
                        let (rec, vals, _) = r
                            .read_records(rows - records, d, None, $dst)
                            .map_err(perr)?;
                        if rec == 0 {
                            return Err(serr(format!(
                                "column `{name}` ends after {records} of {rows} rows"
                            )));
                        }
                        if vals != rec {
                            return Err(serr(format!("column `{name}` holds nulls")));
                        }
                        records += rec;
                    }
                }};
            }
            let wrong = || serr(format!("column `{name}` has an unexpected physical type"));
            match name {
                "individual" | "sim" | "step" | "robot" => {
                    let ColumnReader::Int32ColumnReader(_) = column else {
                        return Err(wrong());
                    };
                    ints.clear();
                    read_all!(Int32Type, column, &mut ints);
                    let dst = match name {
                        "individual" => &mut out.individual,
                        "sim" => &mut out.sim,
                        "step" => &mut out.step,
                        _ => &mut out.robot,
                    };
                    dst.extend(ints.iter().map(|&v| v as u32));
                }
                "alive" => {
                    let ColumnReader::BoolColumnReader(_) = column else {
                        return Err(wrong());
                    };
                    read_all!(BoolType, column, &mut out.alive);
                }
                _ => {
                    let ColumnReader::FloatColumnReader(_) = column else {
                        return Err(wrong());
                    };
                    let dst: &mut Vec<f32> = match name {
                        "x" => &mut out.x,
                        "y" => &mut out.y,
                        "heading" => &mut out.heading,
                        "energy" => &mut out.energy,
                        _ => {
                            if let Some(i) =
                                self.task.sensor_names().iter().position(|&n| n == name)
                            {
                                &mut out.sensors[i]
                            } else if let Some(i) = EFFECTOR_NAMES.iter().position(|&n| n == name) {
                                &mut out.effectors[i]
                            } else {
                                return Err(serr(format!("unexpected column `{name}`")));
                            }
                        }
                    };
                    read_all!(FloatType, column, dst);
                    if !dst.iter().fold(true, |ok, x| ok & x.is_finite()) {
                        let (row, x) = dst
                            .iter()
                            .enumerate()
                            .find(|(_, x)| !x.is_finite())
                            .expect("a non-finite value");
                        return Err(serr(format!(
                            "column `{name}` row {row} holds {x}, expected a finite value"
                        )));
                    }
                }
            }
        }
        Ok(())
    }
}

/// The value of an INT32 column chunk whose statistics say every row holds it.
fn constant_i32(stats: Option<&parquet::file::statistics::Statistics>) -> Option<i32> {
    match stats? {
        parquet::file::statistics::Statistics::Int32(s)
            if s.null_count_opt() == Some(0)
                && s.min_opt().is_some()
                && s.min_opt() == s.max_opt() =>
        {
            s.min_opt().copied()
        }
        _ => None,
    }
}

// ---------------------------------------------------------------------------------------
// Characterisation files

/// The Arrow schema of a state-count characterisation file.
pub fn state_count_schema() -> Schema {
    Schema::new(vec![
        Field::new("individual", DataType::UInt32, false),
        Field::new("state", DataType::UInt32, false),
        Field::new("count", DataType::Float64, false),
    ])
}

/// The item field of the `values` list column.
pub fn values_item_field() -> Field {
    Field::new("item", DataType::Float64, false)
}

/// The Arrow schema of a vector characterisation file (average state, domain).
pub fn vector_schema() -> Schema {
    Schema::new(vec![
        Field::new("individual", DataType::UInt32, false),
        Field::new(
            "values",
            DataType::List(Arc::new(values_item_field())),
            false,
        ),
    ])
}

/// The Arrow schema of a Hamming characterisation file: one row per individual, its bit
/// sequence packed as bytes ([`super::BitSeq::to_bytes`]).
pub fn bits_schema() -> Schema {
    Schema::new(vec![
        Field::new("individual", DataType::UInt32, false),
        Field::new("bits", DataType::Binary, false),
    ])
}

/// Where a characterisation came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SourceInfo {
    /// File name (without directories, so the metadata does not depend on where it ran).
    pub file: String,
    /// blake3 hash of the file's bytes, hex.
    pub blake3: String,
    /// The source's own metadata (for a trace: its provenance without the genomes).
    pub metadata: serde_json::Value,
}

/// The file metadata of a characterisation file (JSON under [`META_KEY`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharMeta {
    /// The measure and its parameters (`"measure"` and `"params"` keys).
    #[serde(flatten)]
    pub measure: Measure,
    /// The distance to use between these characterisations.
    pub distance: DistanceKind,
    /// The task of the source trace.
    pub task: Task,
    /// Element names (of one window for the average state; of the canonical vector that
    /// is hashed for the state count).
    pub elements: Vec<String>,
    /// Length of every vector (`null` for state counts); for the Hamming measure, the
    /// number of bits of every sequence (sims × sampled steps × robots × bits per
    /// robot-step).
    pub length: Option<usize>,
    /// Hamming measure: the bits per robot-step (the length of `elements`); absent for
    /// the other measures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bits_per_robot_step: Option<usize>,
    /// Every individual characterised, in file order.
    pub individuals: Vec<u32>,
    /// Software that wrote the file.
    pub software: String,
    /// The source trace.
    pub source: SourceInfo,
}

/// Writer properties of the stage's outputs: ZSTD, pinned `created_by`, the metadata.
pub fn output_properties(kv: Vec<KeyValue>) -> WriterProperties {
    WriterProperties::builder()
        .set_created_by(created_by())
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).expect("level 3")))
        .set_key_value_metadata(Some(kv))
        .build()
}

/// Rows buffered before a record batch is written (fixed, so files do not depend on
/// anything but their content).
const WRITE_ROWS: usize = 1 << 16;

/// Streams characterisations, one individual at a time, into a Parquet file that appears
/// (atomically) on [`CharWriter::finish`].
pub struct CharWriter {
    path: PathBuf,
    file: AtomicFile,
    writer: Option<ArrowWriter<File>>,
    schema: SchemaRef,
    vectors: bool,
    /// A Hamming file (bit sequences; `vectors` is false).
    bits: bool,
    length: Option<usize>,
    ind: Vec<u32>,
    state: Vec<u32>,
    count: Vec<f64>,
    values: ListBuilder<Float64Builder>,
    bit_values: BinaryBuilder,
    /// Bits of every sequence, from the first one written.
    bit_len: Option<u64>,
    buffered: usize,
    individuals: Vec<u32>,
    rows: u64,
}

impl CharWriter {
    /// Opens `path` for characterisations of `measure` (vectors of length `length`; bit
    /// sequences take their length from the first one written).
    pub fn create(
        path: &Path,
        measure: &Measure,
        length: Option<usize>,
    ) -> Result<Self, CharacteriseError> {
        let (file, handle) = AtomicFile::create(path)?;
        let bits = measure.shape() == Shape::Bits;
        let vectors = measure.shape() == Shape::Vector;
        let schema = Arc::new(if bits {
            bits_schema()
        } else if vectors {
            vector_schema()
        } else {
            state_count_schema()
        });
        let writer = ArrowWriter::try_new(handle, schema.clone(), Some(output_properties(vec![])))
            .map_err(|e| parquet_err(path, e))?;
        Ok(CharWriter {
            path: path.to_path_buf(),
            file,
            writer: Some(writer),
            schema,
            vectors,
            bits,
            length,
            ind: Vec::new(),
            state: Vec::new(),
            count: Vec::new(),
            values: ListBuilder::new(Float64Builder::new())
                .with_field(Arc::new(values_item_field())),
            bit_values: BinaryBuilder::new(),
            bit_len: None,
            buffered: 0,
            individuals: Vec::new(),
            rows: 0,
        })
    }

    /// Appends the characterisation of `individual` (individuals in increasing order).
    /// A bit sequence of another length than the file's first is refused.
    pub fn push(&mut self, individual: u32, c: &Characterisation) -> Result<(), CharacteriseError> {
        match c {
            Characterisation::Bits(b) => {
                assert!(self.bits, "a bit sequence written to a non-Hamming file");
                let want = *self.bit_len.get_or_insert(b.len);
                if b.len != want {
                    return Err(CharacteriseError::Schema {
                        path: self.path.clone(),
                        what: format!(
                            "individual {individual}: a bit sequence of {} bits, expected the \
                             {want} of the file's first (every individual needs the same \
                             simulations and steps)",
                            b.len
                        ),
                    });
                }
                self.ind.push(individual);
                self.bit_values.append_value(b.to_bytes());
                self.buffered += 1;
            }
            _ => assert!(!self.bits, "not a bit sequence, written to a Hamming file"),
        }
        self.individuals.push(individual);
        match c {
            Characterisation::Bits(_) => {}
            Characterisation::StateCounts(s) => {
                assert!(!self.vectors, "state counts written to a vector file");
                for &(h, n) in &s.states {
                    self.ind.push(individual);
                    self.state.push(h);
                    self.count.push(n);
                }
                self.buffered += s.states.len();
            }
            Characterisation::Vector(v) => {
                assert!(self.vectors, "a vector written to a state-count file");
                debug_assert_eq!(Some(v.len()), self.length);
                self.ind.push(individual);
                self.values.values().append_slice(v);
                self.values.append(true);
                self.buffered += 1;
            }
        }
        if self.buffered >= WRITE_ROWS {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), CharacteriseError> {
        if self.ind.is_empty() {
            return Ok(());
        }
        let ind: ArrayRef = Arc::new(UInt32Array::from(std::mem::take(&mut self.ind)));
        let cols: Vec<ArrayRef> = if self.bits {
            vec![ind, Arc::new(self.bit_values.finish())]
        } else if self.vectors {
            vec![ind, Arc::new(self.values.finish())]
        } else {
            vec![
                ind,
                Arc::new(UInt32Array::from(std::mem::take(&mut self.state))),
                Arc::new(Float64Array::from(std::mem::take(&mut self.count))),
            ]
        };
        let rb = RecordBatch::try_new(self.schema.clone(), cols)
            .map_err(|e| parquet_err(&self.path, e))?;
        self.rows += rb.num_rows() as u64;
        self.writer
            .as_mut()
            .expect("writer open")
            .write(&rb)
            .map_err(|e| parquet_err(&self.path, e))?;
        self.buffered = 0;
        Ok(())
    }

    /// Individuals written so far.
    pub fn individuals(&self) -> &[u32] {
        &self.individuals
    }

    /// Finishes the file with `meta` (its `individuals` replaced by those written; for a
    /// Hamming file, its `length` by the sequences' bits) and renames it into place;
    /// returns (rows, bytes).
    pub fn finish(mut self, mut meta: CharMeta) -> Result<(u64, u64), CharacteriseError> {
        self.flush()?;
        meta.individuals = std::mem::take(&mut self.individuals);
        if self.bits {
            meta.length = Some(self.bit_len.unwrap_or(0) as usize);
        }
        let mut writer = self.writer.take().expect("writer open");
        writer.append_key_value_metadata(KeyValue::new(
            META_KEY.to_string(),
            serde_json::to_string(&meta).expect("metadata serialises"),
        ));
        let path = self.path.clone();
        let handle = writer.into_inner().map_err(|e| parquet_err(&path, e))?;
        handle.sync_all().map_err(io_err(&path))?;
        let bytes = handle.metadata().map_err(io_err(&path))?.len();
        drop(handle);
        let rows = self.rows;
        self.file.commit()?;
        Ok((rows, bytes))
    }
}

/// The characterisations of a file, in file order.
#[derive(Clone, Debug, PartialEq)]
pub enum Characterisations {
    /// State-count maps.
    StateCounts(Vec<StateCounts>),
    /// Vectors, all of one length.
    Vectors(Vec<Vec<f64>>),
    /// Hamming bit sequences, all of one length.
    Bits(Vec<BitSeq>),
}

impl Characterisations {
    /// Number of characterisations.
    pub fn len(&self) -> usize {
        match self {
            Characterisations::StateCounts(v) => v.len(),
            Characterisations::Vectors(v) => v.len(),
            Characterisations::Bits(v) => v.len(),
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A characterisation file read into memory.
#[derive(Clone, Debug)]
pub struct CharFile {
    /// The path read.
    pub path: PathBuf,
    /// Its metadata.
    pub meta: CharMeta,
    /// The characterisations, one per entry of `meta.individuals`.
    pub chars: Characterisations,
    /// blake3 hash of the file.
    pub blake3: String,
}

/// Whether a column of type `found` holds what `expected` describes: the same type, where
/// a list's item field may have any name and nullability (pyarrow and DuckDB name it
/// `element`, Polars and arrow-rs `item`; null items are refused when the rows are read).
fn same_column_type(found: &DataType, expected: &DataType) -> bool {
    match (found, expected) {
        (DataType::List(a), DataType::List(b)) => a.data_type() == b.data_type(),
        (a, b) => a == b,
    }
}

/// Opens a Parquet file for reading, checks that its column chunks lie inside the file
/// (a truncated file is refused here, [`crate::trace::check_chunk_ranges`]), and returns
/// the reader builder with the file metadata value under `key`, if any. The Arrow types
/// come from the Parquet schema, not from a writer's embedded Arrow schema: a list column
/// reads as a list whoever wrote it (Polars embeds large lists).
pub(crate) fn open_with_metadata(
    path: &Path,
    key: &str,
) -> Result<(ParquetRecordBatchReaderBuilder<File>, Option<String>), CharacteriseError> {
    let file = crate::store::open_input(path).map_err(io_err(path))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new_with_options(
        file,
        ArrowReaderOptions::new().with_skip_arrow_metadata(true),
    )
    .map_err(|e| parquet_err(path, e))?;
    let file_len = std::fs::metadata(path).map_err(io_err(path))?.len();
    crate::trace::check_chunk_ranges(builder.metadata(), file_len)
        .map_err(|e| parquet_err(path, e))?;
    let raw = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .and_then(|kv| kv.iter().find(|k| k.key == key))
        .and_then(|k| k.value.clone());
    Ok((builder, raw))
}

/// Reads and validates a characterisation file: schema, metadata, row order (by
/// individual, then strictly increasing state), finite positive counts, vector lengths.
pub fn read_characterisations(path: &Path) -> Result<CharFile, CharacteriseError> {
    let schema_err = |what: String| CharacteriseError::Schema {
        path: path.to_path_buf(),
        what,
    };
    let (builder, raw) = open_with_metadata(path, META_KEY)?;
    let raw = raw.ok_or_else(|| {
        schema_err(format!(
            "missing file metadata key `{META_KEY}` (not a characterisation file)"
        ))
    })?;
    let meta: CharMeta = serde_json::from_str(&raw)
        .map_err(|e| schema_err(format!("file metadata `{META_KEY}`: {e}")))?;
    meta.measure
        .validate()
        .map_err(|e| schema_err(format!("file metadata `{META_KEY}` field `params`: {e}")))?;
    if meta.distance != meta.measure.distance() {
        return Err(schema_err(format!(
            "file metadata `{META_KEY}` field `distance` is {}, but measure {} uses {}",
            meta.distance.name(),
            meta.measure.name(),
            meta.measure.distance().name()
        )));
    }
    if meta.measure.shape() == Shape::Bits {
        return read_bits(path, builder, meta);
    }
    let vectors = meta.measure.shape() == Shape::Vector;
    let expected = if vectors {
        vector_schema()
    } else {
        state_count_schema()
    };
    let found = builder.schema().clone();
    for f in expected.fields() {
        let g = found.field_with_name(f.name()).map_err(|_| {
            schema_err(format!(
                "missing column `{}` of a {} characterisation",
                f.name(),
                meta.measure.name()
            ))
        })?;
        if !same_column_type(g.data_type(), f.data_type()) {
            return Err(schema_err(format!(
                "column `{}` has type {}, expected {}",
                f.name(),
                g.data_type(),
                f.data_type()
            )));
        }
    }
    if let Some(w) = meta.individuals.windows(2).find(|w| w[0] >= w[1]) {
        return Err(schema_err(format!(
            "file metadata `{META_KEY}` field `individuals` is not strictly increasing ({} then {})",
            w[0], w[1]
        )));
    }
    let length = if vectors {
        let want = meta.measure.vector_len(meta.task);
        if meta.length != want {
            return Err(schema_err(format!(
                "file metadata `{META_KEY}` field `length` is {:?}, expected {:?} for {} on {}",
                meta.length,
                want,
                meta.measure.name(),
                meta.task
            )));
        }
        want
    } else {
        None
    };
    let reader = builder
        .with_projection(ProjectionMask::all())
        .build()
        .map_err(|e| parquet_err(path, e))?;
    let index: std::collections::BTreeMap<u32, usize> = meta
        .individuals
        .iter()
        .enumerate()
        .map(|(i, &id)| (id, i))
        .collect();
    let n = meta.individuals.len();
    let mut maps: Vec<StateCounts> = vec![StateCounts::default(); if vectors { 0 } else { n }];
    let mut vecs: Vec<Option<Vec<f64>>> = vec![None; if vectors { n } else { 0 }];
    let mut last: Option<(u32, u32)> = None;
    let mut row = 0u64;
    for rb in reader {
        let rb = rb.map_err(|e| parquet_err(path, e))?;
        let col = |name: &str| rb.column_by_name(name).expect("schema checked");
        for name in expected.fields().iter().map(|f| f.name()) {
            if col(name).null_count() > 0 {
                return Err(schema_err(format!("column `{name}` holds nulls")));
            }
        }
        let ind = col("individual")
            .as_any()
            .downcast_ref::<UInt32Array>()
            .expect("u32");
        let slot = |row: u64, id: u32| -> Result<usize, CharacteriseError> {
            index.get(&id).copied().ok_or_else(|| {
                schema_err(format!(
                    "row {row}: column `individual` = {id} is not in file metadata `{META_KEY}` field `individuals`"
                ))
            })
        };
        if vectors {
            let list = col("values")
                .as_any()
                .downcast_ref::<ListArray>()
                .expect("list");
            let values = list
                .values()
                .as_any()
                .downcast_ref::<Float64Array>()
                .ok_or_else(|| schema_err("column `values` items are not float64".into()))?;
            if values.null_count() > 0 {
                return Err(schema_err("column `values` holds null items".into()));
            }
            let offsets = list.value_offsets();
            for i in 0..rb.num_rows() {
                let id = ind.value(i);
                let k = slot(row, id)?;
                if vecs[k].is_some() {
                    return Err(schema_err(format!(
                        "row {row}: individual {id} appears twice in column `individual`"
                    )));
                }
                let v = &values.values()[offsets[i] as usize..offsets[i + 1] as usize];
                if Some(v.len()) != length {
                    return Err(schema_err(format!(
                        "row {row}: column `values` has {} values, expected {}",
                        v.len(),
                        length.unwrap_or(0)
                    )));
                }
                if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                    return Err(schema_err(format!("row {row}: column `values` holds {x}")));
                }
                vecs[k] = Some(v.to_vec());
                row += 1;
            }
        } else {
            let state = col("state")
                .as_any()
                .downcast_ref::<UInt32Array>()
                .expect("u32");
            let count = col("count")
                .as_any()
                .downcast_ref::<Float64Array>()
                .expect("f64");
            for i in 0..rb.num_rows() {
                let (id, h, c) = (ind.value(i), state.value(i), count.value(i));
                if last.is_some_and(|l| (id, h) <= l) {
                    return Err(schema_err(format!(
                        "row {row}: (individual {id}, state {h}) after {:?}; rows must be sorted by individual then state, each state once",
                        last.expect("some")
                    )));
                }
                if !(c.is_finite() && c > 0.0) {
                    return Err(schema_err(format!(
                        "row {row}: column `count` = {c}, expected a positive finite count"
                    )));
                }
                let k = slot(row, id)?;
                maps[k].states.push((h, c));
                last = Some((id, h));
                row += 1;
            }
        }
    }
    let chars = if vectors {
        let mut out = Vec::with_capacity(n);
        for (k, v) in vecs.into_iter().enumerate() {
            out.push(v.ok_or_else(|| {
                schema_err(format!(
                    "individual {} of file metadata `{META_KEY}` field `individuals` has no row",
                    meta.individuals[k]
                ))
            })?);
        }
        Characterisations::Vectors(out)
    } else {
        Characterisations::StateCounts(maps)
    };
    let blake3 = file_blake3(path)?;
    Ok(CharFile {
        path: path.to_path_buf(),
        meta,
        chars,
        blake3,
    })
}

/// The rest of [`read_characterisations`] for a Hamming file: metadata (bit names, bits
/// per robot-step, a length that is a whole number of robot-steps), the columns of
/// [`bits_schema`], one row per listed individual, each sequence `⌈length / 8⌉` bytes with
/// no 1 bit past `length`. Errors name the file and, for a row, its row group.
fn read_bits(
    path: &Path,
    builder: ParquetRecordBatchReaderBuilder<File>,
    meta: CharMeta,
) -> Result<CharFile, CharacteriseError> {
    let schema_err = |what: String| CharacteriseError::Schema {
        path: path.to_path_buf(),
        what,
    };
    let names = meta.measure.element_names(meta.task);
    if meta.elements != names {
        return Err(schema_err(format!(
            "file metadata `{META_KEY}` field `elements` is {:?}, expected the bit names {names:?} of {}",
            meta.elements, meta.task
        )));
    }
    let per_step = names.len();
    if meta.bits_per_robot_step != Some(per_step) {
        return Err(schema_err(format!(
            "file metadata `{META_KEY}` field `bits_per_robot_step` is {:?}, expected {per_step} for {}",
            meta.bits_per_robot_step, meta.task
        )));
    }
    let robot_step = per_step * meta.task.robots();
    let length = match meta.length {
        Some(l) if l % robot_step == 0 => l as u64,
        other => {
            return Err(schema_err(format!(
                "file metadata `{META_KEY}` field `length` is {other:?}, expected a number of \
                 bits divisible by the {robot_step} of one step of {} robots",
                meta.task.robots()
            )));
        }
    };
    if let Some(w) = meta.individuals.windows(2).find(|w| w[0] >= w[1]) {
        return Err(schema_err(format!(
            "file metadata `{META_KEY}` field `individuals` is not strictly increasing ({} then {})",
            w[0], w[1]
        )));
    }
    let expected = bits_schema();
    let found = builder.schema().clone();
    for f in expected.fields() {
        let g = found.field_with_name(f.name()).map_err(|_| {
            schema_err(format!(
                "missing column `{}` of a hamming characterisation",
                f.name()
            ))
        })?;
        if g.data_type() != f.data_type() {
            return Err(schema_err(format!(
                "column `{}` has type {}, expected {}",
                f.name(),
                g.data_type(),
                f.data_type()
            )));
        }
    }
    // First row of every row group, to name the row group of a faulty row.
    let starts: Vec<u64> = builder
        .metadata()
        .row_groups()
        .iter()
        .scan(0u64, |at, rg| {
            let s = *at;
            *at += rg.num_rows().max(0) as u64;
            Some(s)
        })
        .collect();
    let row_group = |row: u64| starts.partition_point(|&s| s <= row).saturating_sub(1);
    let reader = builder
        .with_projection(ProjectionMask::all())
        .build()
        .map_err(|e| parquet_err(path, e))?;
    let n = meta.individuals.len();
    let mut seqs: Vec<Option<BitSeq>> = vec![None; n];
    let mut row = 0u64;
    for rb in reader {
        let rb = rb.map_err(|e| parquet_err(path, e))?;
        let col = |name: &str| rb.column_by_name(name).expect("schema checked");
        for name in ["individual", "bits"] {
            if col(name).null_count() > 0 {
                return Err(schema_err(format!(
                    "row group {}: column `{name}` holds nulls",
                    row_group(row)
                )));
            }
        }
        let ind = col("individual")
            .as_any()
            .downcast_ref::<UInt32Array>()
            .expect("u32");
        let bits = col("bits")
            .as_any()
            .downcast_ref::<BinaryArray>()
            .expect("binary");
        for i in 0..rb.num_rows() {
            let id = ind.value(i);
            let at = |what: String| {
                schema_err(format!("row group {}, row {row}: {what}", row_group(row)))
            };
            let k = meta
                .individuals
                .binary_search(&id)
                .map_err(|_| {
                    at(format!(
                        "column `individual` = {id} is not in file metadata `{META_KEY}` field `individuals`"
                    ))
                })?;
            if seqs[k].is_some() {
                return Err(at(format!(
                    "individual {id} appears twice in column `individual`"
                )));
            }
            let b = BitSeq::from_bytes(bits.value(i), length)
                .map_err(|e| at(format!("column `bits`: {e}")))?;
            seqs[k] = Some(b);
            row += 1;
        }
    }
    let mut out = Vec::with_capacity(n);
    for (k, b) in seqs.into_iter().enumerate() {
        out.push(b.ok_or_else(|| {
            schema_err(format!(
                "individual {} of file metadata `{META_KEY}` field `individuals` has no row",
                meta.individuals[k]
            ))
        })?);
    }
    let blake3 = file_blake3(path)?;
    Ok(CharFile {
        path: path.to_path_buf(),
        meta,
        chars: Characterisations::Bits(out),
        blake3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::{AverageStateParams, FilterStage, StateCountParams};

    fn meta(measure: Measure) -> CharMeta {
        CharMeta {
            distance: measure.distance(),
            length: measure.vector_len(Task::Aggregation),
            bits_per_robot_step: measure.bits_per_robot_step(Task::Aggregation),
            measure,
            task: Task::Aggregation,
            elements: vec!["a".into()],
            individuals: vec![],
            software: created_by(),
            source: SourceInfo {
                file: "t.parquet".into(),
                blake3: "00".into(),
                metadata: serde_json::json!({"task": "aggregation"}),
            },
        }
    }

    /// Writes `batches` as a trace with writer properties `props` (plus the trace key).
    fn write_with(
        path: &Path,
        task: Task,
        batches: &[TraceBatch],
        props: parquet::file::properties::WriterPropertiesBuilder,
    ) {
        let schema = Arc::new(crate::trace::schema(task));
        let meta = serde_json::json!({"task": task.name(), "steps": 50});
        let props = props
            .set_key_value_metadata(Some(vec![KeyValue::new(
                crate::trace::META_KEY.to_string(),
                meta.to_string(),
            )]))
            .build();
        let mut w =
            ArrowWriter::try_new(File::create(path).unwrap(), schema.clone(), Some(props)).unwrap();
        for b in batches {
            w.write(&b.to_record_batch(&schema)).unwrap();
            w.flush().unwrap();
        }
        w.close().unwrap();
    }

    #[test]
    fn projected_reading_equals_the_trace_reader_for_any_layout() {
        use parquet::file::properties::{WriterProperties, WriterVersion};
        let dir = std::env::temp_dir().join(format!("swarmtrace-pages-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for task in Task::ALL {
            let net = crate::controller::network::Network::new(
                &crate::controller::genome::Genome::random(task, 103),
            );
            let batches: Vec<TraceBatch> = (0..3)
                .map(|k| {
                    let mut b = TraceBatch::with_capacity(task, 0);
                    crate::sim::simulate_network(
                        task,
                        &crate::model::setting::Setting::default(),
                        &net,
                        9 + k as u64,
                        50,
                        (k / 2, k % 2),
                        &mut b,
                    );
                    b
                })
                .collect();
            let zstd = || Compression::ZSTD(ZstdLevel::try_new(1).unwrap());
            let layouts = [
                (
                    "trace writer",
                    crate::trace::writer_properties(task, vec![]).into_builder(),
                ),
                (
                    "zstd v1 pages",
                    WriterProperties::builder().set_compression(zstd()),
                ),
                (
                    "zstd v2 small dictionary pages",
                    WriterProperties::builder()
                        .set_compression(zstd())
                        .set_writer_version(WriterVersion::PARQUET_2_0)
                        .set_dictionary_enabled(true)
                        .set_data_page_size_limit(64)
                        .set_write_batch_size(16),
                ),
                (
                    "uncompressed",
                    WriterProperties::builder().set_compression(Compression::UNCOMPRESSED),
                ),
            ];
            let mut all: Vec<&'static str> = ID_COLUMNS.to_vec();
            all.extend(["x", "y", "heading", "alive"]);
            if task.has_energy() {
                all.push("energy");
            }
            all.extend(task.sensor_names());
            all.extend(EFFECTOR_NAMES);
            for (name, props) in layouts {
                let p = dir.join(format!("{task}-{}.parquet", name.replace(' ', "-")));
                write_with(&p, task, &batches, props);
                let tr = crate::trace::TraceReader::open(&p).unwrap();
                let pt = ProjectedTrace::open(&p, task, &all).unwrap();
                assert_eq!(pt.num_row_groups(), 3, "{name}");
                let mut b = TraceBatch::default();
                for (g, want) in batches.iter().enumerate() {
                    pt.read_row_group(g, &mut b).unwrap();
                    assert_eq!(
                        b,
                        tr.read_row_group(g).unwrap(),
                        "{task} {name} row group {g}"
                    );
                    assert_eq!(&b, want, "{task} {name} row group {g}");
                }
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn metadata_round_trips_with_flattened_measure() {
        let m = meta(Measure::StateCount(StateCountParams {
            k: 2,
            filter: 0.5,
            filter_stage: FilterStage::PerSim,
        }));
        let j = serde_json::to_value(&m).unwrap();
        assert_eq!(j["measure"], "state-count");
        assert_eq!(j["params"]["filter-stage"], "per-sim");
        assert_eq!(j["distance"], "bray-curtis");
        let back: CharMeta = serde_json::from_value(j).unwrap();
        assert_eq!(back, m);
        let d = meta(Measure::Domain);
        let back: CharMeta = serde_json::from_str(&serde_json::to_string(&d).unwrap()).unwrap();
        assert_eq!(back, d);
    }

    #[test]
    fn files_round_trip() {
        let dir = std::env::temp_dir().join(format!("swarmtrace-charfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("sc.parquet");
        let m = Measure::StateCount(StateCountParams::default());
        let mut w = CharWriter::create(&p, &m, None).unwrap();
        let a = StateCounts {
            states: vec![(1, 0.5), (7, 2.0)],
        };
        w.push(3, &Characterisation::StateCounts(a.clone()))
            .unwrap();
        w.push(4, &Characterisation::StateCounts(StateCounts::default()))
            .unwrap();
        w.push(9, &Characterisation::StateCounts(a.clone()))
            .unwrap();
        let (rows, _) = w.finish(meta(m)).unwrap();
        assert_eq!(rows, 4);
        let f = read_characterisations(&p).unwrap();
        assert_eq!(f.meta.individuals, vec![3, 4, 9]);
        assert_eq!(
            f.chars,
            Characterisations::StateCounts(vec![a.clone(), StateCounts::default(), a])
        );

        let p = dir.join("as.parquet");
        let m = Measure::AverageState(AverageStateParams { windows: 1 });
        let mut w = CharWriter::create(&p, &m, Some(12)).unwrap();
        let v: Vec<f64> = (0..12).map(|i| i as f64 / 12.0).collect();
        w.push(0, &Characterisation::Vector(v.clone())).unwrap();
        w.push(1, &Characterisation::Vector(v.clone())).unwrap();
        w.finish(meta(m)).unwrap();
        let f = read_characterisations(&p).unwrap();
        assert_eq!(f.chars, Characterisations::Vectors(vec![v.clone(), v]));
        let arrow = ParquetRecordBatchReaderBuilder::try_new(crate::store::open_input(&p).unwrap())
            .unwrap();
        assert_eq!(
            arrow.schema().fields(),
            vector_schema().fields(),
            "the written schema is the declared one"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
