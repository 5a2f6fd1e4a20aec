//! What every measure shares: the interface each measure's file implements
//! ([`MeasureDef`]), the [`Measure`] enum (declared by the table in the module root with
//! the `measures!` macro) that forwards to it, the parameters as the pipeline and the
//! command line give them ([`ParamKeys`]), the errors of parameters ([`ParamError`]), the
//! distances ([`DistanceKind`]), and the per-simulation partials and characterisations of
//! any measure ([`sim_partials`], [`merge_partials`], [`characterise`]).

use serde::{Deserialize, Serialize};

use super::canonical::Canonical;
use super::input::InputError;
use super::{BitSeq, FilterStage, Measure, SimBits, SimStateCount, SimStateLevels, StateCounts};
use crate::model::task::Task;
use crate::trace::TraceBatch;

/// Errors of measure parameters; each names the parameter (the pipeline key, which is also
/// the command-line flag) and the accepted range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A parameter is out of its range.
    #[error("{name} = {value} is out of range: expected {expected}")]
    Range {
        /// Parameter name.
        name: &'static str,
        /// The value given.
        value: String,
        /// The accepted range.
        expected: &'static str,
    },
    /// A parameter was given to a measure that does not use it.
    #[error("{name} applies only to --measure {measure}")]
    NotApplicable {
        /// Parameter (flag) name.
        name: &'static str,
        /// The measures that use it (`state-count or smoothed-state-count`).
        measure: String,
    },
}

/// A distance between characterisations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DistanceKind {
    /// Bray-Curtis dissimilarity of state-count maps.
    BrayCurtis,
    /// Manhattan (L1) distance of vectors.
    Manhattan,
    /// Euclidean (L2) distance of vectors.
    Euclidean,
    /// Normalised Hamming distance of bit sequences: the fraction of bits that differ.
    Hamming,
}

impl DistanceKind {
    /// The name used in file metadata.
    pub fn name(self) -> &'static str {
        match self {
            DistanceKind::BrayCurtis => "bray-curtis",
            DistanceKind::Manhattan => "manhattan",
            DistanceKind::Euclidean => "euclidean",
            DistanceKind::Hamming => "hamming",
        }
    }
}

/// The shape of a measure's characterisations, which fixes its file schema
/// ([`crate::characterise::io`]) and the distance functions that apply to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// Sparse state maps ([`Characterisation::StateCounts`]).
    StateCounts,
    /// Vectors of one length ([`Characterisation::Vector`]).
    Vector,
    /// Bit sequences ([`Characterisation::Bits`]).
    Bits,
}

/// Every measure parameter as a pipeline treatment table or the command line gives it:
/// `None` where not given (the measure's default applies). The keys are the pipeline's;
/// the flags are `--` and the key with `-` for `_`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ParamKeys {
    /// `k`: discretisation levels K (state counts).
    pub k: Option<u32>,
    /// `filter`: filter threshold T (state counts).
    pub filter: Option<f64>,
    /// `filter_stage`: where the filter applies (state counts).
    pub filter_stage: Option<FilterStage>,
    /// `windows`: time windows W (average state).
    pub windows: Option<u32>,
    /// `radius`: radius R of the state similarity (smoothed state count).
    pub radius: Option<u32>,
    /// `threshold`: binarisation threshold (Hamming).
    pub threshold: Option<f64>,
    /// `stride`: sampling stride in steps (Hamming).
    pub stride: Option<u32>,
}

impl ParamKeys {
    /// Every key, in this order: (pipeline key, command-line flag, whether it is given).
    pub fn given(&self) -> [(&'static str, &'static str, bool); 7] {
        [
            ("k", "--k", self.k.is_some()),
            ("filter", "--filter", self.filter.is_some()),
            (
                "filter_stage",
                "--filter-stage",
                self.filter_stage.is_some(),
            ),
            ("windows", "--windows", self.windows.is_some()),
            ("radius", "--radius", self.radius.is_some()),
            ("threshold", "--threshold", self.threshold.is_some()),
            ("stride", "--stride", self.stride.is_some()),
        ]
    }

    /// Sets the pipeline key `key` from its text (`3`, `0.01`, `per-sim`, as a sweep spec
    /// or a `[sweep]` list gives it). The error says what the text is not, or that the key
    /// is not one of [`ParamKeys::given`]'s.
    pub fn set_text(&mut self, key: &str, text: &str) -> Result<(), String> {
        fn num<T: std::str::FromStr>(text: &str, what: &str) -> Result<Option<T>, String> {
            text.parse::<T>()
                .map(Some)
                .map_err(|_| format!("`{text}` is not {what}"))
        }
        match key {
            "k" => self.k = num(text, "an integer")?,
            "filter" => self.filter = num(text, "a number")?,
            "windows" => self.windows = num(text, "an integer")?,
            "radius" => self.radius = num(text, "an integer")?,
            "threshold" => self.threshold = num(text, "a number")?,
            "stride" => self.stride = num(text, "an integer")?,
            "filter_stage" => {
                let stages = [FilterStage::Merged, FilterStage::PerSim];
                self.filter_stage =
                    Some(*stages.iter().find(|s| s.name() == text).ok_or_else(|| {
                        format!("`{text}` is not {}", ParamKeys::choices(key).join(" or "))
                    })?);
            }
            _ => return Err(format!("`{key}` is not a measure parameter")),
        }
        Ok(())
    }

    /// The values a key takes when it is a choice of names (`merged`, `per-sim` for
    /// `filter_stage`); empty for a number.
    pub fn choices(key: &str) -> &'static [&'static str] {
        match key {
            "filter_stage" => &["merged", "per-sim"],
            _ => &[],
        }
    }

    /// These keys with every key `over` gives replacing its value.
    pub fn overlay(self, over: &ParamKeys) -> ParamKeys {
        ParamKeys {
            k: over.k.or(self.k),
            filter: over.filter.or(self.filter),
            filter_stage: over.filter_stage.or(self.filter_stage),
            windows: over.windows.or(self.windows),
            radius: over.radius.or(self.radius),
            threshold: over.threshold.or(self.threshold),
            stride: over.stride.or(self.stride),
        }
    }
}

/// What a measure's file provides, implemented by the measure's parameter type (a unit
/// type for a measure without parameters). [`Measure`] forwards each of its methods to the
/// implementation of its variant, so nothing outside the measure's file matches on it.
pub trait MeasureDef {
    /// The measure's name: the pipeline's `measure = "…"`, `--measure`, file metadata.
    fn name(&self) -> &'static str;

    /// One line for `--measure`'s help: what the measure is, its flags, its distance.
    fn help(&self) -> &'static str;

    /// The [`ParamKeys`] keys the measure takes (its pipeline keys and flags).
    fn keys(&self) -> &'static [&'static str];

    /// The measure with these parameters, each key of `keys` that is given replacing its
    /// value (keys the measure does not take are ignored; [`Measure::check_keys`] refuses
    /// them).
    fn with_keys(&self, keys: &ParamKeys) -> Measure;

    /// The parameters as JSON (the `params` of file metadata; `{}` without parameters).
    fn params_json(&self) -> serde_json::Value;

    /// Checks the parameters.
    fn validate(&self) -> Result<(), ParamError>;

    /// The directory name of this setting in a parameter sweep (`OUT/sweep/NAME/`).
    fn setting_name(&self) -> String;

    /// The distance paired with the measure (DESIGN section 6).
    fn distance(&self) -> DistanceKind;

    /// The shape of the characterisations.
    fn shape(&self) -> Shape;

    /// Element names of the characterisation (of one window for the average state; of the
    /// canonical vector that is hashed for the state counts; of the bits of one robot-step
    /// for the Hamming measure).
    fn element_names(&self, task: Task) -> &'static [&'static str];

    /// Length of every vector (`None` unless the shape is [`Shape::Vector`]).
    fn vector_len(&self, task: Task) -> Option<usize> {
        let _ = task;
        None
    }

    /// A number every simulation's steps must be a multiple of (the average state's
    /// windows W, reported as `windows`), if any.
    fn steps_multiple(&self) -> Option<u32> {
        None
    }

    /// The trace columns the measure reads besides the id columns, in reading order.
    fn columns(&self, task: Task) -> Vec<&'static str>;

    /// What the per-simulation partials depend on (measures with equal kinds share them).
    fn partial_kind(&self) -> PartialKind;

    /// Per-simulation partials of every simulation in `rows` (any individuals, ordered).
    fn sim_partials(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Vec<SimPartial>, InputError>;

    /// Merges one individual's partials (all of this measure's kind).
    fn merge_partials(&self, partials: &[SimPartial], task: Task) -> Characterisation;

    /// The characterisation of one individual's simulations in `rows`.
    fn characterise(
        &self,
        rows: &TraceBatch,
        canon: &Canonical,
    ) -> Result<Characterisation, InputError>;
}

/// Declares [`Measure`] from the table of measures in the module root, one line per
/// measure (with its doc comment): `Variant(Params)`, `Params` implementing [`MeasureDef`],
/// or `Variant = Unit` for a measure without parameters (a unit variant, serialised as
/// `{"measure": name}` with no `params`; `Unit` is a unit struct implementing
/// [`MeasureDef`]). It generates the enum, [`Measure::def`] and [`Measure::defaults`].
macro_rules! measures {
    (@pat $p:ident $variant:ident ($params:ty)) => { Measure::$variant($p) };
    (@pat $p:ident $variant:ident) => { Measure::$variant };
    (@def $p:ident ($params:ty)) => { $p };
    (@def $p:ident = $unit:ident) => { &$unit };
    (@default $variant:ident ($params:ty)) => { Measure::$variant(<$params>::default()) };
    (@default $variant:ident) => { Measure::$variant };
    ($( $(#[$doc:meta])* $variant:ident $(($params:ty))? $(= $unit:ident)? ),* $(,)?) => {
        /// A measure with its parameters (serialised as `{"measure": name, "params": …}`).
        #[derive(Clone, Copy, Debug, PartialEq, ::serde::Serialize, ::serde::Deserialize)]
        #[serde(tag = "measure", content = "params", rename_all = "kebab-case")]
        pub enum Measure {
            $( $(#[$doc])* $variant $(($params))?, )*
        }

        impl Measure {
            /// The measure's own functions: its file's [`MeasureDef`] implementation.
            ///
            /// [`MeasureDef`]: crate::characterise::measure::MeasureDef
            pub fn def(&self) -> &dyn $crate::characterise::measure::MeasureDef {
                match self {
                    $( $crate::characterise::measure::measures!(@pat p $variant $(($params))?)
                        => $crate::characterise::measure::measures!(@def p $(($params))? $(= $unit)?), )*
                }
            }

            /// Every measure with its default parameters, in table order.
            pub fn defaults() -> Vec<Measure> {
                vec![ $( $crate::characterise::measure::measures!(@default $variant $(($params))?) ),* ]
            }
        }
    };
}
pub(crate) use measures;

impl Measure {
    /// The measure with its default parameters whose name is `name`.
    pub fn by_name(name: &str) -> Option<Measure> {
        Measure::defaults().into_iter().find(|m| m.name() == name)
    }

    /// The names of every measure, in table order.
    pub fn names() -> Vec<&'static str> {
        Measure::defaults().iter().map(|m| m.name()).collect()
    }

    /// The measure's name (`state-count`, `smoothed-state-count`, `average-state`,
    /// `domain`, `hamming`).
    pub fn name(&self) -> &'static str {
        self.def().name()
    }

    /// One line for `--measure`'s help.
    pub fn help(&self) -> &'static str {
        self.def().help()
    }

    /// The [`ParamKeys`] keys the measure takes.
    pub fn keys(&self) -> &'static [&'static str] {
        self.def().keys()
    }

    /// The measure with the given keys' values replacing its parameters.
    pub fn with_keys(&self, keys: &ParamKeys) -> Measure {
        self.def().with_keys(keys)
    }

    /// Refuses a given key the measure does not take, naming its flag and the measures
    /// that take it (checked in [`ParamKeys::given`]'s order).
    pub fn check_keys(&self, keys: &ParamKeys) -> Result<(), ParamError> {
        for (key, flag, given) in keys.given() {
            if given && !self.keys().contains(&key) {
                let owners: Vec<&str> = Measure::defaults()
                    .iter()
                    .filter(|m| m.keys().contains(&key))
                    .map(|m| m.name())
                    .collect();
                return Err(ParamError::NotApplicable {
                    name: flag,
                    measure: owners.join(" or "),
                });
            }
        }
        Ok(())
    }

    /// The measure's parameters as JSON (`{}` for the domain measure).
    pub fn params_json(&self) -> serde_json::Value {
        self.def().params_json()
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.def().validate()
    }

    /// The deterministic name of this setting in a sweep (its directory under
    /// `OUT/sweep/`).
    pub fn setting_name(&self) -> String {
        self.def().setting_name()
    }

    /// The distance paired with the measure (DESIGN section 6).
    pub fn distance(&self) -> DistanceKind {
        self.def().distance()
    }

    /// The shape of the measure's characterisations.
    pub fn shape(&self) -> Shape {
        self.def().shape()
    }

    /// Element names of the measure's vector (one window's worth for the average state);
    /// the canonical state vector's for the state count; the bits of one robot-step for
    /// the Hamming measure.
    pub fn element_names(&self, task: Task) -> &'static [&'static str] {
        self.def().element_names(task)
    }

    /// Length of one characterisation vector (`None` for the state count's maps and for
    /// the Hamming measure's bit sequences, whose length depends on the simulations).
    pub fn vector_len(&self, task: Task) -> Option<usize> {
        self.def().vector_len(task)
    }

    /// Bits per robot-step of the Hamming measure (`None` for the other measures).
    pub fn bits_per_robot_step(&self, task: Task) -> Option<usize> {
        (self.shape() == Shape::Bits).then(|| self.element_names(task).len())
    }

    /// A number every simulation's steps must be a multiple of (the average state's W).
    pub fn steps_multiple(&self) -> Option<u32> {
        self.def().steps_multiple()
    }

    /// The trace columns the measure reads besides the id columns.
    pub fn columns(&self, task: Task) -> Vec<&'static str> {
        self.def().columns(task)
    }

    /// The kind of the measure's per-simulation partials.
    pub fn partial_kind(&self) -> PartialKind {
        self.def().partial_kind()
    }
}

/// What a measure's per-simulation partials ([`sim_partials`]) depend on: measures of the
/// same kind share them (the state-count filter applies only when merging).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct PartialKind {
    /// The per-simulation pass: `state-count` (state counts), `state-levels` (state counts
    /// with each state's level vector), `average-state`, `domain`, `hamming`.
    pub pass: &'static str,
    /// What the pass depends on: K; W; a threshold's `f64::to_bits` and a stride; or 0.
    pub params: [u64; 2],
}

/// One characterisation, of any measure.
#[derive(Clone, Debug, PartialEq)]
pub enum Characterisation {
    /// A state-count map.
    StateCounts(StateCounts),
    /// An average-state or domain vector.
    Vector(Vec<f64>),
    /// A Hamming bit sequence.
    Bits(BitSeq),
}

/// One simulation's characterisation vector before merging.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimVector {
    /// The individual.
    pub individual: u32,
    /// The simulation.
    pub sim: u32,
    /// The vector.
    pub values: Vec<f64>,
}

/// The vector partials of `partials` (cloned, in order).
pub(super) fn vectors(partials: &[SimPartial]) -> Vec<SimVector> {
    partials
        .iter()
        .filter_map(|s| match s {
            SimPartial::Vector(v) => Some(v.clone()),
            _ => None,
        })
        .collect()
}

/// Element-wise mean of one individual's simulation vectors (all of one length).
pub fn merge_vectors(sims: &[SimVector]) -> Vec<f64> {
    let Some(first) = sims.first() else {
        return Vec::new();
    };
    let mut out = vec![0.0; first.values.len()];
    for s in sims {
        for (o, v) in out.iter_mut().zip(&s.values) {
            *o += v;
        }
    }
    let k = sims.len() as f64;
    out.iter_mut().for_each(|o| *o /= k);
    out
}

/// One simulation's partial characterisation, of any measure.
#[derive(Clone, Debug, PartialEq)]
pub enum SimPartial {
    /// A state-count partial.
    States(SimStateCount),
    /// A state-count partial with level vectors (the smoothed state count).
    Levels(SimStateLevels),
    /// A vector partial.
    Vector(SimVector),
    /// A Hamming bit-sequence partial.
    Bits(SimBits),
}

impl SimPartial {
    /// The individual.
    pub fn individual(&self) -> u32 {
        match self {
            SimPartial::States(s) => s.individual,
            SimPartial::Levels(s) => s.count.individual,
            SimPartial::Vector(v) => v.individual,
            SimPartial::Bits(b) => b.individual,
        }
    }

    /// The simulation.
    pub fn sim(&self) -> u32 {
        match self {
            SimPartial::States(s) => s.sim,
            SimPartial::Levels(s) => s.count.sim,
            SimPartial::Vector(v) => v.sim,
            SimPartial::Bits(b) => b.sim,
        }
    }
}

/// Per-simulation partials of `measure` for every simulation in `rows`.
pub fn sim_partials(
    rows: &TraceBatch,
    canon: &Canonical,
    measure: &Measure,
) -> Result<Vec<SimPartial>, InputError> {
    measure.def().sim_partials(rows, canon)
}

/// Merges one individual's partials (all of `measure`'s kind).
pub fn merge_partials(partials: &[SimPartial], task: Task, measure: &Measure) -> Characterisation {
    measure.def().merge_partials(partials, task)
}

/// The characterisation of one individual's simulations in `rows` by `measure`.
pub fn characterise(
    rows: &TraceBatch,
    canon: &Canonical,
    measure: &Measure,
) -> Result<Characterisation, InputError> {
    measure.def().characterise(rows, canon)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterise::{AverageStateParams, StateCountParams};

    #[test]
    fn the_table_serialises_as_before() {
        // The JSON of every measure is part of pipeline hashes and file metadata.
        assert_eq!(
            serde_json::to_string(&Measure::defaults()).unwrap(),
            r#"[{"measure":"state-count","params":{"k":3,"filter":0.01,"filter-stage":"merged"}},{"measure":"average-state","params":{"windows":10}},{"measure":"domain"},{"measure":"smoothed-state-count","params":{"k":3,"filter":0.01,"filter-stage":"merged","radius":2}},{"measure":"hamming","params":{"threshold":0.5,"stride":10}}]"#
        );
        assert_eq!(
            Measure::names(),
            [
                "state-count",
                "average-state",
                "domain",
                "smoothed-state-count",
                "hamming"
            ]
        );
        for m in Measure::defaults() {
            assert_eq!(Measure::by_name(m.name()), Some(m));
            let j = serde_json::to_value(m).unwrap();
            assert_eq!(j["measure"], m.name());
            assert_eq!(
                j.get("params").cloned().unwrap_or(serde_json::json!({})),
                m.params_json()
            );
            assert_eq!(serde_json::from_value::<Measure>(j).unwrap(), m);
            assert!(m.validate().is_ok(), "{}", m.name());
            assert_eq!(m.with_keys(&ParamKeys::default()), m);
        }
        assert_eq!(Measure::by_name("fitness"), None);
    }

    #[test]
    fn keys_are_checked_against_the_table() {
        let all = ParamKeys::default().given().map(|(k, _, _)| k);
        for m in Measure::defaults() {
            assert!(m.keys().iter().all(|k| all.contains(k)), "{}", m.name());
        }
        let k = ParamKeys {
            k: Some(4),
            ..ParamKeys::default()
        };
        let e = Measure::Domain.check_keys(&k).unwrap_err();
        assert_eq!(
            e.to_string(),
            "--k applies only to --measure state-count or smoothed-state-count"
        );
        let sc = Measure::by_name("state-count").unwrap();
        assert!(sc.check_keys(&k).is_ok());
        assert_eq!(
            sc.with_keys(&k),
            Measure::StateCount(StateCountParams {
                k: 4,
                ..StateCountParams::default()
            })
        );
        let w = ParamKeys {
            windows: Some(5),
            ..ParamKeys::default()
        };
        assert_eq!(
            sc.check_keys(&w).unwrap_err().to_string(),
            "--windows applies only to --measure average-state"
        );
        let avg = Measure::by_name("average-state").unwrap().with_keys(&w);
        assert_eq!(
            avg,
            Measure::AverageState(AverageStateParams { windows: 5 })
        );
        assert_eq!(avg.steps_multiple(), Some(5));
    }

    #[test]
    fn partial_kinds_are_shared_only_where_partials_are() {
        let kinds: Vec<PartialKind> = Measure::defaults()
            .iter()
            .map(|m| m.partial_kind())
            .collect();
        for (i, a) in kinds.iter().enumerate() {
            assert!(!kinds[..i].contains(a), "{a:?} twice");
        }
        let sc = |filter| {
            Measure::StateCount(StateCountParams {
                filter,
                ..StateCountParams::default()
            })
        };
        assert_eq!(sc(0.0).partial_kind(), sc(0.1).partial_kind());
        let k4 = Measure::StateCount(StateCountParams {
            k: 4,
            ..StateCountParams::default()
        });
        assert_ne!(k4.partial_kind(), sc(0.0).partial_kind());
    }
}
