//! Sweeps of an external treatment's command-line arguments: `GRID cells=5,10,20` (or
//! `GRID = { cells = [5, 10, 20] }` in `[sweep]`), GRID an external treatment of the
//! pipeline, makes one setting per value, each the treatment's measure with the value after
//! `--cells` in its command replaced (`--cells=V`, one argument, is replaced as a whole).
//! A key the command does not have, has twice, or has as its last argument (no value to
//! replace) is an error naming the key and the treatment. The treatment's `files` (their
//! digests, taken when the pipeline was read), `output`, `distance` and `timeout_s` are
//! every setting's. Settings are named by [`ExternalMeasure::setting_name`].

use super::{SweepError, SweptMeasure, Treatments};
use crate::characterise::{ExternalMeasure, Measure};

/// Where a swept key's value is in the command: the argument at `index`, written as
/// `prefix` followed by the value (`prefix` empty for `--key VALUE`, `--key=` for
/// `--key=VALUE`).
#[derive(Clone, Debug, PartialEq)]
struct Slot {
    index: usize,
    prefix: String,
}

/// One external treatment's lists of argument values, checked: the treatment's measure and,
/// per swept key (in the order given), where its value is in the command and the values.
#[derive(Clone, Debug, PartialEq)]
pub struct ExternalSweep {
    /// The treatment's name.
    treatment: String,
    /// Its measure, as the pipeline gives it.
    measure: ExternalMeasure,
    /// `(key, where its value is, values)`.
    lists: Vec<(String, Slot, Vec<String>)>,
}

/// The slot of key `key` in `command` (the program, then its arguments): the one argument
/// `--key` (its value the next argument) or `--key=…`.
fn slot(command: &[String], key: &str) -> Result<Slot, String> {
    let flag = format!("--{key}");
    let inline = format!("{flag}=");
    let found: Vec<Slot> = command
        .iter()
        .enumerate()
        .skip(1)
        .filter_map(|(i, a)| {
            if *a == flag {
                Some(Slot {
                    index: i + 1,
                    prefix: String::new(),
                })
            } else if a.starts_with(&inline) {
                Some(Slot {
                    index: i,
                    prefix: inline.clone(),
                })
            } else {
                None
            }
        })
        .collect();
    match found.as_slice() {
        [] => Err(format!(
            "the command has no `{flag}` argument (a swept key replaces the value after \
             `--KEY`, or of `--KEY=VALUE`, in the treatment's command)"
        )),
        [s] if s.index >= command.len() => Err(format!(
            "`{flag}` is the command's last argument: there is no value after it to replace"
        )),
        [s] => Ok(s.clone()),
        more => Err(format!(
            "`{flag}` appears {} times in the command; a swept key replaces one value",
            more.len()
        )),
    }
}

impl ExternalSweep {
    /// The settings, the last key varying fastest.
    pub fn settings(&self) -> Vec<SweptMeasure> {
        let mut commands = vec![self.measure.command.clone()];
        for (_, slot, values) in &self.lists {
            commands = commands
                .iter()
                .flat_map(|c| {
                    values.iter().map(move |v| {
                        let mut c = c.clone();
                        c[slot.index] = format!("{}{v}", slot.prefix);
                        c
                    })
                })
                .collect();
        }
        commands
            .into_iter()
            .map(|command| SweptMeasure::External {
                treatment: self.treatment.clone(),
                measure: ExternalMeasure {
                    command,
                    ..self.measure.clone()
                },
            })
            .collect()
    }

    /// Builds and checks the sweep of treatment `name` of `treatments` from text lists
    /// (`key`, its values' text): the treatment is external; every key is one of its
    /// command's options, given once, with a non-empty list of non-empty values, no
    /// repeats; the settings' names differ.
    pub(super) fn build(
        name: &str,
        lists: &[(String, Vec<String>)],
        treatments: &Treatments<'_>,
        err: &dyn Fn(&str, String) -> SweepError,
    ) -> Result<ExternalSweep, SweepError> {
        let measure = external_of(name, treatments).map_err(|what| err(name, what))?;
        let command = measure.command.join(" ");
        let mut checked: Vec<(String, Slot, Vec<String>)> = Vec::new();
        for (key, texts) in lists {
            let e = |what: String| err(key, what);
            if key.is_empty() || key.starts_with('-') {
                return Err(e(format!(
                    "a key is an option of the command without its dashes (`cells` for \
                     `--cells`) in treatment {name}"
                )));
            }
            if checked.iter().any(|(k, _, _)| k == key) {
                return Err(e("given twice".into()));
            }
            let slot = slot(&measure.command, key)
                .map_err(|w| e(format!("treatment {name} (`{command}`): {w}")))?;
            if texts.is_empty() {
                return Err(e("the list of values is empty".into()));
            }
            for (i, t) in texts.iter().enumerate() {
                if t.is_empty() || t.contains('\0') {
                    return Err(e(
                        "empty value or a NUL byte (expected a comma-separated, non-empty list)"
                            .into(),
                    ));
                }
                if texts[..i].contains(t) {
                    return Err(e(format!("value {t} is listed twice")));
                }
            }
            checked.push((key.clone(), slot, texts.clone()));
        }
        let sweep = ExternalSweep {
            treatment: name.to_string(),
            measure: measure.clone(),
            lists: checked,
        };
        let names: Vec<String> = sweep.settings().iter().map(|s| s.setting_name()).collect();
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(err(
                    name,
                    format!(
                        "two of its settings have one directory name, {n} (values that differ \
                         only in characters a name cannot hold)"
                    ),
                ));
            }
        }
        Ok(sweep)
    }
}

/// The external measure of treatment `name`, or what is wrong: no such treatment, or one
/// with a built-in measure or none.
fn external_of<'a>(name: &str, treatments: &Treatments<'a>) -> Result<&'a ExternalMeasure, String> {
    let of = treatments
        .file
        .map(|f| format!(" of pipeline file {}", f.display()))
        .unwrap_or_default();
    let Some(t) = treatments.list.iter().find(|t| t.name == name) else {
        let externals: Vec<&str> = treatments
            .list
            .iter()
            .filter(|t| t.external.is_some())
            .map(|t| t.name.as_str())
            .collect();
        let them = match (treatments.file, externals.is_empty()) {
            (None, _) => " (no pipeline file gives external treatments here: give --pipeline FILE)"
                .to_string(),
            (Some(_), true) => format!("; there are no external treatments{of}"),
            (Some(_), false) => format!(" or an external treatment{of} ({})", externals.join(", ")),
        };
        return Err(format!(
            "unknown measure or treatment; expected a measure ({}){them}",
            Measure::names().join(", ")
        ));
    };
    match (&t.measure, &t.external) {
        (_, Some(x)) => Ok(x),
        (Some(m), None) => Err(format!(
            "treatment {name}{of} has the built-in measure {m}, not an external one: sweep the \
             measure itself (`{m} key=v1,v2,…`)",
            m = m.name()
        )),
        (None, None) => Err(format!(
            "treatment {name}{of} is fitness-only: nothing to sweep"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{SweepTable, parse_spec_in, settings};
    use super::*;
    use crate::characterise::testing::grid_measure;
    use crate::evolve::spec::Treatment;

    /// The treatments of a pipeline: GRID and PyAS (external), SC (built-in), Fit, and an
    /// external one named like a measure.
    fn treatments() -> Vec<Treatment> {
        let ext = |name: &str, args: &[&str]| Treatment {
            name: name.into(),
            measure: None,
            combine: Default::default(),
            external: Some(grid_measure(args)),
        };
        let builtin = |name: &str, measure: Option<Measure>| Treatment {
            name: name.into(),
            measure,
            combine: Default::default(),
            external: None,
        };
        vec![
            ext("GRID", &["--cells", "10", "--seed=3", "--last"]),
            ext("PyAS", &["--windows", "10"]),
            ext("domain", &[]),
            ext("TWICE", &["--cells", "1", "--cells", "2"]),
            builtin("SC", Some(Measure::Domain)),
            builtin("Fit", None),
        ]
    }

    fn of(list: &[Treatment]) -> Treatments<'_> {
        Treatments {
            file: Some(std::path::Path::new("p.toml")),
            list,
        }
    }

    fn commands(s: &[SweptMeasure]) -> Vec<Vec<String>> {
        s.iter()
            .map(|m| match m {
                SweptMeasure::External { measure, .. } => measure.command.clone(),
                SweptMeasure::Builtin(_) => panic!("an external setting"),
            })
            .collect()
    }

    #[test]
    fn a_key_replaces_the_value_after_its_option() {
        let t = treatments();
        let s = parse_spec_in("GRID cells=5,20 seed=1,2", &of(&t)).unwrap();
        let c = commands(&s_settings(&s));
        assert_eq!(c.len(), 4);
        assert_eq!(
            c[1],
            ["python3", "g.py", "--cells", "5", "--seed=2", "--last"]
        );
        assert_eq!(c[2][3], "20");
        let named = settings(&[s]).unwrap();
        let names: Vec<&str> = named.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "external-GRID-cells-20-seed_1-last",
                "external-GRID-cells-20-seed_2-last",
                "external-GRID-cells-5-seed_1-last",
                "external-GRID-cells-5-seed_2-last"
            ]
        );
        assert_eq!(named[0].1.treatment(), Some("GRID"));
        // No lists: the treatment's command as it is.
        let one = parse_spec_in("PyAS", &of(&t)).unwrap();
        assert_eq!(
            commands(&s_settings(&one)),
            [t[1].external.clone().unwrap().command]
        );
        let table: SweepTable =
            toml::from_str("GRID = { cells = [5, 20], seed = [1, 2] }\nPyAS = {}").unwrap();
        let both = [
            parse_spec_in("GRID cells=5,20 seed=1,2", &of(&t)).unwrap(),
            one,
        ];
        assert_eq!(
            settings(&table.sweeps(&of(&t)).unwrap()).unwrap(),
            settings(&both).unwrap()
        );
    }

    fn s_settings(s: &super::super::Sweep) -> Vec<SweptMeasure> {
        s.settings()
    }

    #[test]
    fn bad_external_sweeps_name_the_key_and_the_treatment() {
        let t = treatments();
        for (spec, key, needle) in [
            (
                "NOPE cells=5",
                "NOPE",
                "external treatment of pipeline file p.toml (GRID, PyAS, domain, TWICE)",
            ),
            (
                "SC k=2",
                "SC",
                "treatment SC of pipeline file p.toml has the built-in measure domain",
            ),
            ("Fit", "Fit", "fitness-only"),
            (
                "GRID size=3",
                "size",
                "treatment GRID (`python3 g.py --cells 10 --seed=3 --last`): the command has no `--size`",
            ),
            (
                "GRID last=1",
                "last",
                "`--last` is the command's last argument",
            ),
            ("TWICE cells=3", "cells", "appears 2 times"),
            ("GRID cells=5,5", "cells", "value 5 is listed twice"),
            ("GRID cells=5,,6", "cells", "empty value"),
            ("GRID cells=", "cells", "empty value"),
            ("GRID --cells=5", "--cells", "without its dashes"),
            ("GRID cells=5 cells=6", "cells", "given twice"),
            ("domain", "domain", "ambiguous"),
        ] {
            let e = parse_spec_in(spec, &of(&t)).unwrap_err();
            assert_eq!(e.key, key, "{spec}: {e}");
            assert!(e.to_string().contains(needle), "{spec}: {e}");
            assert!(
                e.to_string().starts_with(&format!("--sweep '{spec}'")),
                "{e}"
            );
        }
        let e = parse_spec_in("GRID cells=5", &Treatments::NONE).unwrap_err();
        assert!(e.to_string().contains("give --pipeline FILE"), "{e}");
        for (table, key) in [
            ("GRID = { size = [3] }", "sweep.GRID.size"),
            ("SC = {}", "sweep.SC"),
            ("NOPE = {}", "sweep.NOPE"),
            ("GRID = { cells = 5 }", "sweep.GRID.cells"),
            ("GRID = { cells = [] }", "sweep.GRID.cells"),
        ] {
            let tt: SweepTable = toml::from_str(table).unwrap();
            assert_eq!(tt.sweeps(&of(&t)).unwrap_err().key, key, "{table}");
        }
    }

    #[test]
    fn settings_of_one_name_are_refused() {
        let t = treatments();
        // `a/b` and `a_b` are both made `a_b` in the directory name.
        let e = parse_spec_in("GRID cells=a/b,a_b", &of(&t)).unwrap_err();
        assert!(e.to_string().contains("one directory name"), "{e}");
    }
}
