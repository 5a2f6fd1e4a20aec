//! Parameter sweeps of the characterisation measures: a measure with lists of values per
//! parameter, expanded to the Cartesian product of settings, each with a deterministic
//! name (its output directory under `OUT/sweep/`).
//!
//! Two spellings mean the same sweep: a command-line spec, one measure per spec,
//!
//! ```text
//! state-count k=2,3,4 filter=0.005,0.01 filter-stage=merged,per-sim
//! smoothed-state-count k=3 radius=1,2,3
//! average-state windows=1,5,10
//! domain
//! hamming threshold=0.25,0.5 stride=1,10
//! ```
//!
//! and a `[sweep]` table of a pipeline file:
//!
//! ```toml
//! [sweep]
//! state-count = { k = [2, 3, 4], filter = [0.005, 0.01] }
//! smoothed-state-count = { radius = [1, 2, 3] }
//! average-state = { windows = [1, 5, 10] }
//! domain = {}
//! hamming = { threshold = [0.25, 0.5], stride = [1, 10] }
//! ```
//!
//! A parameter not listed takes its default (K = 3, T = 0.01, filter stage merged,
//! R = 2, W = 10, threshold 0.5, stride 10). Setting names: `state-count-k3-filter0.01`
//! (with `-per-sim` appended when the filter applies per simulation),
//! `smoothed-state-count-k3-filter0.01-radius2` (likewise), `average-state-windows10`,
//! `domain`, `hamming-threshold0.5-stride10`.
//!
//! An entry that is not a measure names an external treatment of the pipeline (the run's
//! experiment pipeline, or `--pipeline`'s), and its keys are its command's options
//! ([`ExternalSweep`]): `GRID cells=5,10,20` or `GRID = { cells = [5, 10, 20] }` replaces
//! the value after `--cells` in GRID's command, one setting per value; `PyAS-10` (or
//! `PyAS-10 = {}`) is the treatment's command as it is. Its settings are named
//! `external-GRID-cells-5` ([`crate::characterise::ExternalMeasure::setting_name`]). A
//! measure's name that is also an external treatment's is refused as ambiguous.

mod external;

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

pub use external::ExternalSweep;

use crate::characterise::{DistanceKind, ExternalMeasure, Measure, ParamKeys};
use crate::evolve::spec::Treatment;

/// One setting of a sweep: a measure of the table with its parameters, or an external
/// treatment's measure with its command's swept arguments replaced.
#[derive(Clone, Debug, PartialEq)]
pub enum SweptMeasure {
    /// A measure of the table.
    Builtin(Measure),
    /// An external measure.
    External {
        /// The pipeline's treatment it is a setting of (the program's
        /// `SWARMTRACE_TREATMENT`).
        treatment: String,
        /// The measure, its command's swept arguments replaced.
        measure: ExternalMeasure,
    },
}

impl SweptMeasure {
    /// The setting's deterministic name, its directory under `OUT/sweep/`.
    pub fn setting_name(&self) -> String {
        match self {
            SweptMeasure::Builtin(m) => m.setting_name(),
            SweptMeasure::External { treatment, measure } => measure.setting_name(treatment),
        }
    }

    /// The measure's name (`external` for an external one).
    pub fn name(&self) -> &'static str {
        match self {
            SweptMeasure::Builtin(m) => m.name(),
            SweptMeasure::External { .. } => ExternalMeasure::NAME,
        }
    }

    /// The distance between its characterisations.
    pub fn distance(&self) -> DistanceKind {
        match self {
            SweptMeasure::Builtin(m) => m.distance(),
            SweptMeasure::External { measure, .. } => measure.distance,
        }
    }

    /// Its parameters as JSON (a characterisation file's `params`; an external measure's
    /// command, output, distance and files with their digests).
    pub fn params_json(&self) -> serde_json::Value {
        match self {
            SweptMeasure::Builtin(m) => m.params_json(),
            SweptMeasure::External { measure, .. } => measure.params_json(),
        }
    }

    /// The external treatment it is a setting of, if it is external.
    pub fn treatment(&self) -> Option<&str> {
        match self {
            SweptMeasure::Builtin(_) => None,
            SweptMeasure::External { treatment, .. } => Some(treatment),
        }
    }
}

/// A sweep of one measure of the table or of one external treatment.
#[derive(Clone, Debug, PartialEq)]
pub enum Sweep {
    /// A measure's sweep.
    Measure(MeasureSweep),
    /// An external treatment's sweep.
    External(ExternalSweep),
}

impl From<MeasureSweep> for Sweep {
    fn from(s: MeasureSweep) -> Self {
        Sweep::Measure(s)
    }
}

impl Sweep {
    /// The settings, in the order of the lists.
    pub fn settings(&self) -> Vec<SweptMeasure> {
        match self {
            Sweep::Measure(s) => s
                .settings()
                .into_iter()
                .map(SweptMeasure::Builtin)
                .collect(),
            Sweep::External(s) => s.settings(),
        }
    }
}

/// The treatments a sweep's entries that are not measures are looked up in: those of a
/// pipeline file.
#[derive(Clone, Copy, Debug)]
pub struct Treatments<'a> {
    /// The pipeline file (named in errors), if there is one.
    pub file: Option<&'a Path>,
    /// Its treatments.
    pub list: &'a [Treatment],
}

impl Treatments<'static> {
    /// No pipeline: only measures of the table can be swept.
    pub const NONE: Treatments<'static> = Treatments {
        file: None,
        list: &[],
    };
}

/// Whether the first word of a spec (or a `[sweep]` entry) is a measure's name (or
/// `fitness`), so that the spec needs no pipeline's treatments.
pub fn names_a_measure(spec: &str) -> bool {
    spec.split_whitespace()
        .next()
        .is_none_or(|w| w == "fitness" || Measure::by_name(w).is_some())
}

/// Refuses a measure's name that is also an external treatment's name.
fn not_ambiguous(
    name: &str,
    treatments: &Treatments<'_>,
    err: &dyn Fn(&str, String) -> SweepError,
) -> Result<(), SweepError> {
    if treatments
        .list
        .iter()
        .any(|t| t.name == name && t.external.is_some())
    {
        return Err(err(
            name,
            format!(
                "ambiguous: {name} is a measure and an external treatment of the pipeline; \
                 rename the treatment to sweep it"
            ),
        ));
    }
    Ok(())
}

/// A malformed sweep; names the spec (or `sweep` table) and the key at fault.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{source_name}: key `{key}`: {what}")]
pub struct SweepError {
    /// The spec as given (quoted) or the pipeline table (`[sweep]`).
    pub source_name: String,
    /// The key at fault (`k`, `filter`, `sweep.state-count.k`, or the measure's name).
    pub key: String,
    /// What is wrong.
    pub what: String,
}

/// One measure's lists of values, checked: the measure at its defaults and, for each
/// of its keys that is swept, the values (each a [`ParamKeys`] giving that key alone).
/// Everything comes from the measure's own file ([`crate::characterise::MeasureDef`]:
/// its keys, `with_keys`, `validate`, `setting_name`), so a measure added to the table
/// of [`crate::characterise`] can be swept with no change here.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasureSweep {
    /// The measure with its default parameters.
    measure: Measure,
    /// `(pipeline key, values)` in the order of the measure's keys; keys not swept are
    /// absent and keep their default.
    lists: Vec<(&'static str, Vec<ParamKeys>)>,
}

/// A sweep key as written (`filter-stage`) from a pipeline key (`filter_stage`).
fn spelt(key: &str) -> String {
    key.replace('_', "-")
}

impl MeasureSweep {
    /// The measure swept (at its defaults).
    pub fn measure(&self) -> Measure {
        self.measure
    }

    /// The settings, in the order of the lists (the measure's last key varies fastest).
    pub fn settings(&self) -> Vec<Measure> {
        let mut combos = vec![ParamKeys::default()];
        for (_, values) in &self.lists {
            combos = combos
                .iter()
                .flat_map(|c| values.iter().map(move |v| c.overlay(v)))
                .collect();
        }
        combos.iter().map(|c| self.measure.with_keys(c)).collect()
    }

    /// Builds and checks the sweep of `measure` from text lists (`key` as written, its
    /// values' text): every key is one of the measure's, given once, with a non-empty
    /// list of valid values and no repeats; every combination is valid.
    fn build(
        measure: &str,
        lists: &[(String, Vec<String>)],
        err: &dyn Fn(&str, String) -> SweepError,
    ) -> Result<MeasureSweep, SweepError> {
        let names = Measure::names().join(", ");
        if measure == "fitness" {
            return Err(err(
                measure,
                "fitness is not a characterisation; nothing to sweep".into(),
            ));
        }
        let m = Measure::by_name(measure)
            .ok_or_else(|| err(measure, format!("unknown measure; expected one of {names}")))?;
        for (i, (key, _)) in lists.iter().enumerate() {
            if !m.keys().iter().any(|k| spelt(k) == *key) {
                let known = if m.keys().is_empty() {
                    "it has no parameters".to_string()
                } else {
                    let ks: Vec<String> = m.keys().iter().map(|k| spelt(k)).collect();
                    format!("its keys are {}", ks.join(", "))
                };
                return Err(err(key, format!("unknown key of {measure}; {known}")));
            }
            if lists[..i].iter().any(|(k, _)| k == key) {
                return Err(err(key, "given twice".into()));
            }
        }
        let mut checked = Vec::new();
        for &key in m.keys() {
            let Some((written, texts)) = lists.iter().find(|(k, _)| *k == spelt(key)) else {
                continue;
            };
            let e = |what: String| err(written, what);
            if texts.is_empty() {
                return Err(e("the list of values is empty".into()));
            }
            let mut values: Vec<ParamKeys> = Vec::new();
            for text in texts {
                if text.is_empty() {
                    return Err(e(
                        "empty value (expected a comma-separated, non-empty list)".into(),
                    ));
                }
                let mut v = ParamKeys::default();
                v.set_text(key, text).map_err(&e)?;
                if values.contains(&v) {
                    return Err(e(format!("value {text} is listed twice")));
                }
                m.with_keys(&v).validate().map_err(|x| e(x.to_string()))?;
                values.push(v);
            }
            checked.push((key, values));
        }
        let sweep = MeasureSweep {
            measure: m,
            lists: checked,
        };
        for s in sweep.settings() {
            s.validate().map_err(|x| err(measure, x.to_string()))?;
        }
        Ok(sweep)
    }
}

/// The deterministic name of a setting (its directory under `OUT/sweep/`), as its
/// measure's file gives it ([`Measure::setting_name`]).
pub fn setting_name(m: &Measure) -> String {
    m.setting_name()
}

/// Every setting of `sweeps`, each once, sorted by name. Two different settings of one
/// name (external treatments whose names and arguments join into the same name) are an
/// error naming it.
pub fn settings(sweeps: &[Sweep]) -> Result<Vec<(String, SweptMeasure)>, SweepError> {
    let mut all: BTreeMap<String, SweptMeasure> = Default::default();
    for s in sweeps {
        for m in s.settings() {
            let name = m.setting_name();
            match all.get(&name) {
                Some(other) if *other != m => {
                    return Err(SweepError {
                        source_name: "the sweep".into(),
                        key: name,
                        what: format!(
                            "two settings have this directory name: {} and {}",
                            other.params_json(),
                            m.params_json()
                        ),
                    });
                }
                _ => {
                    all.insert(name, m);
                }
            }
        }
    }
    Ok(all.into_iter().collect())
}

/// What the sweep keys of every measure are and what they default to, one
/// `measure key (default), …` entry per measure (for `--sweep`'s help).
pub fn keys_help() -> String {
    Measure::defaults()
        .iter()
        .map(|m| {
            let params = m.params_json();
            let keys: Vec<String> = m
                .keys()
                .iter()
                .map(|k| {
                    // A default the parameters leave out of their JSON (the filter
                    // stage) is the choice that leaves the measure as it is.
                    let d = match &params[*k] {
                        serde_json::Value::String(s) => s.clone(),
                        serde_json::Value::Null => ParamKeys::choices(k)
                            .iter()
                            .find(|c| {
                                let mut v = ParamKeys::default();
                                v.set_text(k, c).is_ok() && m.with_keys(&v) == *m
                            })
                            .map_or("?".to_string(), |c| c.to_string()),
                        v => v.to_string(),
                    };
                    format!("{} ({d})", spelt(k))
                })
                .collect();
            if keys.is_empty() {
                format!("{} none", m.name())
            } else {
                format!("{} {}", m.name(), keys.join(", "))
            }
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Parses a command-line spec of a measure of the table: its name, then `key=v1,v2,…`
/// words.
pub fn parse_spec(spec: &str) -> Result<MeasureSweep, SweepError> {
    let err = spec_err(spec);
    let (measure, lists) = spec_words(spec, &err)?;
    MeasureSweep::build(measure, &lists, &err)
}

/// Parses a command-line spec: a measure's name or an external treatment's of
/// `treatments`, then `key=v1,v2,…` words.
pub fn parse_spec_in(spec: &str, treatments: &Treatments<'_>) -> Result<Sweep, SweepError> {
    let err = spec_err(spec);
    let (name, lists) = spec_words(spec, &err)?;
    if names_a_measure(spec) {
        not_ambiguous(name, treatments, &err)?;
        return MeasureSweep::build(name, &lists, &err).map(Sweep::Measure);
    }
    ExternalSweep::build(name, &lists, treatments, &err).map(Sweep::External)
}

/// The error of spec `spec` at `key`.
fn spec_err(spec: &str) -> impl Fn(&str, String) -> SweepError + '_ {
    move |key: &str, what: String| SweepError {
        source_name: format!("--sweep '{spec}'"),
        key: key.to_string(),
        what,
    }
}

/// A spec's `key=v1,v2,…` lists, as text.
type Lists = Vec<(String, Vec<String>)>;

/// A spec's first word and its lists.
fn spec_words<'a>(
    spec: &'a str,
    err: &dyn Fn(&str, String) -> SweepError,
) -> Result<(&'a str, Lists), SweepError> {
    let mut words = spec.split_whitespace();
    let measure = words.next().ok_or_else(|| {
        err(
            "measure",
            format!(
                "empty; expected a measure ({}) or an external treatment",
                Measure::names().join(", ")
            ),
        )
    })?;
    let mut lists = Vec::new();
    for w in words {
        let (key, values) = w.split_once('=').ok_or_else(|| {
            err(
                w,
                "expected key=v1,v2,… (no spaces around `=` or `,`)".into(),
            )
        })?;
        lists.push((
            key.to_string(),
            values.split(',').map(str::to_string).collect(),
        ));
    }
    Ok((measure, lists))
}

/// `[sweep]` of a pipeline file: one entry per measure or external treatment swept,
/// `measure = { key = [v, …], … }` (checked by [`SweepTable::sweeps`], with errors naming
/// `sweep.<measure>.<key>`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct SweepTable(pub BTreeMap<String, BTreeMap<String, toml::Value>>);

/// The text of one value of a `[sweep]` list, as a spec would write it.
fn value_text(v: &toml::Value) -> Result<String, String> {
    match v {
        toml::Value::Integer(i) => Ok(i.to_string()),
        toml::Value::Float(f) => Ok(f.to_string()),
        toml::Value::String(s) => Ok(s.clone()),
        other => Err(format!(
            "a value must be a number or a string, not {}",
            other.type_str()
        )),
    }
}

impl SweepTable {
    /// The table's sweeps, checked, an entry that is not a measure looked up among the
    /// external treatments of `treatments`; errors name the dotted key
    /// (`sweep.state-count.k`, `sweep.GRID.cells`).
    pub fn sweeps(&self, treatments: &Treatments<'_>) -> Result<Vec<Sweep>, SweepError> {
        let mut v = Vec::new();
        for (measure, entry) in &self.0 {
            let err = |key: &str, what: String| SweepError {
                source_name: "[sweep]".into(),
                key: if key == measure {
                    format!("sweep.{measure}")
                } else {
                    format!("sweep.{measure}.{key}")
                },
                what,
            };
            let mut lists = Vec::new();
            for (key, values) in entry {
                let toml::Value::Array(values) = values else {
                    return Err(err(key, "expected a list of values, as [1, 2]".into()));
                };
                let texts = values
                    .iter()
                    .map(value_text)
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|w| err(key, w))?;
                lists.push((key.clone(), texts));
            }
            v.push(if names_a_measure(measure) {
                not_ambiguous(measure, treatments, &err)?;
                MeasureSweep::build(measure, &lists, &err)?.into()
            } else {
                Sweep::External(ExternalSweep::build(measure, &lists, treatments, &err)?)
            });
        }
        if v.is_empty() {
            return Err(SweepError {
                source_name: "[sweep]".into(),
                key: "sweep".into(),
                what: format!(
                    "names no measure (expected {})",
                    Measure::names().join(", ")
                ),
            });
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::SmoothedStateCountParams;

    /// The named settings of measures' sweeps.
    fn named(sweeps: Vec<MeasureSweep>) -> Vec<(String, SweptMeasure)> {
        let sweeps: Vec<Sweep> = sweeps.into_iter().map(Sweep::from).collect();
        settings(&sweeps).unwrap()
    }

    #[test]
    fn every_measure_of_the_table_can_be_swept() {
        // Nothing here names a measure: every measure of the table in
        // `crate::characterise` is swept through its own file's keys.
        for m in Measure::defaults() {
            let settings = parse_spec(m.name()).unwrap().settings();
            assert_eq!(settings, [m], "{}", m.name());
            assert_eq!(setting_name(&settings[0]), settings[0].setting_name());
            let help = keys_help();
            assert!(help.contains(m.name()), "{help}");
            for k in m.keys() {
                assert!(help.contains(&spelt(k)), "{help}");
            }
        }
        assert!(keys_help().contains("state-count k (3), filter (0.01), filter-stage (merged)"));
    }

    #[test]
    fn a_spec_expands_to_the_product_with_stable_names() {
        let s = parse_spec("state-count k=2,3 filter=0.005,0.01").unwrap();
        let names: Vec<String> = named(vec![s]).into_iter().map(|(n, _)| n).collect();
        assert_eq!(
            names,
            [
                "state-count-k2-filter0.005",
                "state-count-k2-filter0.01",
                "state-count-k3-filter0.005",
                "state-count-k3-filter0.01"
            ]
        );
        let a = parse_spec("average-state windows=1,10").unwrap();
        assert_eq!(a.settings().len(), 2);
        assert_eq!(parse_spec("domain").unwrap().settings(), [Measure::Domain]);
        assert_eq!(
            parse_spec("state-count filter-stage=per-sim,merged")
                .unwrap()
                .settings()
                .len(),
            2
        );
    }

    #[test]
    fn bad_specs_name_the_key() {
        for (spec, key) in [
            ("state-count kk=2", "kk"),
            ("state-count k=1", "k"),
            ("state-count k=2,,3", "k"),
            ("state-count k=", "k"),
            ("state-count filter=1.5", "filter"),
            ("state-count k=x", "k"),
            ("state-count k=2,2", "k"),
            ("state-count filter-stage=both", "filter-stage"),
            ("average-state windows=0", "windows"),
            ("smoothed-state-count radius=0", "radius"),
            ("smoothed-state-count radius=4", "radius"),
            ("smoothed-state-count radius=2,2", "radius"),
            ("smoothed-state-count k=1 radius=2", "k"),
            ("smoothed-state-count windows=10", "windows"),
            ("state-count radius=2", "radius"),
            ("average-state k=3", "k"),
            ("domain k=3", "k"),
            ("novelty k=3", "novelty"),
            ("hamming threshold=1.5", "threshold"),
            ("hamming threshold=-0.1", "threshold"),
            ("hamming stride=0", "stride"),
            ("hamming stride=1,1", "stride"),
            ("hamming windows=10", "windows"),
        ] {
            let e = parse_spec(spec).unwrap_err();
            assert_eq!(e.key, key, "{spec}: {e}");
        }
    }

    #[test]
    fn a_table_means_the_same_as_the_specs() {
        let t: SweepTable = toml::from_str(
            "state-count = { k = [2, 3], filter = [0.005, 0.01] }\naverage-state = { windows = [1, 10] }",
        )
        .unwrap();
        assert_eq!(
            settings(&t.sweeps(&Treatments::NONE).unwrap()).unwrap(),
            named(vec![
                parse_spec("state-count k=2,3 filter=0.005,0.01").unwrap(),
                parse_spec("average-state windows=1,10").unwrap()
            ])
        );
        let t: SweepTable =
            toml::from_str("hamming = { threshold = [0.25, 0.5], stride = [1, 10] }").unwrap();
        let h = settings(&t.sweeps(&Treatments::NONE).unwrap()).unwrap();
        assert_eq!(
            h,
            named(vec![
                parse_spec("hamming threshold=0.25,0.5 stride=1,10").unwrap()
            ])
        );
        assert_eq!(
            h.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(),
            [
                "hamming-threshold0.25-stride1",
                "hamming-threshold0.25-stride10",
                "hamming-threshold0.5-stride1",
                "hamming-threshold0.5-stride10"
            ]
        );
        let t: SweepTable = toml::from_str("hamming = { stride = [0] }").unwrap();
        assert_eq!(
            t.sweeps(&Treatments::NONE).unwrap_err().key,
            "sweep.hamming.stride"
        );
        for (table, key) in [
            ("hamming = { k = [2] }", "sweep.hamming.k"),
            ("hamming = { stride = 10 }", "sweep.hamming.stride"),
            ("hamming = { stride = [true] }", "sweep.hamming.stride"),
            ("hamming = { stride = [2.5] }", "sweep.hamming.stride"),
            ("novelty = {}", "sweep.novelty"),
            ("fitness = {}", "sweep.fitness"),
            (
                "state-count = { filter_stage = [\"merged\"] }",
                "sweep.state-count.filter_stage",
            ),
            (
                "state-count = { filter-stage = [\"both\"] }",
                "sweep.state-count.filter-stage",
            ),
        ] {
            let t: SweepTable = toml::from_str(table).unwrap();
            assert_eq!(t.sweeps(&Treatments::NONE).unwrap_err().key, key, "{table}");
        }
        assert_eq!(
            SweepTable::default()
                .sweeps(&Treatments::NONE)
                .unwrap_err()
                .key,
            "sweep",
            "an empty table"
        );
        let t: SweepTable = toml::from_str("state-count = { k = [] }").unwrap();
        assert_eq!(
            t.sweeps(&Treatments::NONE).unwrap_err().key,
            "sweep.state-count.k"
        );
        let t: SweepTable = toml::from_str("state-count = { kk = [2] }").unwrap();
        assert_eq!(
            t.sweeps(&Treatments::NONE).unwrap_err().key,
            "sweep.state-count.kk"
        );
    }

    #[test]
    fn a_smoothed_sweep_spec_and_table_agree() {
        let s = parse_spec("smoothed-state-count k=3 radius=1,2,3").unwrap();
        let names: Vec<String> = named(vec![s.clone()]).into_iter().map(|(n, _)| n).collect();
        assert_eq!(
            names,
            [
                "smoothed-state-count-k3-filter0.01-radius1",
                "smoothed-state-count-k3-filter0.01-radius2",
                "smoothed-state-count-k3-filter0.01-radius3"
            ]
        );
        assert_eq!(
            s.settings()[1],
            Measure::SmoothedStateCount(SmoothedStateCountParams::default())
        );
        let t: SweepTable =
            toml::from_str("smoothed-state-count = { k = [3], radius = [1, 2, 3] }").unwrap();
        assert_eq!(
            settings(&t.sweeps(&Treatments::NONE).unwrap()).unwrap(),
            named(vec![s])
        );
        let per = parse_spec("smoothed-state-count filter-stage=per-sim").unwrap();
        assert_eq!(
            named(vec![per])[0].0,
            "smoothed-state-count-k3-filter0.01-radius2-per-sim"
        );
        let t: SweepTable = toml::from_str("smoothed-state-count = { radius = [4] }").unwrap();
        assert_eq!(
            t.sweeps(&Treatments::NONE).unwrap_err().key,
            "sweep.smoothed-state-count.radius"
        );
        let t: SweepTable = toml::from_str("smoothed-state-count = { windows = [2] }").unwrap();
        let e = t.sweeps(&Treatments::NONE).unwrap_err();
        assert!(e.to_string().contains("windows"), "{e}");
    }
}
