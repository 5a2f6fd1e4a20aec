//! A treatment's `combine` key and its options (`percentile`, `smoothing`, `diversity`),
//! resolved into a [`Combine`]; each error names the treatment's key.

use std::path::Path;

use super::{PipelineError, TreatmentSpec, invalid};
use crate::evolve::combine::{Combine, Criterion, Diversity, Nsga2Params};

/// The methods `combine` may name.
pub const METHODS: [&str; 5] = ["blend", "pmcns", "progressive-blend", "nsga2", "random"];

/// Treatment `name`'s combination: a known method given only the options it takes, with
/// its required options, in range, and applicable with the treatment's measure (`novelty`:
/// it has one) or without (fitness-only).
pub(super) fn treatment_combine(
    name: &str,
    t: &TreatmentSpec,
    novelty: bool,
    path: &Path,
) -> Result<Combine, PipelineError> {
    let key = |k: &str| format!("treatments.{name}.{k}");
    let bad = |k: &str, what: String| invalid(path, &key(k), what);
    let method = t.combine.as_deref().unwrap_or("blend");
    if !METHODS.contains(&method) {
        return Err(bad(
            "combine",
            format!("`{method}`: expected {}", METHODS.join(", ")),
        ));
    }
    let takes: &[&str] = match method {
        "pmcns" | "progressive-blend" => &["percentile", "smoothing"],
        "nsga2" => &["diversity"],
        _ => &[],
    };
    let given = [
        ("percentile", t.percentile.is_some()),
        ("smoothing", t.smoothing.is_some()),
        ("diversity", t.diversity.is_some()),
    ];
    if let Some((k, _)) = given.iter().find(|(k, g)| *g && !takes.contains(k)) {
        return Err(bad(k, format!("does not apply to combine = \"{method}\"")));
    }
    let required = |k: &str, v: Option<f64>| {
        v.ok_or_else(|| bad(k, format!("combine = \"{method}\" needs `{k}` (in [0, 1])")))
    };
    let combine = match method {
        "pmcns" | "progressive-blend" => {
            let c = Criterion {
                percentile: required("percentile", t.percentile)?,
                smoothing: required("smoothing", t.smoothing)?,
            };
            if method == "pmcns" {
                Combine::Pmcns(c)
            } else {
                Combine::ProgressiveBlend(c)
            }
        }
        "nsga2" => Combine::Nsga2(Nsga2Params {
            diversity: match t.diversity.as_deref() {
                None => None,
                Some("genotypic") => Some(Diversity::Genotypic),
                Some(d) => return Err(bad("diversity", format!("`{d}`: expected genotypic"))),
            },
        }),
        "random" => Combine::Random,
        _ => Combine::Blend,
    };
    combine
        .validate(novelty)
        .map_err(|(k, what)| bad(k, what))?;
    Ok(combine)
}

#[cfg(test)]
mod tests {
    use crate::pipeline::Pipeline;

    const BASE: &str = r#"
name = "t"
seed = 1
runs = 1
[tasks.aggregation]
generations = 3
[evaluation]
sims = 2
steps = 100
[neat]
population = 10
"#;

    fn parse(treatment: &str) -> Result<Pipeline, String> {
        Pipeline::parse(
            &format!("{BASE}[treatments.T]\n{treatment}"),
            std::path::Path::new("p.toml"),
        )
        .map_err(|e| e.to_string())
    }

    #[test]
    fn every_method_is_read() {
        use crate::evolve::combine::*;
        let sc = "measure = \"state-count\"\n";
        let c = |t: &str| parse(&format!("{sc}{t}")).unwrap().treatments[0].combine;
        assert_eq!(c(""), Combine::Blend);
        assert_eq!(c("combine = \"blend\""), Combine::Blend);
        assert_eq!(
            c("combine = \"pmcns\"\npercentile = 0.75\nsmoothing = 0.2"),
            Combine::Pmcns(Criterion {
                percentile: 0.75,
                smoothing: 0.2
            })
        );
        assert!(matches!(
            c("combine = \"progressive-blend\"\npercentile = 0.5\nsmoothing = 1"),
            Combine::ProgressiveBlend(_)
        ));
        assert_eq!(
            c("combine = \"nsga2\"\ndiversity = \"genotypic\""),
            Combine::Nsga2(Nsga2Params {
                diversity: Some(Diversity::Genotypic)
            })
        );
        assert_eq!(c("combine = \"random\""), Combine::Random);
        // Without a measure: random, and NSGA-II over fitness and genotypic diversity.
        let fit = |t: &str| parse(&format!("measure = \"fitness\"\n{t}"));
        assert!(fit("combine = \"random\"").is_ok());
        assert!(fit("combine = \"nsga2\"\ndiversity = \"genotypic\"").is_ok());
    }

    #[test]
    fn a_default_combination_keeps_the_pipeline_hash() {
        let a = parse("measure = \"state-count\"\n").unwrap();
        let b = parse("measure = \"state-count\"\ncombine = \"blend\"\n").unwrap();
        assert_eq!(a.hash(), b.hash());
        assert!(!serde_json::to_string(&a).unwrap().contains("combine"));
        let c = parse("measure = \"state-count\"\ncombine = \"random\"\n").unwrap();
        assert_ne!(a.hash(), c.hash());
    }

    #[test]
    fn bad_combinations_are_refused_naming_the_key() {
        let sc = "measure = \"state-count\"\n";
        let cases = [
            (
                format!("{sc}combine = \"lexicase\""),
                "treatments.T.combine",
                "expected blend",
            ),
            (
                format!("{sc}combine = \"pmcns\"\nsmoothing = 0.5"),
                "treatments.T.percentile",
                "needs",
            ),
            (
                format!("{sc}combine = \"pmcns\"\npercentile = 0.5"),
                "treatments.T.smoothing",
                "needs",
            ),
            (
                format!("{sc}combine = \"pmcns\"\npercentile = 1.5\nsmoothing = 0.5"),
                "treatments.T.percentile",
                "outside [0, 1]",
            ),
            (
                format!("{sc}combine = \"progressive-blend\"\npercentile = 0.5\nsmoothing = -1"),
                "treatments.T.smoothing",
                "outside [0, 1]",
            ),
            (
                format!("{sc}diversity = \"genotypic\""),
                "treatments.T.diversity",
                "does not apply to combine = \"blend\"",
            ),
            (
                format!("{sc}percentile = 0.5"),
                "treatments.T.percentile",
                "does not apply",
            ),
            (
                format!("{sc}combine = \"nsga2\"\npercentile = 0.5"),
                "treatments.T.percentile",
                "does not apply to combine = \"nsga2\"",
            ),
            (
                format!("{sc}combine = \"nsga2\"\ndiversity = \"phenotypic\""),
                "treatments.T.diversity",
                "expected genotypic",
            ),
            (
                "measure = \"fitness\"\ncombine = \"pmcns\"\npercentile = 0.5\nsmoothing = 0.5"
                    .into(),
                "treatments.T.combine",
                "needs a measure",
            ),
            (
                "measure = \"fitness\"\ncombine = \"nsga2\"".into(),
                "treatments.T.combine",
                "second objective",
            ),
        ];
        for (text, key, what) in cases {
            let e = parse(&text).unwrap_err();
            assert!(
                e.contains("p.toml") && e.contains(key) && e.contains(what),
                "{text}: {e}"
            );
        }
    }
}
