//! What the audit reads: the trace files under a path, each file opened as a trace and as
//! Parquet, its row groups one record batch each, and their columns as slices.

use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::{Array, BooleanArray, Float32Array, RecordBatch, UInt32Array};
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};

use super::error::{AuditError, Result, io_err};
use super::report::{Finding, Sink};
use crate::model::task::{EFFECTOR_NAMES, Task};
use crate::trace::TraceReader;

/// The trace files to audit under `path`: the file itself, or every
/// `traces.parquet` / `post-evaluation-traces.parquet` below a directory, sorted.
pub fn trace_files(path: &Path) -> Result<Vec<PathBuf>> {
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(AuditError::NotFound {
                path: path.to_path_buf(),
            });
        }
        Err(source) => {
            return Err(AuditError::Io {
                path: path.to_path_buf(),
                source,
            });
        }
        Ok(m) if m.is_file() => return Ok(vec![path.to_path_buf()]),
        Ok(m) if !m.is_dir() => {
            return Err(AuditError::NotRegular {
                path: path.to_path_buf(),
                what: crate::store::input::kind_of(&m.file_type()),
            });
        }
        Ok(_) => {}
    }
    // Links are followed once each and the depth is bounded (`store::walk`).
    let out = crate::store::walk::files(
        path,
        |d| {
            !d.file_name()
                .is_some_and(|n| n.to_string_lossy().ends_with(".partial"))
        },
        |p| {
            matches!(
                p.file_name().and_then(|n| n.to_str()),
                Some("traces.parquet" | "post-evaluation-traces.parquet")
            )
        },
    )
    .map_err(|e| AuditError::Walk(e.to_string()))?;
    if out.is_empty() {
        return Err(AuditError::NoTraces {
            path: path.to_path_buf(),
        });
    }
    Ok(out)
}

/// Keeps freed memory in the process (glibc): reading a row group allocates and frees
/// the same buffers again and again, and returning them to the kernel each time costs
/// more in page faults than the checks themselves. Process-wide; called by the `audit`
/// and `bench-audit` commands.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator tuning parameters.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 20);
    }
}

/// A trace file opened three ways.
pub(super) struct Opened {
    /// As a trace (task, provenance metadata, ranges).
    pub(super) reader: TraceReader,
    /// As a file, for the row groups.
    pub(super) file: File,
    /// Its Parquet metadata.
    pub(super) meta: ArrowReaderMetadata,
}

/// Opens the trace file `path` as a trace, records its task in the report, then opens it
/// as a file and reads its Parquet metadata; or lists why it cannot be and returns `None`.
pub(super) fn open_trace(path: &Path, sink: &mut Sink) -> Option<Opened> {
    let file_name = path.display().to_string();
    let whole = |message: String| Finding::whole(&file_name, None, message);
    let reader = match TraceReader::open_unchecked_counts(path) {
        Ok(r) => r,
        Err(e) => {
            let message = e.to_string();
            let message = message
                .strip_prefix(&format!("{file_name}: "))
                .unwrap_or(&message)
                .to_string();
            sink.push(whole(message));
            return None;
        }
    };
    sink.report.task = Some(reader.task().name().to_string());
    let file = match crate::store::open_input(path) {
        Ok(f) => f,
        Err(e) => {
            sink.push(whole(e.to_string()));
            return None;
        }
    };
    let meta = match ArrowReaderMetadata::load(&file, ArrowReaderOptions::new()) {
        Ok(m) => m,
        Err(e) => {
            sink.push(whole(format!("Parquet: {e}")));
            return None;
        }
    };
    Some(Opened { reader, file, meta })
}

/// Names of the sensor and effector columns, in schema order.
pub(super) fn value_names(task: Task) -> impl Iterator<Item = &'static str> {
    task.sensor_names().iter().copied().chain(EFFECTOR_NAMES)
}

/// Reads one row group as one record batch.
pub(super) fn read_row_group(
    path: &Path,
    file: &File,
    meta: &ArrowReaderMetadata,
    rg: usize,
    rows: usize,
) -> Result<RecordBatch> {
    let bad = |source: parquet::errors::ParquetError| AuditError::RowGroup {
        path: path.to_path_buf(),
        row_group: rg,
        source,
    };
    let reader = ParquetRecordBatchReaderBuilder::new_with_metadata(
        file.try_clone().map_err(io_err(path))?,
        meta.clone(),
    )
    .with_row_groups(vec![rg])
    .with_batch_size(rows.max(1))
    .build()
    .map_err(bad)?;
    let mut batches: Vec<RecordBatch> = reader
        .collect::<Result<_, _>>()
        .map_err(|e| bad(e.into()))?;
    match batches.len() {
        0 => Ok(RecordBatch::new_empty(meta.schema().clone())),
        1 => Ok(batches.pop().expect("one batch")),
        n => Err(AuditError::Batches {
            path: path.to_path_buf(),
            row_group: rg,
            batches: n,
        }),
    }
}

/// The finding of row group `rg` of `file` that cannot be read: the finding names the
/// file and row group, the message gives the cause.
pub(super) fn unreadable(file: &str, rg: usize, e: &AuditError) -> Finding {
    let cause = match e {
        AuditError::RowGroup { source, .. } => source.to_string(),
        AuditError::Io { source, .. } => source.to_string(),
        AuditError::Batches { batches, .. } => {
            format!("read as {batches} batches, expected one")
        }
        e => e.to_string(),
    };
    Finding::whole(file, Some(rg), format!("cannot be read: {cause}"))
}

/// The columns of one row group, as slices (schema already checked).
pub(super) struct Cols<'a> {
    /// `individual`.
    pub(super) individual: &'a [u32],
    /// `sim`.
    pub(super) sim: &'a [u32],
    /// `step`.
    pub(super) step: &'a [u32],
    /// `robot`.
    pub(super) robot: &'a [u32],
    /// `x`.
    pub(super) x: &'a [f32],
    /// `y`.
    pub(super) y: &'a [f32],
    /// `heading`.
    pub(super) heading: &'a [f32],
    /// `energy` (resource sharing).
    pub(super) energy: Option<&'a [f32]>,
    /// `alive`.
    pub(super) alive: Vec<bool>,
    /// Sensors then effectors, in schema order.
    pub(super) values: Vec<(&'static str, &'a [f32])>,
    /// Index in `values` of the first effector.
    pub(super) first_effector: usize,
}

impl<'a> Cols<'a> {
    /// The columns of `rb`, a row group of a `task` trace.
    pub(super) fn new(rb: &'a RecordBatch, task: Task) -> Cols<'a> {
        let u = |i: usize| -> &'a [u32] {
            let a = rb.column(i).as_any().downcast_ref::<UInt32Array>();
            a.expect("schema checked").values()
        };
        let f = |i: usize| -> &'a [f32] {
            let a = rb.column(i).as_any().downcast_ref::<Float32Array>();
            a.expect("schema checked").values()
        };
        let e = task.has_energy() as usize;
        let alive = rb.column(7 + e).as_any().downcast_ref::<BooleanArray>();
        let alive = alive.expect("schema checked").values().iter().collect();
        let values: Vec<(&'static str, &'a [f32])> = value_names(task)
            .enumerate()
            .map(|(k, n)| (n, f(8 + e + k)))
            .collect();
        Cols {
            individual: u(0),
            sim: u(1),
            step: u(2),
            robot: u(3),
            x: f(4),
            y: f(5),
            heading: f(6),
            energy: task.has_energy().then(|| f(7)),
            alive,
            first_effector: values.len() - EFFECTOR_NAMES.len(),
            values,
        }
    }

    /// Rows.
    pub(super) fn len(&self) -> usize {
        self.step.len()
    }

    /// The sensor or effector column `name`.
    pub(super) fn value(&self, name: &str) -> &'a [f32] {
        self.values
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
            .expect("column of the task")
    }
}
