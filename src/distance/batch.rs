//! The `distances` command: the matrix between the individuals of a characterisation file
//! and those of the same file followed by a second one (e.g. an archive), as long rows
//! (`row`, `col`, `distance`) in row-major order; schema in `schemas/distances.json`.
//!
//! `row` indexes the first file's individuals in file order; `col` indexes the first
//! file's individuals and then the second file's. The individual ids of both axes are in
//! the file metadata ([`DistMeta`]). The distance comes from the characterisations'
//! metadata; two files of different measures, parameters or tasks are refused.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, RecordBatch, UInt32Array};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::file::metadata::KeyValue;
use serde::{Deserialize, Serialize};

use crate::characterise::batch::file_name;
use crate::characterise::io::{
    CharFile, Characterisations, CharacteriseError, SourceInfo, check_output_path,
    output_properties, read_characterisations,
};
use crate::characterise::io::{CharMeta, FileMeasure};
use crate::distance::{DistanceKind, ShapeError, bits_matrix, state_count_matrix, vector_matrix};
use crate::model::task::Task;
use crate::trace::{AtomicFile, TraceError, created_by};

/// File metadata key of a distances file.
pub const META_KEY: &str = "swarmtrace.distances";

/// Errors of the distance stage; each names the files and the field at fault.
#[derive(Debug, thiserror::Error)]
pub enum DistanceError {
    /// A characterisation file could not be read.
    #[error(transparent)]
    Chars(#[from] CharacteriseError),
    /// The two files cannot be compared.
    #[error("{chars} and --against {against}: file metadata field `{field}` differs ({a} vs {b})")]
    Mismatch {
        /// The first file.
        chars: PathBuf,
        /// The second file.
        against: PathBuf,
        /// The metadata field that differs.
        field: &'static str,
        /// Its value in the first file.
        a: String,
        /// Its value in the second file.
        b: String,
    },
    /// Vectors or bit sequences of different lengths.
    #[error("{chars}: {error}")]
    Shape {
        /// The files involved.
        chars: String,
        /// What is wrong.
        error: ShapeError,
    },
    /// The output could not be written.
    #[error("{path}: {message}")]
    Write {
        /// The output file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// Creating or renaming the output failed.
    #[error(transparent)]
    Output(#[from] TraceError),
    /// The matrix would not fit the memory budget ([`crate::model::bounds`]).
    #[error("{chars}: {source}")]
    TooLarge {
        /// The files involved.
        chars: String,
        /// The bound exceeded.
        source: crate::model::bounds::BoundError,
    },
    /// A distance is not finite (values so large that the sum overflows): nothing is
    /// written.
    #[error(
        "{chars}: the distance of row {row} (individual {row_individual}) to column {col} (individual {col_individual}) is {value}; a distance matrix holds finite values only (are the characterisations' values finite and of a sensible size?)"
    )]
    NonFinite {
        /// The files involved.
        chars: String,
        /// Matrix row.
        row: usize,
        /// Matrix column.
        col: usize,
        /// The row's individual.
        row_individual: u32,
        /// The column's individual.
        col_individual: u32,
        /// The value.
        value: f64,
    },
}

/// The file metadata of a distances file (JSON under [`META_KEY`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistMeta {
    /// The distance.
    pub distance: DistanceKind,
    /// The measure and parameters of the characterisations (a measure of the table's, or
    /// an external one).
    #[serde(flatten)]
    pub measure: FileMeasure,
    /// The task.
    pub task: Task,
    /// Number of matrix rows (individuals of `chars`).
    pub rows: u32,
    /// Number of matrix columns (individuals of `chars`, then of `against`).
    pub cols: u32,
    /// Individual id of each row.
    pub row_individuals: Vec<u32>,
    /// Individual id of each column.
    pub col_individuals: Vec<u32>,
    /// The first characterisation file.
    pub chars: SourceInfo,
    /// The second one, if given.
    pub against: Option<SourceInfo>,
    /// Software that wrote the file.
    pub software: String,
}

/// The Arrow schema of a distances file.
pub fn distances_schema() -> Schema {
    Schema::new(vec![
        Field::new("row", DataType::UInt32, false),
        Field::new("col", DataType::UInt32, false),
        Field::new("distance", DataType::Float64, false),
    ])
}

/// File name, blake3 hash and metadata (without the trace summary and individuals) of a
/// characterisation file.
fn source(f: &CharFile) -> SourceInfo {
    let mut m = serde_json::to_value(&f.meta).expect("metadata serialises");
    if let Some(o) = m.as_object_mut() {
        o.remove("source");
        o.remove("individuals");
    }
    SourceInfo {
        file: file_name(&f.path),
        blake3: f.blake3.clone(),
        metadata: m,
    }
}

fn check_same(a: &CharFile, b: &CharFile) -> Result<(), DistanceError> {
    let mismatch = |field, x: String, y: String| DistanceError::Mismatch {
        chars: a.path.clone(),
        against: b.path.clone(),
        field,
        a: x,
        b: y,
    };
    let (ma, mb): (&CharMeta, &CharMeta) = (&a.meta, &b.meta);
    if ma.measure.name() != mb.measure.name() {
        return Err(mismatch(
            "measure",
            ma.measure.name().into(),
            mb.measure.name().into(),
        ));
    }
    if ma.measure != mb.measure {
        return Err(mismatch(
            "params",
            ma.measure.params_json().to_string(),
            mb.measure.params_json().to_string(),
        ));
    }
    if ma.task != mb.task {
        return Err(mismatch("task", ma.task.to_string(), mb.task.to_string()));
    }
    Ok(())
}

/// The matrix of a file against itself and an optional second file, row-major.
pub fn compute(chars: &CharFile, against: Option<&CharFile>) -> Result<Vec<f64>, DistanceError> {
    if let Some(b) = against {
        check_same(chars, b)?;
    }
    let names = match against {
        Some(b) => format!("{} and {}", chars.path.display(), b.path.display()),
        None => chars.path.display().to_string(),
    };
    let d = match (&chars.chars, against.map(|b| &b.chars)) {
        (Characterisations::StateCounts(a), None) => state_count_matrix(a, &[]),
        (Characterisations::StateCounts(a), Some(Characterisations::StateCounts(b))) => {
            state_count_matrix(a, b)
        }
        (Characterisations::Vectors(a), None) => vector_matrix(chars.meta.distance, a, &[])
            .map_err(|error| DistanceError::Shape {
                chars: names.clone(),
                error,
            })?,
        (Characterisations::Vectors(a), Some(Characterisations::Vectors(b))) => {
            vector_matrix(chars.meta.distance, a, b).map_err(|error| DistanceError::Shape {
                chars: names.clone(),
                error,
            })?
        }
        (Characterisations::Bits(a), b) => {
            let b: &[_] = match b {
                Some(Characterisations::Bits(b)) => b,
                None => &[],
                _ => unreachable!("the measures were checked equal"),
            };
            bits_matrix(a, b).map_err(|error| DistanceError::Shape {
                chars: names.clone(),
                error,
            })?
        }
        _ => unreachable!("the measures were checked equal"),
    };
    if !d.iter().fold(true, |ok, x| ok & x.is_finite()) {
        let i = d
            .iter()
            .position(|x| !x.is_finite())
            .expect("a non-finite value");
        let cols = chars.meta.individuals.len() + against.map_or(0, |b| b.meta.individuals.len());
        let (row, col) = (i / cols, i % cols);
        let individual = |c: usize| match c.checked_sub(chars.meta.individuals.len()) {
            None => chars.meta.individuals[c],
            Some(j) => {
                against
                    .expect("a column past the rows' file")
                    .meta
                    .individuals[j]
            }
        };
        return Err(DistanceError::NonFinite {
            chars: names,
            row,
            col,
            row_individual: individual(row),
            col_individual: individual(col),
            value: d[i],
        });
    }
    Ok(d)
}

/// What a `distances` run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct DistancesReport {
    /// Matrix rows.
    pub rows: usize,
    /// Matrix columns.
    pub cols: usize,
    /// The distance used.
    pub distance: DistanceKind,
    /// Bytes written.
    pub bytes: u64,
}

/// Reads the files, computes the matrix and writes it to `out` (atomically).
pub fn run(
    chars: &Path,
    against: Option<&Path>,
    out: &Path,
) -> Result<DistancesReport, DistanceError> {
    run_in(chars, against, out, None)
}

/// [`run`] writing inside `own`, a directory the caller owns (`recharacterise`'s output),
/// which the output checks then accept.
pub fn run_in(
    chars: &Path,
    against: Option<&Path>,
    out: &Path,
    own: Option<&Path>,
) -> Result<DistancesReport, DistanceError> {
    check_output_path(out)?;
    let mut inputs = vec![chars];
    inputs.extend(against);
    crate::store::output::check_output_file_in(out, &inputs, own)
        .map_err(CharacteriseError::from)?;
    let a = read_characterisations(chars)?;
    let b = against.map(read_characterisations).transpose()?;
    let (n, m) = (
        a.meta.individuals.len() as u64,
        b.as_ref().map_or(0, |b| b.meta.individuals.len() as u64),
    );
    crate::model::bounds::check_matrix("individuals (matrix rows)", n, n + m).map_err(
        |source| DistanceError::TooLarge {
            chars: match against {
                Some(b) => format!("{} and {}", chars.display(), b.display()),
                None => chars.display().to_string(),
            },
            source,
        },
    )?;
    let d = compute(&a, b.as_ref())?;
    let rows = a.chars.len();
    let cols = rows + b.as_ref().map_or(0, |b| b.chars.len());
    let mut col_individuals = a.meta.individuals.clone();
    if let Some(b) = &b {
        col_individuals.extend(&b.meta.individuals);
    }
    let meta = DistMeta {
        distance: a.meta.distance,
        measure: a.meta.measure.clone(),
        task: a.meta.task,
        rows: rows as u32,
        cols: cols as u32,
        row_individuals: a.meta.individuals.clone(),
        col_individuals,
        chars: source(&a),
        against: b.as_ref().map(source),
        software: created_by(),
    };
    let bytes = write(out, &d, rows, cols, &meta)?;
    Ok(DistancesReport {
        rows,
        cols,
        distance: a.meta.distance,
        bytes,
    })
}

/// Cells per record batch written (fixed, so the file depends only on its content).
const WRITE_ROWS: usize = 1 << 16;

fn write(
    out: &Path,
    d: &[f64],
    rows: usize,
    cols: usize,
    meta: &DistMeta,
) -> Result<u64, DistanceError> {
    let werr = |e: &dyn std::fmt::Display| DistanceError::Write {
        path: out.to_path_buf(),
        message: e.to_string(),
    };
    let (file, handle) = AtomicFile::create(out)?;
    let schema: SchemaRef = Arc::new(distances_schema());
    let kv = vec![KeyValue::new(
        META_KEY.to_string(),
        serde_json::to_string(meta).expect("metadata serialises"),
    )];
    let mut w = ArrowWriter::try_new(handle, schema.clone(), Some(output_properties(kv)))
        .map_err(|e| werr(&e))?;
    let total = rows * cols;
    let mut start = 0;
    while start < total {
        let end = (start + WRITE_ROWS).min(total);
        let r: Vec<u32> = (start..end).map(|i| (i / cols) as u32).collect();
        let c: Vec<u32> = (start..end).map(|i| (i % cols) as u32).collect();
        let cols_: Vec<ArrayRef> = vec![
            Arc::new(UInt32Array::from(r)),
            Arc::new(UInt32Array::from(c)),
            Arc::new(Float64Array::from(d[start..end].to_vec())),
        ];
        let rb = RecordBatch::try_new(schema.clone(), cols_).map_err(|e| werr(&e))?;
        w.write(&rb).map_err(|e| werr(&e))?;
        start = end;
    }
    let handle = w.into_inner().map_err(|e| werr(&e))?;
    handle.sync_all().map_err(|e| werr(&e))?;
    let bytes = handle.metadata().map_err(|e| werr(&e))?.len();
    drop(handle);
    file.commit()?;
    Ok(bytes)
}

/// A distances file read back: its metadata and its cells, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct DistFile {
    /// The file, as given.
    pub path: PathBuf,
    /// Its metadata.
    pub meta: DistMeta,
    /// `meta.rows × meta.cols` distances, row-major.
    pub values: Vec<f64>,
}

/// Reads a distances file written by [`run`]: the metadata under [`META_KEY`], the
/// columns of [`distances_schema`] and every cell once in row-major order, each finite
/// and ≥ 0. A file of another kind, a truncated file, a missing or extra cell, or a NaN
/// is an error naming the file (and the cell).
pub fn read_distances(path: &Path) -> Result<DistFile, DistanceError> {
    use crate::characterise::io::parquet_err;
    let (builder, raw) = crate::characterise::io::open_with_metadata(path, META_KEY)?;
    let raw = raw.ok_or_else(|| {
        schema_err(
            path,
            format!(
                "missing file metadata key `{META_KEY}` (not a distances file written by `swarmtrace distances`)"
            ),
        )
    })?;
    let meta: DistMeta = serde_json::from_str(&raw)
        .map_err(|e| schema_err(path, format!("file metadata `{META_KEY}`: {e}")))?;
    check_shape(path, &meta)?;
    let (rows, cols) = (meta.rows as usize, meta.cols as usize);
    check_columns(path, builder.schema())?;
    let total = rows * cols;
    // The cells the metadata claims are checked against the rows the file holds before
    // anything is allocated for them.
    let held = builder.metadata().file_metadata().num_rows();
    if held != total as i64 {
        return Err(schema_err(
            path,
            format!(
                "file metadata `{META_KEY}` claims a {rows} × {cols} matrix ({total} cells), but the file holds {held} rows"
            ),
        ));
    }
    // The rows are what `compare` aligns by individual: each at most once. (Columns may
    // repeat one: `distances --against` the same file.)
    let mut seen = std::collections::BTreeSet::new();
    if let Some(dup) = meta.row_individuals.iter().find(|&&i| !seen.insert(i)) {
        return Err(schema_err(
            path,
            format!(
                "file metadata `{META_KEY}`: individual {dup} appears twice among the row individuals"
            ),
        ));
    }
    let reader = builder.build().map_err(|e| parquet_err(path, e))?;
    let values = read_cells(path, reader, rows, cols)?;
    Ok(DistFile {
        path: path.to_path_buf(),
        meta,
        values,
    })
}

/// The error of a distances file `path` that is not what [`read_distances`] reads.
fn schema_err(path: &Path, what: String) -> DistanceError {
    DistanceError::Chars(CharacteriseError::Schema {
        path: path.to_path_buf(),
        what,
    })
}

/// Checks the metadata's matrix: one row and one column individual per row and column,
/// the row individuals first among the columns, and a matrix within its bounds.
fn check_shape(path: &Path, meta: &DistMeta) -> Result<(), DistanceError> {
    let (rows, cols) = (meta.rows as usize, meta.cols as usize);
    if meta.row_individuals.len() != rows || meta.col_individuals.len() != cols {
        return Err(schema_err(
            path,
            format!(
                "file metadata `{META_KEY}`: {} row and {} column individuals for a {rows} × {cols} matrix",
                meta.row_individuals.len(),
                meta.col_individuals.len()
            ),
        ));
    }
    if cols < rows || meta.col_individuals[..rows] != meta.row_individuals[..] {
        return Err(schema_err(
            path,
            format!(
                "file metadata `{META_KEY}`: the first {rows} column individuals are not the row individuals"
            ),
        ));
    }
    crate::model::bounds::check_matrix("matrix rows", rows as u64, cols as u64).map_err(
        |source| DistanceError::TooLarge {
            chars: path.display().to_string(),
            source,
        },
    )?;
    Ok(())
}

/// Checks that the file's schema `found` holds every column of [`distances_schema`], of
/// its type.
fn check_columns(path: &Path, found: &SchemaRef) -> Result<(), DistanceError> {
    let expected = distances_schema();
    for f in expected.fields() {
        let g = found
            .field_with_name(f.name())
            .map_err(|_| schema_err(path, format!("missing column `{}`", f.name())))?;
        if g.data_type() != f.data_type() {
            return Err(schema_err(
                path,
                format!(
                    "column `{}` has type {}, expected {}",
                    f.name(),
                    g.data_type(),
                    f.data_type()
                ),
            ));
        }
    }
    Ok(())
}

/// Reads the `rows × cols` cells of a distances file: no nulls, every cell once in
/// row-major order, each finite and ≥ 0.
fn read_cells(
    path: &Path,
    reader: impl Iterator<Item = Result<RecordBatch, arrow_schema::ArrowError>>,
    rows: usize,
    cols: usize,
) -> Result<Vec<f64>, DistanceError> {
    use arrow_array::Array;

    use crate::characterise::io::parquet_err;
    let bad = |what: String| schema_err(path, what);
    let total = rows * cols;
    let mut values = Vec::with_capacity(total);
    for rb in reader {
        let rb = rb.map_err(|e| parquet_err(path, e))?;
        let col = |name: &str| rb.column_by_name(name).expect("schema checked");
        for name in ["row", "col", "distance"] {
            if col(name).null_count() > 0 {
                return Err(bad(format!("column `{name}` holds nulls")));
            }
        }
        let r = col("row")
            .as_any()
            .downcast_ref::<UInt32Array>()
            .expect("u32");
        let c = col("col")
            .as_any()
            .downcast_ref::<UInt32Array>()
            .expect("u32");
        let d = col("distance")
            .as_any()
            .downcast_ref::<Float64Array>()
            .expect("f64");
        for i in 0..rb.num_rows() {
            let at = values.len();
            if at >= total {
                return Err(bad(format!(
                    "more than the {total} cells of a {rows} × {cols} matrix"
                )));
            }
            let (row, cl, v) = (r.value(i) as usize, c.value(i) as usize, d.value(i));
            if (row, cl) != (at / cols, at % cols) {
                return Err(bad(format!(
                    "cell {at} is (row {row}, col {cl}), expected (row {}, col {}): cells must be in row-major order, each once",
                    at / cols,
                    at % cols
                )));
            }
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(format!(
                    "the distance at row {row}, col {cl} is {v}; expected a finite value ≥ 0"
                )));
            }
            values.push(v);
        }
    }
    if values.len() != total {
        return Err(bad(format!(
            "{} cells, expected the {total} of a {rows} × {cols} matrix",
            values.len()
        )));
    }
    Ok(values)
}
