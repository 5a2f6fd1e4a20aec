//! Reading characterisation files back: [`read_characterisations`] checks the schema, the
//! metadata and every row (order, counts, lengths, bits) and returns a [`CharFile`];
//! `open_with_metadata` is the shared opening step (also used by the distance files).

use std::fs::File;
use std::path::{Path, PathBuf};

use std::collections::BTreeMap;

use arrow_array::{Array, BinaryArray, Float64Array, ListArray, RecordBatch, UInt32Array};
use arrow_schema::{DataType, Schema};
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{ArrowReaderOptions, ParquetRecordBatchReaderBuilder};

use super::schema::{
    CharMeta, ExternalCharMeta, FileMeasure, bits_schema, state_count_schema, vector_schema,
};
use super::{CharacteriseError, META_KEY, file_blake3, io_err, parquet_err};
use crate::characterise::{BitSeq, Shape, StateCounts};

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

    /// One [`Characterisation`](crate::characterise::Characterisation) per entry, in file
    /// order: what novelty and the distances take.
    pub fn into_each(self) -> Vec<crate::characterise::Characterisation> {
        use crate::characterise::Characterisation as C;
        match self {
            Characterisations::StateCounts(v) => v.into_iter().map(C::StateCounts).collect(),
            Characterisations::Vectors(v) => v.into_iter().map(C::Vector).collect(),
            Characterisations::Bits(v) => v.into_iter().map(C::Bits).collect(),
        }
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
    let meta = read_meta(path, raw)?;
    if meta.measure.shape() == Shape::Bits {
        return read_bits(path, builder, meta);
    }
    let vectors = meta.measure.shape() == Shape::Vector;
    let expected = if vectors {
        vector_schema()
    } else {
        state_count_schema()
    };
    check_columns(path, builder.schema(), &expected, meta.measure.name())?;
    check_individuals(path, &meta)?;
    let length = if vectors {
        let want = match &meta.measure {
            FileMeasure::Builtin(m) => format!("{:?}", m.vector_len(meta.task)),
            // An external measure's length is its program's: any, one for every vector.
            FileMeasure::External(_) => "at least 1".into(),
        };
        let ok = match &meta.measure {
            FileMeasure::Builtin(m) => meta.length == m.vector_len(meta.task),
            FileMeasure::External(_) => meta.length.is_some_and(|l| l >= 1),
        };
        if !ok {
            return Err(schema_err(format!(
                "file metadata `{META_KEY}` field `length` is {:?}, expected {want} for {} on {}",
                meta.length,
                meta.measure.name(),
                meta.task
            )));
        }
        meta.length
    } else {
        None
    };
    let reader = builder
        .with_projection(ProjectionMask::all())
        .build()
        .map_err(|e| parquet_err(path, e))?;
    let index: BTreeMap<u32, usize> = meta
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
    // An external program's counts may be 0 (its contract: finite and non-negative).
    let zero_ok = meta.measure.builtin().is_none();
    for rb in reader {
        let rb = rb.map_err(|e| parquet_err(path, e))?;
        let col = |name: &str| rb.column_by_name(name).expect("schema checked");
        for name in expected.fields().iter().map(|f| f.name()) {
            if col(name).null_count() > 0 {
                return Err(schema_err(format!("column `{name}` holds nulls")));
            }
        }
        if vectors {
            read_vector_rows(path, &rb, &index, length, &mut vecs, &mut row)?;
        } else {
            read_state_rows(path, &rb, &index, &mut maps, &mut last, &mut row, zero_ok)?;
        }
    }
    let chars = if vectors {
        Characterisations::Vectors(every_row(path, &meta, vecs)?)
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

/// The file metadata under [`META_KEY`], parsed, its parameters valid and its distance the
/// measure's.
fn read_meta(path: &Path, raw: Option<String>) -> Result<CharMeta, CharacteriseError> {
    let schema_err = |what: String| CharacteriseError::Schema {
        path: path.to_path_buf(),
        what,
    };
    let raw = raw.ok_or_else(|| {
        schema_err(format!(
            "missing file metadata key `{META_KEY}` (not a characterisation file)"
        ))
    })?;
    let parse_err = |e: serde_json::Error| schema_err(format!("file metadata `{META_KEY}`: {e}"));
    let value: serde_json::Value = serde_json::from_str(&raw).map_err(parse_err)?;
    // An external measure's file has metadata of its own form (no element names).
    let meta: CharMeta = if value["measure"] == crate::characterise::ExternalMeasure::NAME {
        serde_json::from_value::<ExternalCharMeta>(value)
            .map_err(parse_err)?
            .into()
    } else {
        serde_json::from_value(value).map_err(parse_err)?
    };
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
    Ok(meta)
}

/// Checks that the file has every column of `expected`, each of its type
/// ([`same_column_type`]); `measure` names the characterisation in the error.
fn check_columns(
    path: &Path,
    found: &Schema,
    expected: &Schema,
    measure: &str,
) -> Result<(), CharacteriseError> {
    let schema_err = |what: String| CharacteriseError::Schema {
        path: path.to_path_buf(),
        what,
    };
    for f in expected.fields() {
        let g = found.field_with_name(f.name()).map_err(|_| {
            schema_err(format!(
                "missing column `{}` of a {measure} characterisation",
                f.name(),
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
    Ok(())
}

/// Checks that the metadata's individuals are strictly increasing.
fn check_individuals(path: &Path, meta: &CharMeta) -> Result<(), CharacteriseError> {
    if let Some(w) = meta.individuals.windows(2).find(|w| w[0] >= w[1]) {
        return Err(CharacteriseError::Schema {
            path: path.to_path_buf(),
            what: format!(
                "file metadata `{META_KEY}` field `individuals` is not strictly increasing ({} then {})",
                w[0], w[1]
            ),
        });
    }
    Ok(())
}

/// The characterisation of every listed individual, in metadata order; an individual
/// without a row is an error.
fn every_row<T>(
    path: &Path,
    meta: &CharMeta,
    found: Vec<Option<T>>,
) -> Result<Vec<T>, CharacteriseError> {
    let mut out = Vec::with_capacity(found.len());
    for (k, v) in found.into_iter().enumerate() {
        out.push(v.ok_or_else(|| CharacteriseError::Schema {
            path: path.to_path_buf(),
            what: format!(
                "individual {} of file metadata `{META_KEY}` field `individuals` has no row",
                meta.individuals[k]
            ),
        })?);
    }
    Ok(out)
}

/// The slot in file metadata order of individual `id`, read at `row`.
fn slot(
    path: &Path,
    index: &BTreeMap<u32, usize>,
    row: u64,
    id: u32,
) -> Result<usize, CharacteriseError> {
    index.get(&id).copied().ok_or_else(|| CharacteriseError::Schema {
        path: path.to_path_buf(),
        what: format!(
            "row {row}: column `individual` = {id} is not in file metadata `{META_KEY}` field `individuals`"
        ),
    })
}

/// Reads the rows of one record batch of a vector file into `vecs` (one per individual,
/// each once, `length` finite values); `row` counts the file's rows.
fn read_vector_rows(
    path: &Path,
    rb: &RecordBatch,
    index: &BTreeMap<u32, usize>,
    length: Option<usize>,
    vecs: &mut [Option<Vec<f64>>],
    row: &mut u64,
) -> Result<(), CharacteriseError> {
    let schema_err = |what: String| CharacteriseError::Schema {
        path: path.to_path_buf(),
        what,
    };
    let col = |name: &str| rb.column_by_name(name).expect("schema checked");
    let ind = col("individual")
        .as_any()
        .downcast_ref::<UInt32Array>()
        .expect("u32");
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
        let row_ = *row;
        let id = ind.value(i);
        let k = slot(path, index, row_, id)?;
        if vecs[k].is_some() {
            return Err(schema_err(format!(
                "row {row_}: individual {id} appears twice in column `individual`"
            )));
        }
        let v = &values.values()[offsets[i] as usize..offsets[i + 1] as usize];
        if Some(v.len()) != length {
            return Err(schema_err(format!(
                "row {row_}: column `values` has {} values, expected {}",
                v.len(),
                length.unwrap_or(0)
            )));
        }
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(schema_err(format!("row {row_}: column `values` holds {x}")));
        }
        vecs[k] = Some(v.to_vec());
        *row += 1;
    }
    Ok(())
}

/// Reads the rows of one record batch of a state-count file into `maps`, checking the
/// order (by individual, then strictly increasing state, across batches through `last`)
/// and the counts; `row` counts the file's rows.
fn read_state_rows(
    path: &Path,
    rb: &RecordBatch,
    index: &BTreeMap<u32, usize>,
    maps: &mut [StateCounts],
    last: &mut Option<(u32, u32)>,
    row: &mut u64,
    zero_ok: bool,
) -> Result<(), CharacteriseError> {
    let schema_err = |what: String| CharacteriseError::Schema {
        path: path.to_path_buf(),
        what,
    };
    let col = |name: &str| rb.column_by_name(name).expect("schema checked");
    let ind = col("individual")
        .as_any()
        .downcast_ref::<UInt32Array>()
        .expect("u32");
    let state = col("state")
        .as_any()
        .downcast_ref::<UInt32Array>()
        .expect("u32");
    let count = col("count")
        .as_any()
        .downcast_ref::<Float64Array>()
        .expect("f64");
    for i in 0..rb.num_rows() {
        let row_ = *row;
        let (id, h, c) = (ind.value(i), state.value(i), count.value(i));
        if last.is_some_and(|l| (id, h) <= l) {
            return Err(schema_err(format!(
                "row {row_}: (individual {id}, state {h}) after {:?}; rows must be sorted by individual then state, each state once",
                last.expect("some")
            )));
        }
        if !(c.is_finite() && (c > 0.0 || (zero_ok && c == 0.0))) {
            let want = if zero_ok { "non-negative" } else { "positive" };
            return Err(schema_err(format!(
                "row {row_}: column `count` = {c}, expected a {want} finite count"
            )));
        }
        let k = slot(path, index, row_, id)?;
        maps[k].states.push((h, c));
        *last = Some((id, h));
        *row += 1;
    }
    Ok(())
}

/// The bits of every sequence of a Hamming file of measure `m`, from its metadata: the bit
/// names of its task, the bits per robot-step, a length that is a whole number of steps.
fn builtin_bits_length(
    path: &Path,
    m: &crate::characterise::Measure,
    meta: &CharMeta,
) -> Result<u64, CharacteriseError> {
    let schema_err = |what: String| CharacteriseError::Schema {
        path: path.to_path_buf(),
        what,
    };
    let names = m.element_names(meta.task);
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
    match meta.length {
        Some(l) if l % robot_step == 0 => Ok(l as u64),
        other => Err(schema_err(format!(
            "file metadata `{META_KEY}` field `length` is {other:?}, expected a number of \
             bits divisible by the {robot_step} of one step of {} robots",
            meta.task.robots()
        ))),
    }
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
    let length = match &meta.measure {
        FileMeasure::Builtin(m) => builtin_bits_length(path, m, &meta)?,
        // An external program's sequences: any length, one for every sequence.
        FileMeasure::External(_) => meta.length.ok_or_else(|| {
            schema_err(format!(
                "file metadata `{META_KEY}` field `length` is missing: the bits of every sequence"
            ))
        })? as u64,
    };
    check_individuals(path, &meta)?;
    // (The bits schema has no list column, so the type check is equality.)
    check_columns(path, builder.schema(), &bits_schema(), meta.measure.name())?;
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
    let out = every_row(path, &meta, seqs)?;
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
    use crate::characterise::io::CharWriter;
    use crate::characterise::io::schema::tests::meta;
    use crate::characterise::{AverageStateParams, Characterisation, Measure, StateCountParams};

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

#[cfg(test)]
mod external_tests {
    use super::*;
    use crate::characterise::io::{CharWriter, ExternalCharMeta, SourceInfo};
    use crate::characterise::{
        Characterisation, DistanceKind, ExternalMeasure, ExternalOutput, FileDigest,
    };
    use crate::model::task::Task;

    fn measure(output: ExternalOutput, distance: DistanceKind) -> ExternalMeasure {
        ExternalMeasure {
            command: vec!["python3".into(), "m.py".into()],
            output,
            distance,
            files: vec![FileDigest {
                path: "m.py".into(),
                blake3: "00".into(),
            }],
            // Not part of the file (they change no result): read back as the defaults.
            timeout_s: crate::characterise::external::DEFAULT_TIMEOUT_S,
            input: Default::default(),
            columns: Some(vec!["s_*".into()]),
        }
    }

    /// Writes `chars` of individuals 1, 2, … as `x`'s file at `p`.
    fn write(p: &Path, x: &ExternalMeasure, chars: &[Characterisation]) {
        let length = match &chars[0] {
            Characterisation::Vector(v) => Some(v.len()),
            _ => None,
        };
        let mut w = CharWriter::create_shape(p, x.shape(), length).unwrap();
        for (i, c) in chars.iter().enumerate() {
            w.push(i as u32 + 1, c).unwrap();
        }
        w.finish_external(ExternalCharMeta {
            measure: ExternalMeasure::NAME.into(),
            params: x.clone(),
            distance: x.distance,
            task: Task::Aggregation,
            length,
            individuals: Vec::new(),
            software: "t".into(),
            source: SourceInfo {
                file: "traces.parquet".into(),
                blake3: "00".into(),
                metadata: serde_json::json!({}),
            },
        })
        .unwrap();
    }

    #[test]
    fn an_external_measure_file_reads_like_any_other() {
        let dir = std::env::temp_dir().join(format!("swarmtrace-extfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("v.parquet");
        let x = measure(ExternalOutput::Vector, DistanceKind::Euclidean);
        let v = |a: f64| Characterisation::Vector(vec![a, 0.5, 0.25]);
        write(&p, &x, &[v(0.0), v(1.0)]);
        let f = read_characterisations(&p).unwrap();
        assert_eq!(f.meta.measure, FileMeasure::External(x.clone()));
        assert_eq!(f.meta.distance, DistanceKind::Euclidean);
        assert_eq!(f.meta.individuals, [1, 2]);
        assert_eq!(
            f.chars,
            Characterisations::Vectors(vec![vec![0.0, 0.5, 0.25], vec![1.0, 0.5, 0.25]])
        );
        // (The distances of such a file, whose metadata carries the external measure, are
        // the distance stage's: `tests/external.rs` runs them through `compare`. This layer
        // may not import it.)
        // A program's state counts may hold a zero count.
        let p = dir.join("s.parquet");
        let sc = measure(ExternalOutput::StateCount, DistanceKind::BrayCurtis);
        let s = |states: Vec<(u32, f64)>| {
            Characterisation::StateCounts(crate::characterise::StateCounts { states })
        };
        write(&p, &sc, &[s(vec![(1, 0.0), (4, 2.0)]), s(vec![(4, 1.0)])]);
        let f = read_characterisations(&p).unwrap();
        assert_eq!(f.chars.len(), 2);
        // Bits of any length, the same for every sequence.
        let p = dir.join("b.parquet");
        let bx = measure(ExternalOutput::Bits, DistanceKind::Hamming);
        let b = |byte: u8| {
            Characterisation::Bits(crate::characterise::BitSeq::from_bytes(&[byte, 1], 16).unwrap())
        };
        write(&p, &bx, &[b(3), b(255)]);
        let f = read_characterisations(&p).unwrap();
        assert_eq!(f.meta.length, Some(16));
        assert!(matches!(f.chars, Characterisations::Bits(ref v) if v.len() == 2));
        // A distance that does not fit the output is refused, naming the field.
        let p = dir.join("bad.parquet");
        write(
            &p,
            &measure(ExternalOutput::Vector, DistanceKind::Hamming),
            &[v(0.0)],
        );
        let e = read_characterisations(&p).unwrap_err().to_string();
        assert!(
            e.contains("field `params`") && e.contains("does not apply"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
