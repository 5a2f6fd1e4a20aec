//! The `characterise` command: one characterisation per individual of a recorded trace,
//! streamed row group by row group.
//!
//! Row groups (one simulation each, as `simulate` writes them) are decoded and
//! characterised in windows of as many row groups as rayon has threads; the per-simulation
//! partials are then merged in file order, one individual at a time. Memory is bounded by
//! one window of row groups plus one individual's partials, and the output does not
//! depend on the thread count.

use std::fs::File;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::io::{
    CharMeta, CharWriter, CharacteriseError, ProjectedTrace, SourceInfo, file_blake3,
    measure_columns,
};
use crate::characterise::{
    Canonical, Characterisation, Measure, SimPartial, merge_partials, sim_partials,
};
use crate::trace::{META_KEY as TRACE_META_KEY, TraceBatch, TraceReader, created_by};

/// A validated `characterise` command.
#[derive(Clone, Debug, PartialEq)]
pub struct CharacteriseConfig {
    /// The trace to read.
    pub traces: PathBuf,
    /// The measure and its parameters (validated).
    pub measure: Measure,
    /// The output file.
    pub out: PathBuf,
}

/// What a `characterise` run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct CharacteriseReport {
    /// Individuals characterised.
    pub individuals: usize,
    /// Simulations read.
    pub sims: usize,
    /// Trace rows (robot-steps) read.
    pub trace_rows: u64,
    /// Rows written.
    pub rows: u64,
    /// Bytes of the written file.
    pub bytes: u64,
}

/// The trace's metadata without the bulky genomes, for provenance.
fn trace_summary(meta: &serde_json::Value) -> serde_json::Value {
    let mut m = meta.clone();
    if let Some(o) = m.as_object_mut() {
        o.remove("genomes");
    }
    m
}

/// A trace opened for characterisation: validated (columns, ranges, and for the average
/// state the windows against its `steps`), hashed, with its canonical vector and a reader
/// of the columns the measure needs.
pub struct TraceInput {
    /// The trace's path.
    pub path: PathBuf,
    /// The validated trace.
    pub reader: TraceReader,
    /// Its canonical state vector.
    pub canon: Canonical,
    /// The projected row-group reader.
    pub trace: ProjectedTrace,
    /// blake3 hash of the file.
    pub blake3: String,
}

/// Counts of a streaming pass.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Individuals characterised.
    pub individuals: usize,
    /// Simulations read.
    pub sims: usize,
    /// Trace rows (robot-steps) read.
    pub trace_rows: u64,
}

impl TraceInput {
    /// Opens and validates `path` for `measure`.
    pub fn open(path: &Path, measure: &Measure) -> Result<Self, CharacteriseError> {
        measure.validate()?;
        // An unreadable path is reported here, once, before the trace reader opens it.
        File::open(path).map_err(|error| CharacteriseError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        let reader = TraceReader::open(path)?;
        let task = reader.task();
        let canon =
            Canonical::new(task, reader.ranges()).map_err(|e| CharacteriseError::Schema {
                path: path.to_path_buf(),
                what: e.to_string(),
            })?;
        if let Measure::AverageState(p) = measure
            && let Some(steps) = reader.metadata().get("steps").and_then(|s| s.as_u64())
            && steps % p.windows as u64 != 0
        {
            return Err(CharacteriseError::Windows {
                path: path.to_path_buf(),
                key: TRACE_META_KEY,
                steps,
                windows: p.windows,
            });
        }
        let blake3 = file_blake3(path)?;
        let trace = ProjectedTrace::open(path, task, &measure_columns(task, measure))?;
        if trace.num_row_groups() == 0 {
            return Err(CharacteriseError::Schema {
                path: path.to_path_buf(),
                what: "the trace has no rows".into(),
            });
        }
        Ok(TraceInput {
            path: path.to_path_buf(),
            reader,
            canon,
            trace,
            blake3,
        })
    }

    /// Characterises every individual by `measure`, calling `sink` once per individual in
    /// file order. Row groups are decoded and characterised in parallel windows (one row
    /// group per rayon thread, batches reused), partials merged in file order.
    pub fn for_each(
        &self,
        measure: &Measure,
        mut sink: impl FnMut(u32, Characterisation) -> Result<(), CharacteriseError>,
    ) -> Result<StreamStats, CharacteriseError> {
        let (path, task, trace) = (&self.path, self.canon.task(), &self.trace);
        let groups = trace.num_row_groups();
        let window = rayon::current_num_threads().clamp(1, groups);
        let mut batches: Vec<TraceBatch> = (0..window)
            .map(|_| {
                let rows = usize::try_from(trace.row_group_rows(0)).unwrap_or(usize::MAX);
                TraceBatch::with_capacity(task, rows.min(super::io::ROWS_HINT))
            })
            .collect();
        let mut current: Vec<SimPartial> = Vec::new();
        let mut last: Option<(u32, u32)> = None;
        let mut stats = StreamStats::default();
        for first in (0..groups).step_by(window) {
            let count = window.min(groups - first);
            let results: Vec<Result<Vec<SimPartial>, CharacteriseError>> = batches[..count]
                .par_iter_mut()
                .enumerate()
                .map(|(k, batch)| {
                    let g = first + k;
                    trace.read_row_group(g, batch)?;
                    sim_partials(batch, &self.canon, measure).map_err(|error| {
                        CharacteriseError::Rows {
                            path: path.clone(),
                            row_group: g,
                            error,
                        }
                    })
                })
                .collect();
            for (g, r) in (first..).zip(results) {
                for p in r? {
                    let key = (p.individual(), p.sim());
                    if let Some(l) = last {
                        if key <= l {
                            return Err(CharacteriseError::Schema {
                                path: path.clone(),
                                what: format!(
                                    "row group {g}: simulation (individual {}, sim {}) follows \
                                     (individual {}, sim {}); rows must be ordered by \
                                     individual then sim, each simulation within one row group",
                                    key.0, key.1, l.0, l.1
                                ),
                            });
                        }
                        if key.0 != l.0 {
                            sink(l.0, merge_partials(&current, task, measure))?;
                            stats.individuals += 1;
                            current.clear();
                        }
                    }
                    last = Some(key);
                    stats.sims += 1;
                    current.push(p);
                }
                stats.trace_rows += trace.row_group_rows(g);
            }
        }
        if let Some(l) = last {
            sink(l.0, merge_partials(&current, task, measure))?;
            stats.individuals += 1;
        }
        Ok(stats)
    }
}

/// Runs a validated `characterise` command. The output appears only when complete; an
/// output that is the trace (or a link to it) is refused before anything is read.
pub fn run(cfg: &CharacteriseConfig) -> Result<CharacteriseReport, CharacteriseError> {
    crate::store::check_output_file(&cfg.out, &[&cfg.traces])?;
    let input = TraceInput::open(&cfg.traces, &cfg.measure)?;
    let task = input.canon.task();
    let length = cfg.measure.vector_len(task);
    let mut writer = CharWriter::create(&cfg.out, &cfg.measure, length)?;
    let stats = input.for_each(&cfg.measure, |ind, c| writer.push(ind, &c))?;
    let meta = CharMeta {
        measure: cfg.measure,
        distance: cfg.measure.distance(),
        task,
        elements: cfg
            .measure
            .element_names(task)
            .iter()
            .map(|s| s.to_string())
            .collect(),
        length,
        individuals: Vec::new(),
        software: created_by(),
        source: SourceInfo {
            file: file_name(&cfg.traces),
            blake3: input.blake3.clone(),
            metadata: trace_summary(input.reader.metadata()),
        },
    };
    let (rows, bytes) = writer.finish(meta)?;
    Ok(CharacteriseReport {
        individuals: stats.individuals,
        sims: stats.sims,
        trace_rows: stats.trace_rows,
        rows,
        bytes,
    })
}

/// The file name of a path, without directories.
pub fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}
