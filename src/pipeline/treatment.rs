//! A treatment resolved from its keys: a safe name, a known measure given only the keys it
//! takes, its parameters checked (the combination is [`super::combine`]'s, an external
//! measure [`super::external`]'s); each error names the file and the key.

use std::path::Path;

use super::{
    PipelineError, TaskPlan, TreatmentSpec, check_name, combine, external, invalid,
    treatment_measures,
};
use crate::characterise::{Measure, ParamError};
use crate::evolve::spec::Treatment;

/// The error of treatment `name` naming a measure that is not one of
/// [`treatment_measures`].
fn unknown_measure(name: &str, t: &TreatmentSpec, path: &Path) -> PipelineError {
    invalid(
        path,
        &format!("treatments.{name}.measure"),
        format!(
            "`{}`: expected {}",
            t.measure,
            treatment_measures()
                .iter()
                .map(|(m, _)| *m)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    )
}

/// Treatment `name` resolved: a safe name, a known measure given only the keys it takes,
/// and valid parameters (checked against the steps of every task in `tasks`).
pub(super) fn treatment(
    name: &str,
    t: &TreatmentSpec,
    tasks: &[TaskPlan],
    path: &Path,
) -> Result<Treatment, PipelineError> {
    let bad = |key: &str, what: String| invalid(path, key, what);
    let key = |k: &str| format!("treatments.{name}.{k}");
    if let Err(what) = check_name(name) {
        return Err(bad(
            &format!("treatments.{}", name.escape_debug()),
            format!("treatment name: {what}"),
        ));
    }
    let names = treatment_measures();
    let Some(&(_, applies)) = names.iter().find(|(m, _)| *m == t.measure) else {
        return Err(unknown_measure(name, t, path));
    };
    if let Some((f, _)) = t
        .given_keys()
        .into_iter()
        .chain(t.external_keys())
        .find(|(f, given)| *given && !applies.contains(f))
    {
        return Err(bad(
            &key(f),
            format!("does not apply to measure `{}`", t.measure),
        ));
    }
    if t.measure == crate::characterise::ExternalMeasure::NAME {
        return external::treatment(name, t, path);
    }
    let measure = treatment_measure(name, t, tasks, path)?;
    let combine = combine::treatment_combine(name, t, measure.is_some(), path)?;
    Ok(Treatment {
        name: name.to_string(),
        measure,
        combine,
        external: None,
    })
}

/// The measure of treatment `name` from its keys and the measure's defaults (`None` for
/// `fitness`), its parameters checked: a measure whose windows must divide the steps
/// divides those of every task in `tasks`, and each parameter error is keyed by its
/// parameter.
fn treatment_measure(
    name: &str,
    t: &TreatmentSpec,
    tasks: &[TaskPlan],
    path: &Path,
) -> Result<Option<Measure>, PipelineError> {
    let bad = |key: &str, what: String| invalid(path, key, what);
    let key = |k: &str| format!("treatments.{name}.{k}");
    // `fitness` names no measure.
    let measure = Measure::by_name(&t.measure).map(|m| m.with_keys(&t.keys()));
    if let Some(m) = &measure {
        if let Some(w) = m.steps_multiple()
            && let Some(plan) = tasks.iter().find(|p| w == 0 || !p.steps.is_multiple_of(w))
        {
            return Err(bad(
                &key("windows"),
                format!(
                    "W = {w} must be ≥ 1 and divide the steps of task {} ({})",
                    plan.task, plan.steps
                ),
            ));
        }
        m.validate().map_err(|e| {
            let k = match &e {
                ParamError::Range { name, .. } | ParamError::NotApplicable { name, .. } => *name,
            };
            bad(&key(k), e.to_string())
        })?;
    }
    Ok(measure)
}
