//! The recorded fitness (`swarmtrace.fitness`): read back for other stages, and checked
//! bit-equal to the fitness recomputed from the rows of each row group.

use std::path::Path;

use parquet::arrow::arrow_reader::{ArrowReaderMetadata, ArrowReaderOptions};

use super::error::{AuditError, Result, io_err, parquet_err};
use super::load::Cols;
use super::report::{RgCtx, Sink};
use crate::model::task::Task;
use crate::sim::simulate::FITNESS_KEY;
use crate::trace::TraceBatch;

/// The per-row-group fitness recorded in a trace's `swarmtrace.fitness` file metadata.
pub fn recorded_fitness(path: &Path) -> Result<Vec<f64>> {
    let f = crate::store::open_input(path).map_err(io_err(path))?;
    let meta =
        ArrowReaderMetadata::load(&f, ArrowReaderOptions::new()).map_err(parquet_err(path))?;
    let kv = meta.metadata().file_metadata().key_value_metadata();
    let text = kv
        .and_then(|kv| kv.iter().find(|k| k.key == FITNESS_KEY))
        .and_then(|k| k.value.as_deref())
        .ok_or_else(|| AuditError::MissingKey {
            path: path.to_path_buf(),
            key: FITNESS_KEY,
        })?;
    serde_json::from_str(text).map_err(|source| AuditError::Json {
        path: path.to_path_buf(),
        key: FITNESS_KEY,
        source,
    })
}

/// The fitness of the row group's rows (recomputed in `scratch`) is the `recorded` one,
/// bit for bit.
pub(super) fn check_fitness(
    c: &Cols,
    task: Task,
    recorded: f64,
    scratch: &mut TraceBatch,
    ctx: &RgCtx,
    sink: &mut Sink,
) {
    scratch.clear();
    scratch.step.extend_from_slice(c.step);
    scratch.x.extend_from_slice(c.x);
    scratch.y.extend_from_slice(c.y);
    scratch.alive.extend_from_slice(&c.alive);
    if let Some(e) = c.energy {
        scratch.energy.extend_from_slice(e);
    }
    let f = crate::sim::fitness::fitness(task, scratch);
    if f.to_bits() != recorded.to_bits() {
        sink.push(ctx.at(
            None,
            FITNESS_KEY,
            format!(
                "recorded fitness {recorded:?} differs from the fitness {f:?} recomputed from the rows"
            ),
        ));
    }
}
