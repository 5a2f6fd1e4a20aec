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

use serde::{Deserialize, Serialize};

use crate::characterise::{
    AverageStateParams, FilterStage, HammingParams, Measure, SmoothedStateCountParams,
    StateCountParams,
};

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

/// The measures a sweep may name (every measure of the table in [`crate::characterise`];
/// a test checks it).
pub const MEASURES: &[&str] = &[
    "state-count",
    "smoothed-state-count",
    "average-state",
    "domain",
    "hamming",
];

/// One measure's lists of values (every list non-empty; defaults filled in).
#[derive(Clone, Debug, PartialEq)]
pub enum MeasureSweep {
    /// State count: K × T × filter stage.
    StateCount {
        /// Levels K.
        k: Vec<u32>,
        /// Thresholds T.
        filter: Vec<f64>,
        /// Filter stages.
        filter_stage: Vec<FilterStage>,
    },
    /// Smoothed state count: K × T × filter stage × radius R.
    SmoothedStateCount {
        /// Levels K.
        k: Vec<u32>,
        /// Thresholds T.
        filter: Vec<f64>,
        /// Filter stages.
        filter_stage: Vec<FilterStage>,
        /// Radii R.
        radius: Vec<u32>,
    },
    /// Average state: windows W.
    AverageState {
        /// Windows W.
        windows: Vec<u32>,
    },
    /// The domain measure (no parameters).
    Domain,
    /// Hamming: threshold × stride.
    Hamming {
        /// Thresholds.
        threshold: Vec<f64>,
        /// Strides.
        stride: Vec<u32>,
    },
}

impl MeasureSweep {
    /// The settings, in the order of the lists (the last key varies fastest).
    pub fn settings(&self) -> Vec<Measure> {
        match self {
            MeasureSweep::StateCount {
                k,
                filter,
                filter_stage,
            } => {
                let mut v = Vec::new();
                for &k in k {
                    for &filter in filter {
                        for &filter_stage in filter_stage {
                            v.push(Measure::StateCount(StateCountParams {
                                k,
                                filter,
                                filter_stage,
                            }));
                        }
                    }
                }
                v
            }
            MeasureSweep::SmoothedStateCount {
                k,
                filter,
                filter_stage,
                radius,
            } => {
                let mut v = Vec::new();
                for &k in k {
                    for &filter in filter {
                        for &filter_stage in filter_stage {
                            for &radius in radius {
                                v.push(Measure::SmoothedStateCount(SmoothedStateCountParams {
                                    k,
                                    filter,
                                    filter_stage,
                                    radius,
                                }));
                            }
                        }
                    }
                }
                v
            }
            MeasureSweep::AverageState { windows } => windows
                .iter()
                .map(|&windows| Measure::AverageState(AverageStateParams { windows }))
                .collect(),
            MeasureSweep::Domain => vec![Measure::Domain],
            MeasureSweep::Hamming { threshold, stride } => {
                let mut v = Vec::new();
                for &threshold in threshold {
                    for &stride in stride {
                        v.push(Measure::Hamming(HammingParams { threshold, stride }));
                    }
                }
                v
            }
        }
    }
}

/// The deterministic name of a setting (its directory under `OUT/sweep/`), as its
/// measure's file gives it ([`Measure::setting_name`]).
pub fn setting_name(m: &Measure) -> String {
    m.setting_name()
}

/// Every setting of `sweeps`, each once, sorted by name.
pub fn settings(sweeps: &[MeasureSweep]) -> Vec<(String, Measure)> {
    let mut all: std::collections::BTreeMap<String, Measure> = Default::default();
    for s in sweeps {
        for m in s.settings() {
            all.insert(setting_name(&m), m);
        }
    }
    all.into_iter().collect()
}

/// Checks every value of a list and that the list is non-empty and has no repeats.
fn check_list<T: PartialEq + std::fmt::Display + Copy>(
    values: &[T],
    err: &dyn Fn(String) -> SweepError,
    validate: impl Fn(T) -> Result<(), crate::characterise::ParamError>,
) -> Result<(), SweepError> {
    if values.is_empty() {
        return Err(err("the list of values is empty".into()));
    }
    for (i, &v) in values.iter().enumerate() {
        if values[..i].contains(&v) {
            return Err(err(format!("value {v} is listed twice")));
        }
        validate(v).map_err(|e| err(e.to_string()))?;
    }
    Ok(())
}

/// Builds and checks a state-count sweep (absent lists take the default).
fn state_count(
    k: Option<Vec<u32>>,
    filter: Option<Vec<f64>>,
    filter_stage: Option<Vec<FilterStage>>,
    err: &dyn Fn(&str, String) -> SweepError,
) -> Result<MeasureSweep, SweepError> {
    let d = StateCountParams::default();
    let k = k.unwrap_or(vec![d.k]);
    let filter = filter.unwrap_or(vec![d.filter]);
    let filter_stage = filter_stage.unwrap_or(vec![d.filter_stage]);
    check_list(&k, &|w| err("k", w), |k| {
        StateCountParams { k, ..d }.validate()
    })?;
    check_list(&filter, &|w| err("filter", w), |filter| {
        StateCountParams { filter, ..d }.validate()
    })?;
    let names: Vec<&str> = filter_stage.iter().map(|s| s.name()).collect();
    check_list(&names, &|w| err("filter-stage", w), |_| Ok(()))?;
    Ok(MeasureSweep::StateCount {
        k,
        filter,
        filter_stage,
    })
}

/// Builds and checks a smoothed state-count sweep (absent lists take the default).
fn smoothed_state_count(
    k: Option<Vec<u32>>,
    filter: Option<Vec<f64>>,
    filter_stage: Option<Vec<FilterStage>>,
    radius: Option<Vec<u32>>,
    err: &dyn Fn(&str, String) -> SweepError,
) -> Result<MeasureSweep, SweepError> {
    let MeasureSweep::StateCount {
        k,
        filter,
        filter_stage,
    } = state_count(k, filter, filter_stage, err)?
    else {
        unreachable!("state_count builds a state-count sweep")
    };
    let d = SmoothedStateCountParams::default();
    let radius = radius.unwrap_or(vec![d.radius]);
    check_list(&radius, &|w| err("radius", w), |radius| {
        SmoothedStateCountParams { radius, ..d }.validate()
    })?;
    Ok(MeasureSweep::SmoothedStateCount {
        k,
        filter,
        filter_stage,
        radius,
    })
}

/// Builds and checks an average-state sweep.
fn average_state(
    windows: Option<Vec<u32>>,
    err: &dyn Fn(&str, String) -> SweepError,
) -> Result<MeasureSweep, SweepError> {
    let windows = windows.unwrap_or(vec![AverageStateParams::default().windows]);
    check_list(&windows, &|w| err("windows", w), |windows| {
        AverageStateParams { windows }.validate()
    })?;
    Ok(MeasureSweep::AverageState { windows })
}

/// Builds and checks a Hamming sweep.
fn hamming(
    threshold: Option<Vec<f64>>,
    stride: Option<Vec<u32>>,
    err: &dyn Fn(&str, String) -> SweepError,
) -> Result<MeasureSweep, SweepError> {
    let d = HammingParams::default();
    let threshold = threshold.unwrap_or(vec![d.threshold]);
    let stride = stride.unwrap_or(vec![d.stride]);
    check_list(&threshold, &|w| err("threshold", w), |threshold| {
        HammingParams { threshold, ..d }.validate()
    })?;
    check_list(&stride, &|w| err("stride", w), |stride| {
        HammingParams { stride, ..d }.validate()
    })?;
    Ok(MeasureSweep::Hamming { threshold, stride })
}

/// Parses a command-line spec: a measure name, then `key=v1,v2,…` words.
pub fn parse_spec(spec: &str) -> Result<MeasureSweep, SweepError> {
    let source_name = format!("--sweep '{spec}'");
    let err = |key: &str, what: String| SweepError {
        source_name: source_name.clone(),
        key: key.to_string(),
        what,
    };
    let mut words = spec.split_whitespace();
    let measure = words.next().ok_or_else(|| {
        err(
            "measure",
            format!("empty; expected a measure ({})", MEASURES.join(", ")),
        )
    })?;
    let keys: &[&str] = match measure {
        "state-count" => &["k", "filter", "filter-stage"],
        "smoothed-state-count" => &["k", "filter", "filter-stage", "radius"],
        "average-state" => &["windows"],
        "domain" => &[],
        "hamming" => &["threshold", "stride"],
        "fitness" => {
            return Err(err(
                measure,
                "fitness is not a characterisation; nothing to sweep".into(),
            ));
        }
        _ => {
            return Err(err(
                measure,
                format!("unknown measure; expected one of {}", MEASURES.join(", ")),
            ));
        }
    };
    let mut lists: Vec<(&str, Vec<&str>)> = Vec::new();
    for w in words {
        let (key, values) = w.split_once('=').ok_or_else(|| {
            err(
                w,
                "expected key=v1,v2,… (no spaces around `=` or `,`)".into(),
            )
        })?;
        if !keys.contains(&key) {
            let known = if keys.is_empty() {
                "it has no parameters".to_string()
            } else {
                format!("its keys are {}", keys.join(", "))
            };
            return Err(err(key, format!("unknown key of {measure}; {known}")));
        }
        if lists.iter().any(|(k, _)| *k == key) {
            return Err(err(key, "given twice".into()));
        }
        let values: Vec<&str> = values.split(',').collect();
        if values.iter().any(|v| v.is_empty()) {
            return Err(err(
                key,
                "empty value (expected a comma-separated, non-empty list)".into(),
            ));
        }
        lists.push((key, values));
    }
    fn parse<T: std::str::FromStr>(
        lists: &[(&str, Vec<&str>)],
        key: &str,
        what: &str,
        err: &dyn Fn(&str, String) -> SweepError,
    ) -> Result<Option<Vec<T>>, SweepError> {
        let Some((_, vs)) = lists.iter().find(|(k, _)| *k == key) else {
            return Ok(None);
        };
        vs.iter()
            .map(|v| {
                v.parse::<T>()
                    .map_err(|_| err(key, format!("`{v}` is not {what}")))
            })
            .collect::<Result<Vec<T>, _>>()
            .map(Some)
    }
    match measure {
        "state-count" | "smoothed-state-count" => {
            let stages = parse::<String>(&lists, "filter-stage", "", &err)?
                .map(|vs| {
                    vs.iter()
                        .map(|v| match v.as_str() {
                            "merged" => Ok(FilterStage::Merged),
                            "per-sim" => Ok(FilterStage::PerSim),
                            _ => Err(err(
                                "filter-stage",
                                format!("`{v}` is not merged or per-sim"),
                            )),
                        })
                        .collect::<Result<Vec<_>, _>>()
                })
                .transpose()?;
            if measure == "smoothed-state-count" {
                return smoothed_state_count(
                    parse(&lists, "k", "an integer", &err)?,
                    parse(&lists, "filter", "a number", &err)?,
                    stages,
                    parse(&lists, "radius", "an integer", &err)?,
                    &err,
                );
            }
            state_count(
                parse(&lists, "k", "an integer", &err)?,
                parse(&lists, "filter", "a number", &err)?,
                stages,
                &err,
            )
        }
        "average-state" => average_state(parse(&lists, "windows", "an integer", &err)?, &err),
        "hamming" => hamming(
            parse(&lists, "threshold", "a number", &err)?,
            parse(&lists, "stride", "an integer", &err)?,
            &err,
        ),
        _ => Ok(MeasureSweep::Domain),
    }
}

/// `[sweep]` of a pipeline file: one optional entry per measure.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct SweepTable {
    /// `state-count = { k = [...], filter = [...], filter-stage = [...] }`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_count: Option<StateCountLists>,
    /// `smoothed-state-count = { k = [...], filter = [...], filter-stage = [...],
    /// radius = [...] }`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothed_state_count: Option<SmoothedStateCountLists>,
    /// `average-state = { windows = [...] }`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub average_state: Option<AverageStateLists>,
    /// `domain = {}`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub domain: Option<DomainLists>,
    /// `hamming = { threshold = [...], stride = [...] }`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hamming: Option<HammingLists>,
}

/// The Hamming lists of a `[sweep]` table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct HammingLists {
    /// Thresholds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold: Option<Vec<f64>>,
    /// Strides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stride: Option<Vec<u32>>,
}

/// The state-count lists of a `[sweep]` table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct StateCountLists {
    /// Levels K.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<Vec<u32>>,
    /// Thresholds T.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<Vec<f64>>,
    /// Filter stages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter_stage: Option<Vec<FilterStage>>,
}

/// The smoothed state-count lists of a `[sweep]` table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct SmoothedStateCountLists {
    /// Levels K.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<Vec<u32>>,
    /// Thresholds T.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<Vec<f64>>,
    /// Filter stages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter_stage: Option<Vec<FilterStage>>,
    /// Radii R.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<Vec<u32>>,
}

/// The average-state lists of a `[sweep]` table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct AverageStateLists {
    /// Windows W.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub windows: Option<Vec<u32>>,
}

/// The domain entry of a `[sweep]` table (no parameters).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainLists {}

/// The error maker of the `[sweep]` entry of `measure`: its keys are
/// `sweep.<measure>.<key>`.
fn table_err(measure: &'static str) -> impl Fn(&str, String) -> SweepError {
    move |key, what| SweepError {
        source_name: "[sweep]".into(),
        key: format!("sweep.{measure}.{key}"),
        what,
    }
}

impl SweepTable {
    /// The table's sweeps, checked; errors name the dotted key (`sweep.state-count.k`).
    pub fn sweeps(&self) -> Result<Vec<MeasureSweep>, SweepError> {
        let mut v = Vec::new();
        if let Some(s) = &self.state_count {
            let err = table_err("state-count");
            v.push(state_count(
                s.k.clone(),
                s.filter.clone(),
                s.filter_stage.clone(),
                &err,
            )?);
        }
        if let Some(s) = &self.smoothed_state_count {
            let err = table_err("smoothed-state-count");
            v.push(smoothed_state_count(
                s.k.clone(),
                s.filter.clone(),
                s.filter_stage.clone(),
                s.radius.clone(),
                &err,
            )?);
        }
        if let Some(s) = &self.average_state {
            let err = table_err("average-state");
            v.push(average_state(s.windows.clone(), &err)?);
        }
        if self.domain.is_some() {
            v.push(MeasureSweep::Domain);
        }
        if let Some(s) = &self.hamming {
            let err = table_err("hamming");
            v.push(hamming(s.threshold.clone(), s.stride.clone(), &err)?);
        }
        if v.is_empty() {
            return Err(SweepError {
                source_name: "[sweep]".into(),
                key: "sweep".into(),
                what: format!("names no measure (expected {})", MEASURES.join(", ")),
            });
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_measure_of_the_table_can_be_swept() {
        // A measure added to the table in `crate::characterise` needs, here, a
        // `MeasureSweep` variant, its keys in `parse_spec` and a `SweepTable` entry (and a
        // line of `SWEEP_HELP` in `cli/recharacterise.rs`).
        let mut table = Measure::names();
        table.sort();
        let mut here = MEASURES.to_vec();
        here.sort();
        assert_eq!(here, table);
        for &m in MEASURES {
            let settings = parse_spec(m).unwrap().settings();
            assert_eq!(settings, [Measure::by_name(m).unwrap()], "{m}");
            assert_eq!(setting_name(&settings[0]), settings[0].setting_name());
        }
    }

    #[test]
    fn a_spec_expands_to_the_product_with_stable_names() {
        let s = parse_spec("state-count k=2,3 filter=0.005,0.01").unwrap();
        let names: Vec<String> = settings(&[s]).into_iter().map(|(n, _)| n).collect();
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
        assert_eq!(parse_spec("domain").unwrap(), MeasureSweep::Domain);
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
            settings(&t.sweeps().unwrap()),
            settings(&[
                parse_spec("state-count k=2,3 filter=0.005,0.01").unwrap(),
                parse_spec("average-state windows=1,10").unwrap()
            ])
        );
        let t: SweepTable =
            toml::from_str("hamming = { threshold = [0.25, 0.5], stride = [1, 10] }").unwrap();
        let h = settings(&t.sweeps().unwrap());
        assert_eq!(
            h,
            settings(&[parse_spec("hamming threshold=0.25,0.5 stride=1,10").unwrap()])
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
        assert_eq!(t.sweeps().unwrap_err().key, "sweep.hamming.stride");
        assert!(toml::from_str::<SweepTable>("hamming = { k = [2] }").is_err());
        let t: SweepTable = toml::from_str("state-count = { k = [] }").unwrap();
        assert_eq!(t.sweeps().unwrap_err().key, "sweep.state-count.k");
        assert!(toml::from_str::<SweepTable>("state-count = { kk = [2] }").is_err());
    }

    #[test]
    fn a_smoothed_sweep_spec_and_table_agree() {
        let s = parse_spec("smoothed-state-count k=3 radius=1,2,3").unwrap();
        let names: Vec<String> = settings(std::slice::from_ref(&s))
            .into_iter()
            .map(|(n, _)| n)
            .collect();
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
        assert_eq!(settings(&t.sweeps().unwrap()), settings(&[s]));
        let per = parse_spec("smoothed-state-count filter-stage=per-sim").unwrap();
        assert_eq!(
            settings(&[per])[0].0,
            "smoothed-state-count-k3-filter0.01-radius2-per-sim"
        );
        let t: SweepTable = toml::from_str("smoothed-state-count = { radius = [4] }").unwrap();
        assert_eq!(
            t.sweeps().unwrap_err().key,
            "sweep.smoothed-state-count.radius"
        );
        let e =
            toml::from_str::<SweepTable>("smoothed-state-count = { windows = [2] }").unwrap_err();
        assert!(e.to_string().contains("windows"), "{e}");
    }
}
