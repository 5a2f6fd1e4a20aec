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
