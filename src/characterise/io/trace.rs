//! Reading a trace for characterisation: only the columns the measures need
//! ([`measure_columns`]), row group by row group, from any thread ([`ProjectedTrace`]),
//! with parquet's column readers decoding straight into a [`TraceBatch`] and ZSTD chunks
//! going through the own page reader ([`crate::characterise::pages`]).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::arrow::arrow_reader::{ArrowReaderMetadata, ArrowReaderOptions};
use parquet::column::reader::ColumnReader;
use parquet::file::reader::RowGroupReader;

use super::{CharacteriseError, io_err, parquet_err};
use crate::characterise::Measure;
use crate::model::task::{EFFECTOR_NAMES, Task};
use crate::trace::{ID_COLUMNS, TraceBatch};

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
        use parquet::column::reader::get_typed_column_reader;
        use parquet::data_type::{BoolType, FloatType, Int32Type};
        use parquet::file::metadata::page_index::RowGroupPageIndex;
        use parquet::file::properties::ReaderProperties;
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
            let column = self.column_reader(index, (name, leaf), rows, &file, &reader)?;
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
                    let dst = float_column(out, self.task, name)
                        .ok_or_else(|| serr(format!("unexpected column `{name}`")))?;
                    read_all!(FloatType, column, dst);
                    if let Some((row, x)) = first_non_finite(dst) {
                        return Err(serr(format!(
                            "column `{name}` row {row} holds {x}, expected a finite value"
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// The reader of column `name` (leaf `leaf`) of row group `index`: a ZSTD chunk is read
    /// whole, after checking it lies inside the file, and decoded by the own page reader
    /// ([`crate::characterise::pages::ZstdPages`]); any other chunk by parquet's.
    fn column_reader(
        &self,
        index: usize,
        (name, leaf): (&str, usize),
        rows: usize,
        file: &File,
        reader: &dyn RowGroupReader,
    ) -> Result<ColumnReader, CharacteriseError> {
        let path = &self.path;
        let serr = |what: String| CharacteriseError::Schema {
            path: path.clone(),
            what: format!("row group {index}: {what}"),
        };
        let meta = self.meta.metadata();
        let chunk = meta.row_group(index).column(leaf);
        if !matches!(chunk.compression(), parquet::basic::Compression::ZSTD(_)) {
            return reader
                .get_column_reader(leaf)
                .map_err(|e| CharacteriseError::Parquet {
                    path: path.clone(),
                    message: format!("row group {index}: {e}"),
                });
        }
        let (start, len) = chunk.byte_range();
        if start.checked_add(len).is_none_or(|end| end > self.file_len) {
            return Err(serr(format!(
                "column `{name}`: its chunk ({len} bytes at {start}) runs past the end \
                 of the {}-byte file",
                self.file_len
            )));
        }
        let mut data = vec![0u8; usize::try_from(len).map_err(|_| serr("chunk size".into()))?];
        let mut f: &File = file;
        f.seek(SeekFrom::Start(start)).map_err(io_err(path))?;
        f.read_exact(&mut data).map_err(|e| {
            serr(format!(
                "column `{name}`: cannot read its {len} bytes at {start}: {e}"
            ))
        })?;
        Ok(parquet::column::reader::get_column_reader(
            meta.file_metadata().schema_descr().column(leaf),
            // Values of these columns take at most 4 bytes, levels 4 more.
            Box::new(crate::characterise::pages::ZstdPages::new(
                data,
                rows.saturating_mul(8).saturating_add(64 << 10),
            )),
        ))
    }
}

/// The f32 column `name` of `out` (a trace of `task`), if it has one.
fn float_column<'a>(out: &'a mut TraceBatch, task: Task, name: &str) -> Option<&'a mut Vec<f32>> {
    Some(match name {
        "x" => &mut out.x,
        "y" => &mut out.y,
        "heading" => &mut out.heading,
        "energy" => &mut out.energy,
        _ => {
            if let Some(i) = task.sensor_names().iter().position(|&n| n == name) {
                &mut out.sensors[i]
            } else if let Some(i) = EFFECTOR_NAMES.iter().position(|&n| n == name) {
                &mut out.effectors[i]
            } else {
                return None;
            }
        }
    })
}

/// The first value of `values` that is not finite, with its row (a branch-free check of
/// the whole column first).
fn first_non_finite(values: &[f32]) -> Option<(usize, f32)> {
    if values.iter().fold(true, |ok, x| ok & x.is_finite()) {
        return None;
    }
    let (row, x) = values
        .iter()
        .enumerate()
        .find(|(_, x)| !x.is_finite())
        .expect("a non-finite value");
    Some((row, *x))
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

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::arrow::ArrowWriter;
    use parquet::basic::{Compression, ZstdLevel};
    use parquet::file::metadata::KeyValue;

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
}
