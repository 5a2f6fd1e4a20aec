//! `swarmtrace compare A.parquet B.parquet …`: the command line of the comparison stage
//! ([`crate::compare`]).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::cli::{note, say};
use crate::compare::{CompareParams, PairComparison, run, to_csv};

/// Arguments of `swarmtrace compare`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Distance matrices written by `swarmtrace distances`, all of the same individuals
    /// (two or more); every pair is compared.
    #[arg(required = true, num_args = 2.., value_name = "DISTANCES.parquet")]
    pub files: Vec<PathBuf>,
    /// Nearest neighbours for the kNN agreement and the novelty scores (default: novelty's
    /// k).
    #[arg(long, default_value_t = crate::evolve::novelty::NoveltyParams::default().k,
          value_parser = clap::value_parser!(u32).range(1..))]
    pub k: u32,
    /// Permutations of the Mantel test (0 skips it; at most 100 000, which is already
    /// minutes on a paper-sized matrix).
    #[arg(long, default_value_t = 999,
          value_parser = clap::value_parser!(u32).range(0..=100_000))]
    pub permutations: u32,
    /// Seed of the Mantel permutations.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the comparisons as JSON on standard output (an array, one object per pair).
    #[arg(long)]
    pub json: bool,
    /// Also write the comparisons as CSV to this file (atomically).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

/// A figure of the table: three decimals, `n/a` when undefined.
fn fig(x: Option<f64>) -> String {
    x.map_or_else(|| "n/a".to_string(), |v| format!("{v:.3}"))
}

/// The table printed on standard output: a header and one line per pair.
fn table(pairs: &[PairComparison], k: u32) -> Vec<String> {
    let wa = pairs.iter().map(|p| p.a.len()).max().unwrap_or(0).max(1);
    let wb = pairs.iter().map(|p| p.b.len()).max().unwrap_or(0).max(1);
    let knn = format!("kNN k={k}");
    let mut out = vec![format!(
        "{:<wa$}  {:<wb$}  {:>8}  {:>8}  {:>9}  {:>9}",
        "A", "B", "Spearman", "Mantel p", knn, "novelty ρ"
    )];
    for p in pairs {
        out.push(format!(
            "{:<wa$}  {:<wb$}  {:>8}  {:>8}  {:>9}  {:>9}",
            p.a,
            p.b,
            fig(p.spearman),
            fig(p.mantel_p),
            fig(Some(p.knn_agreement)),
            fig(p.novelty_spearman)
        ));
    }
    out
}

/// `swarmtrace compare`: compare, print the table (or JSON), write the CSV.
pub fn cli(a: CompareArgs) -> Result<()> {
    let t = std::time::Instant::now();
    if let Some(out) = &a.csv {
        let inputs: Vec<&Path> = a.files.iter().map(PathBuf::as_path).collect();
        crate::store::check_output_file(out, &inputs)?;
    }
    let params = CompareParams {
        k: a.k,
        permutations: a.permutations,
        seed: a.seed,
    };
    let paths: Vec<&Path> = a.files.iter().map(PathBuf::as_path).collect();
    let pairs = run(&paths, &params)?;
    if let Some(out) = &a.csv {
        crate::store::write_atomic(out, to_csv(&pairs).as_bytes())
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if a.json {
        crate::outln!("{}", serde_json::to_string_pretty(&pairs)?);
    } else {
        for line in table(&pairs, a.k) {
            say!("{line}");
        }
    }
    let p0 = &pairs[0];
    note!(
        "compared {} matrices of {} × {} ({} pair{}; k = {}, {} Mantel permutations, seed {}) in {:.3} s{}",
        a.files.len(),
        p0.rows,
        p0.cols,
        pairs.len(),
        if pairs.len() == 1 { "" } else { "s" },
        a.k,
        a.permutations,
        a.seed,
        t.elapsed().as_secs_f64(),
        a.csv
            .as_ref()
            .map_or(String::new(), |p| format!("; wrote {}", p.display()))
    );
    Ok(())
}
