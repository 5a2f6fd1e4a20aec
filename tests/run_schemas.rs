//! The run-directory artefact schemas of `schemas/run-*.json` against the code.

use arrow_schema::Schema;

fn check(file: &str, schema: Schema) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("schemas")
        .join(file);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let cols = v["columns"].as_array().unwrap();
    assert_eq!(cols.len(), schema.fields().len(), "{file}: column count");
    for (c, f) in cols.iter().zip(schema.fields()) {
        assert_eq!(c["name"], f.name().as_str(), "{file}");
        let t = match f.data_type() {
            arrow_schema::DataType::List(item) => format!("List({})", item.data_type()),
            other => other.to_string(),
        };
        assert_eq!(c["type"], t.as_str(), "{file}: {}", f.name());
        assert_eq!(c["nullable"], f.is_nullable(), "{file}: {}", f.name());
    }
}

/// The columns a combination adds to `population.parquet` (`combine_columns` of
/// `schemas/run-population.json`) are those `population_schema_for` appends, and only the
/// NSGA-II schema's `species` is nullable.
#[test]
fn the_combination_columns_match_the_code() {
    use swarmtrace::evolve::combine::*;
    use swarmtrace::evolve::{population_schema, population_schema_for};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("schemas/run-population.json");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let documented: Vec<&serde_json::Value> =
        v["combine_columns"].as_array().unwrap().iter().collect();
    let c = Criterion {
        percentile: 0.5,
        smoothing: 0.5,
    };
    let genotypic = Nsga2Params {
        diversity: Some(Diversity::Genotypic),
    };
    let base = population_schema().fields().len();
    let mut seen = std::collections::BTreeSet::new();
    for combine in [
        Combine::Blend,
        Combine::Random,
        Combine::Pmcns(c),
        Combine::ProgressiveBlend(c),
        Combine::Nsga2(Nsga2Params::default()),
        Combine::Nsga2(genotypic),
    ] {
        let s = population_schema_for(&combine);
        let species = s.field_with_name("species").unwrap();
        assert_eq!(
            species.is_nullable(),
            matches!(combine, Combine::Nsga2(_)),
            "{combine:?}"
        );
        for f in &s.fields()[base..] {
            let d = documented
                .iter()
                .find(|d| d["name"] == f.name().as_str())
                .unwrap_or_else(|| panic!("{} is not in combine_columns", f.name()));
            assert_eq!(
                d["type"],
                f.data_type().to_string().as_str(),
                "{}",
                f.name()
            );
            assert_eq!(d["nullable"], f.is_nullable(), "{}", f.name());
            assert!(
                d["combine"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|m| m.as_str().unwrap().starts_with(combine.name())),
                "{} for {}",
                f.name(),
                combine.name()
            );
            seen.insert(f.name().clone());
        }
    }
    assert_eq!(
        seen.len(),
        documented.len(),
        "every documented column is made"
    );
}

#[test]
fn run_artefact_schemas_match_the_code() {
    use swarmtrace::evolve::*;
    check("run-population.json", population_schema());
    check("run-genomes.json", genomes_schema());
    check("run-archive.json", archive_schema());
    check("run-post-evaluation.json", post_schema());
    check(
        "run-summary.json",
        swarmtrace::report::summary::summary_schema(),
    );
}
