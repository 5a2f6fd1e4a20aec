//! Writing characterisation files: [`CharWriter`] streams one individual's
//! characterisation at a time into a Parquet file of the measure's schema, which appears
//! atomically on [`CharWriter::finish`] with its metadata.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{BinaryBuilder, Float64Builder, ListBuilder};
use arrow_array::{ArrayRef, Float64Array, RecordBatch, UInt32Array};
use arrow_schema::SchemaRef;
use parquet::arrow::ArrowWriter;
use parquet::file::metadata::KeyValue;

use super::schema::{
    CharMeta, ExternalCharMeta, SourceInfo, bits_schema, output_properties, state_count_schema,
    values_item_field, vector_schema,
};
use super::{CharacteriseError, META_KEY, io_err, parquet_err};
use crate::characterise::{Characterisation, ExternalMeasure, Measure, Shape};
use crate::model::task::Task;
use crate::trace::{AtomicFile, created_by};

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
        CharWriter::create_shape(path, measure.shape(), length)
    }

    /// Opens `path` for characterisations of `shape` (vectors of length `length`; bit
    /// sequences take their length from the first one written).
    pub fn create_shape(
        path: &Path,
        shape: Shape,
        length: Option<usize>,
    ) -> Result<Self, CharacteriseError> {
        let (file, handle) = AtomicFile::create(path)?;
        let bits = shape == Shape::Bits;
        let vectors = shape == Shape::Vector;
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
    pub fn finish(self, mut meta: CharMeta) -> Result<(u64, u64), CharacteriseError> {
        self.finish_with(|individuals, bits| {
            meta.individuals = individuals;
            if let Some(b) = bits {
                meta.length = Some(b);
            }
            serde_json::to_string(&meta).expect("metadata serialises")
        })
    }

    /// Finishes an external measure's file with `meta` (as [`CharWriter::finish`]).
    pub fn finish_external(
        self,
        mut meta: ExternalCharMeta,
    ) -> Result<(u64, u64), CharacteriseError> {
        self.finish_with(|individuals, bits| {
            meta.individuals = individuals;
            if let Some(b) = bits {
                meta.length = Some(b);
            }
            serde_json::to_string(&meta).expect("metadata serialises")
        })
    }

    /// Finishes the file with the metadata `meta` makes of the individuals written and,
    /// for bit sequences, their bits; renames it into place; returns (rows, bytes).
    fn finish_with(
        mut self,
        meta: impl FnOnce(Vec<u32>, Option<usize>) -> String,
    ) -> Result<(u64, u64), CharacteriseError> {
        self.flush()?;
        let bits = self.bits.then(|| self.bit_len.unwrap_or(0) as usize);
        let meta = meta(std::mem::take(&mut self.individuals), bits);
        let mut writer = self.writer.take().expect("writer open");
        writer.append_key_value_metadata(KeyValue::new(META_KEY.to_string(), meta));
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

/// Writes the characterisation file of the external measure `x` at `path` (atomically):
/// `chars[i]` of individual `ids[i]` (in increasing order), in the schema of its output,
/// with [`ExternalCharMeta`] from the traces `source` describes, as `evolve` writes a
/// generation's; returns (rows, bytes).
pub fn write_external(
    path: &Path,
    x: &ExternalMeasure,
    task: Task,
    ids: &[u32],
    chars: &[Characterisation],
    source: SourceInfo,
) -> Result<(u64, u64), CharacteriseError> {
    let length = match chars.first() {
        Some(Characterisation::Vector(v)) => Some(v.len()),
        _ => None,
    };
    let mut w = CharWriter::create_shape(path, x.shape(), length)?;
    for (id, c) in ids.iter().zip(chars) {
        w.push(*id, c)?;
    }
    w.finish_external(ExternalCharMeta {
        measure: ExternalMeasure::NAME.into(),
        params: x.clone(),
        distance: x.distance,
        task,
        length,
        individuals: Vec::new(),
        software: created_by(),
        source,
    })
}
