//! An external treatment (`measure = "external"`) resolved from its keys: the command, the
//! output and distance checked against each other, the files' digests taken (they enter
//! the pipeline's hash), each error naming the file and the key.

use std::path::Path;

use super::{PipelineError, TreatmentSpec, combine, invalid};
use crate::characterise::external::DEFAULT_TIMEOUT_S;
use crate::characterise::external::column_matches;
use crate::characterise::{
    DistanceKind, ExternalInput, ExternalMeasure, ExternalOutput, FileDigest,
};
use crate::evolve::spec::Treatment;
use crate::model::task::Task;

/// The keys of an external treatment (`measure = "external"`), which no other takes.
pub const EXTERNAL_KEYS: [&str; 7] = [
    "command",
    "output",
    "distance",
    "files",
    "timeout_s",
    "input",
    "columns",
];

/// Every distance by its pipeline name.
const DISTANCES: [DistanceKind; 4] = [
    DistanceKind::BrayCurtis,
    DistanceKind::Manhattan,
    DistanceKind::Euclidean,
    DistanceKind::Hamming,
];

impl TreatmentSpec {
    /// The keys of an external treatment, and whether each is given.
    pub(super) fn external_keys(&self) -> [(&'static str, bool); 7] {
        [
            self.command.is_some(),
            self.output.is_some(),
            self.distance.is_some(),
            self.files.is_some(),
            self.timeout_s.is_some(),
            self.input.is_some(),
            self.columns.is_some(),
        ]
        .map({
            let mut k = EXTERNAL_KEYS.into_iter();
            move |given| (k.next().expect("seven keys"), given)
        })
    }
}

/// External treatment `name` of pipeline file `path` resolved: its measure and how
/// novelty and fitness make its score (its keys already checked to be ones it takes).
pub(super) fn treatment(
    name: &str,
    t: &TreatmentSpec,
    path: &Path,
) -> Result<Treatment, PipelineError> {
    Ok(Treatment {
        name: name.to_string(),
        measure: None,
        external: Some(treatment_external(name, t, path)?),
        combine: combine::treatment_combine(name, t, true, path)?,
    })
}

/// The external measure of treatment `name` of pipeline file `path`. The files are read
/// relative to the current directory (the one `swarmtrace` runs in, as the command is).
fn treatment_external(
    name: &str,
    t: &TreatmentSpec,
    path: &Path,
) -> Result<ExternalMeasure, PipelineError> {
    let key = |k: &str| format!("treatments.{name}.{k}");
    let bad = |k: &str, what: String| invalid(path, &key(k), what);
    let command = t.command.clone().unwrap_or_default();
    if command.is_empty() {
        return Err(bad(
            "command",
            "an external measure needs `command = [\"program\", \"argument\", …]`".into(),
        ));
    }
    if let Some(i) = command
        .iter()
        .position(|a| a.is_empty() || a.contains('\0'))
    {
        return Err(bad(
            "command",
            format!("argument {i} is empty or holds a NUL byte"),
        ));
    }
    let names: Vec<&str> = ExternalOutput::ALL.iter().map(|o| o.name()).collect();
    let output = match &t.output {
        None => {
            return Err(bad(
                "output",
                format!("an external measure needs `output`: {}", names.join(", ")),
            ));
        }
        Some(o) => ExternalOutput::by_name(o)
            .ok_or_else(|| bad("output", format!("`{o}`: expected {}", names.join(", "))))?,
    };
    let allowed = output.distances();
    let distance = match &t.distance {
        None => allowed[0],
        Some(d) => {
            let list = || {
                allowed
                    .iter()
                    .map(|d| d.name())
                    .collect::<Vec<_>>()
                    .join(" or ")
            };
            let kind = DISTANCES
                .into_iter()
                .find(|k| k.name() == d)
                .ok_or_else(|| {
                    bad(
                        "distance",
                        format!("`{d}`: expected {} for output {}", list(), output.name()),
                    )
                })?;
            if !allowed.contains(&kind) {
                return Err(bad(
                    "distance",
                    format!(
                        "`{d}` does not apply to output `{}`: expected {}",
                        output.name(),
                        list()
                    ),
                ));
            }
            kind
        }
    };
    let mut files = Vec::new();
    for f in t.files.iter().flatten() {
        if files.iter().any(|d: &FileDigest| &d.path == f) {
            return Err(bad("files", format!("`{f}` is listed twice")));
        }
        let digest = FileDigest::of(f).map_err(|e| {
            bad(
                "files",
                format!(
                    "`{f}` (read relative to the directory swarmtrace runs in, {}): {e}",
                    std::env::current_dir()
                        .map(|d| d.display().to_string())
                        .unwrap_or_else(|_| "unknown".into())
                ),
            )
        })?;
        files.push(digest);
    }
    let timeout_s = t.timeout_s.unwrap_or(DEFAULT_TIMEOUT_S);
    if timeout_s == 0 {
        return Err(bad("timeout_s", "must be at least 1".into()));
    }
    let (input, columns) = input_and_columns(t, &bad)?;
    Ok(ExternalMeasure {
        command,
        output,
        distance,
        files,
        timeout_s,
        input,
        columns,
    })
}

/// The treatment's `input` (default `file`) and `columns` (each entry naming a column of
/// some task's trace; each task's own is checked when the program starts), checked.
fn input_and_columns(
    t: &TreatmentSpec,
    bad: &dyn Fn(&str, String) -> PipelineError,
) -> Result<(ExternalInput, Option<Vec<String>>), PipelineError> {
    let inputs = || {
        ExternalInput::ALL
            .iter()
            .map(|i| i.name())
            .collect::<Vec<_>>()
            .join(" or ")
    };
    let input = match &t.input {
        None => ExternalInput::default(),
        Some(i) => ExternalInput::ALL
            .into_iter()
            .find(|x| x.name() == i)
            .ok_or_else(|| bad("input", format!("`{i}`: expected {}", inputs())))?,
    };
    let columns = t.columns.clone();
    if let Some(list) = &columns {
        if list.is_empty() {
            return Err(bad(
                "columns",
                "an empty list hands the ids alone; leave `columns` out to hand every column"
                    .into(),
            ));
        }
        // Every entry must name a column of some task's trace (each task's own is
        // checked when the program starts).
        for entry in list {
            let named = Task::ALL.iter().any(|&task| {
                crate::trace::schema(task)
                    .fields()
                    .iter()
                    .any(|f| column_matches(entry, f.name()))
            });
            if !named {
                return Err(bad(
                    "columns",
                    format!("`{entry}` names no column of any task's trace"),
                ));
            }
        }
    }
    Ok((input, columns))
}
