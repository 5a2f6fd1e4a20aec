//! The `characterise` command: one characterisation per individual of a recorded trace,
//! streamed row group by row group.
//!
//! Row groups (one simulation each, as `simulate` writes them) are decoded and
//! characterised in windows of as many row groups as rayon has threads; the per-simulation
//! partials are then merged in file order, one individual at a time. Memory is bounded by
//! one window of row groups plus one individual's partials, and the output does not
//! depend on the thread count.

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
        Self::open_many(path, std::slice::from_ref(measure))
    }

    /// Opens and validates `path` for every one of `measures` (at least one): the reader
    /// projects the union of their columns, so one decoded row group feeds them all.
    pub fn open_many(path: &Path, measures: &[Measure]) -> Result<Self, CharacteriseError> {
        for m in measures {
            m.validate()?;
        }
        // An unreadable path is reported here, once, before the trace reader opens it.
        crate::store::open_input(path).map_err(|error| CharacteriseError::Io {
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
        for measure in measures {
            if let Some(windows) = measure.steps_multiple()
                && let Some(steps) = reader.metadata().get("steps").and_then(|s| s.as_u64())
                && steps % windows as u64 != 0
            {
                return Err(CharacteriseError::Windows {
                    path: path.to_path_buf(),
                    key: TRACE_META_KEY,
                    steps,
                    windows,
                });
            }
        }
        let blake3 = file_blake3(path)?;
        let mut columns: Vec<&'static str> = Vec::new();
        for m in measures {
            for c in measure_columns(task, m) {
                if !columns.contains(&c) {
                    columns.push(c);
                }
            }
        }
        let trace = ProjectedTrace::open(path, task, &columns)?;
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
        self.for_each_many(std::slice::from_ref(measure), |_, ind, c| sink(ind, c))
    }

    /// Characterises every individual by every one of `measures` (all validated by
    /// [`TraceInput::open_many`]), reading and decoding each row group once: the decoded
    /// batch feeds one per-simulation pass per distinct [`crate::characterise::PartialKind`]
    /// (state counts with the same K share theirs whatever the filter), in parallel, and
    /// each measure merges its own. `sink(m, individual, c)` is called in file order of
    /// individuals and, for each individual, in the order of `measures`; the results do not
    /// depend on the thread count and equal [`TraceInput::for_each`]'s for each measure.
    pub fn for_each_many(
        &self,
        measures: &[Measure],
        mut sink: impl FnMut(usize, u32, Characterisation) -> Result<(), CharacteriseError>,
    ) -> Result<StreamStats, CharacteriseError> {
        let (path, task, trace) = (&self.path, self.canon.task(), &self.trace);
        let mut stats = StreamStats::default();
        if measures.is_empty() {
            return Ok(stats);
        }
        // One representative measure per distinct partial kind.
        let mut kinds: Vec<Measure> = Vec::new();
        let kind_of: Vec<usize> = measures
            .iter()
            .map(|m| {
                kinds
                    .iter()
                    .position(|r| r.partial_kind() == m.partial_kind())
                    .unwrap_or_else(|| {
                        kinds.push(*m);
                        kinds.len() - 1
                    })
            })
            .collect();
        let groups = trace.num_row_groups();
        let window = rayon::current_num_threads().clamp(1, groups);
        let mut batches: Vec<TraceBatch> = (0..window)
            .map(|_| {
                let rows = usize::try_from(trace.row_group_rows(0)).unwrap_or(usize::MAX);
                TraceBatch::with_capacity(task, rows.min(super::io::ROWS_HINT))
            })
            .collect();
        let partials = |batch: &TraceBatch, g: usize, m: &Measure| {
            sim_partials(batch, &self.canon, m).map_err(|error| CharacteriseError::Rows {
                path: path.clone(),
                row_group: g,
                error,
            })
        };
        let merge = |current: &[Vec<SimPartial>]| -> Vec<Characterisation> {
            if measures.len() == 1 {
                vec![merge_partials(&current[0], task, &measures[0])]
            } else {
                measures
                    .par_iter()
                    .zip(&kind_of)
                    .map(|(m, &k)| merge_partials(&current[k], task, m))
                    .collect()
            }
        };
        let mut current: Vec<Vec<SimPartial>> = vec![Vec::new(); kinds.len()];
        let mut last: Option<(u32, u32)> = None;
        for first in (0..groups).step_by(window) {
            let count = window.min(groups - first);
            type Parts = Vec<Vec<SimPartial>>;
            let results: Vec<Result<Parts, CharacteriseError>> = batches[..count]
                .par_iter_mut()
                .enumerate()
                .map(|(k, batch)| {
                    let g = first + k;
                    trace.read_row_group(g, batch)?;
                    let batch = &*batch;
                    if kinds.len() == 1 {
                        Ok(vec![partials(batch, g, &kinds[0])?])
                    } else {
                        kinds.par_iter().map(|m| partials(batch, g, m)).collect()
                    }
                })
                .collect();
            for (g, r) in (first..).zip(results) {
                let mut per_kind: Vec<std::vec::IntoIter<SimPartial>> =
                    r?.into_iter().map(Vec::into_iter).collect();
                while let Some(p) = per_kind[0].next() {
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
                            for (m, c) in merge(&current).into_iter().enumerate() {
                                sink(m, l.0, c)?;
                            }
                            stats.individuals += 1;
                            current.iter_mut().for_each(Vec::clear);
                        }
                    }
                    last = Some(key);
                    stats.sims += 1;
                    current[0].push(p);
                    for (k, it) in per_kind.iter_mut().enumerate().skip(1) {
                        current[k].push(it.next().expect("every kind has every simulation"));
                    }
                }
                stats.trace_rows += trace.row_group_rows(g);
            }
        }
        if let Some(l) = last {
            for (m, c) in merge(&current).into_iter().enumerate() {
                sink(m, l.0, c)?;
            }
            stats.individuals += 1;
        }
        Ok(stats)
    }
}

/// Runs a validated `characterise` command. The output appears only when complete; an
/// output that is the trace (or a link to it) is refused before anything is read.
pub fn run(cfg: &CharacteriseConfig) -> Result<CharacteriseReport, CharacteriseError> {
    let mut r = run_many(&cfg.traces, &[(cfg.measure, cfg.out.clone())])?;
    Ok(r.remove(0))
}

/// Characterises `traces` by every `(measure, output file)` of `outputs`, reading and
/// decoding the trace once ([`TraceInput::for_each_many`]). Each output's bytes equal
/// those of a [`run`] with its measure alone; each appears only when complete.
pub fn run_many(
    traces: &Path,
    outputs: &[(Measure, PathBuf)],
) -> Result<Vec<CharacteriseReport>, CharacteriseError> {
    run_many_in(traces, outputs, None)
}

/// [`run_many`] writing inside `own`, a directory the caller owns (`recharacterise`'s
/// output), which the output checks then accept ([`crate::store::output::check_output_file_in`]).
pub fn run_many_in(
    traces: &Path,
    outputs: &[(Measure, PathBuf)],
    own: Option<&Path>,
) -> Result<Vec<CharacteriseReport>, CharacteriseError> {
    for (_, out) in outputs {
        crate::store::output::check_output_file_in(out, &[traces], own)?;
    }
    let measures: Vec<Measure> = outputs.iter().map(|(m, _)| *m).collect();
    let input = TraceInput::open_many(traces, &measures)?;
    let task = input.canon.task();
    let mut writers = outputs
        .iter()
        .map(|(m, out)| CharWriter::create(out, m, m.vector_len(task)))
        .collect::<Result<Vec<_>, _>>()?;
    let stats = input.for_each_many(&measures, |m, ind, c| writers[m].push(ind, &c))?;
    let mut reports = Vec::with_capacity(outputs.len());
    for (writer, measure) in writers.into_iter().zip(&measures) {
        let length = measure.vector_len(task);
        let meta = CharMeta {
            measure: (*measure).into(),
            distance: measure.distance(),
            task,
            elements: measure
                .element_names(task)
                .iter()
                .map(|s| s.to_string())
                .collect(),
            length,
            bits_per_robot_step: measure.bits_per_robot_step(task),
            individuals: Vec::new(),
            software: created_by(),
            source: SourceInfo {
                file: file_name(traces),
                blake3: input.blake3.clone(),
                metadata: trace_summary(input.reader.metadata()),
            },
        };
        let (rows, bytes) = writer.finish(meta)?;
        reports.push(CharacteriseReport {
            individuals: stats.individuals,
            sims: stats.sims,
            trace_rows: stats.trace_rows,
            rows,
            bytes,
        });
    }
    Ok(reports)
}

/// The file name of a path, without directories.
pub fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}
