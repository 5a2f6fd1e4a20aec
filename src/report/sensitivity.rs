//! The sensitivity section of a sweep (issue 17, item 3): `swarmtrace report SWEEP` on a
//! directory written by `recharacterise --sweep` (one holding `sweep.json`).
//!
//! Per kept generation, the **agreement** of every pair of settings is the Spearman
//! correlation of their distance matrices' cells, every cell but the individuals' own
//! ([`crate::compare`], the `spearman` figure of `swarmtrace compare`; no Mantel
//! permutations). The diagonal is 1 (empty when a matrix is constant, as is any undefined
//! correlation). Per setting and generation, the **states** figure is, for a state-count
//! setting, the mean over individuals of their number of distinct states, and for a vector
//! setting (average state, domain), the **vector spread**: the mean over the vector's
//! dimensions of the population standard deviation (divided by the number of individuals)
//! of that dimension across the individuals; for a Hamming setting, the **fraction of 1
//! bits** of the population's sequences (`mean-fraction-of-ones`: the sequences of one
//! file have one length, so it is also the mean over individuals of their fraction). An
//! external measure's setting (`external-…`, `recharacterise --sweep` over an external
//! treatment) has the figure of its output: `vector` the spread, `state-count` the
//! states, `bits` the ones; the heatmaps hold it beside the built-in settings.
//!
//! Writes `sensitivity.csv`, one heatmap `sensitivity-gen-NNNN.svg` per kept generation,
//! `states-by-generation.csv`, the line charts `states-by-generation.svg` (state-count
//! settings), `spread-by-generation.svg` (vector settings) and `ones-by-generation.svg`
//! (Hamming settings; each only when there are such settings) and `sensitivity.md`, which embeds them. Everything is computed before
//! anything is written; each file is written atomically; numbers are Rust's shortest
//! round-trip form, so the same sweep gives the same bytes.

use std::path::{Component, Path, PathBuf};

use rayon::prelude::*;

use super::ReportError;
use super::svg;
use crate::characterise::io::{Characterisations, read_characterisations};
use crate::compare::{off_self, spearman};
use crate::distance::batch::read_distances;
use crate::store::layout::SweepIndex;

/// The file by which a directory is known as a sweep's.
pub const SWEEP_INDEX: &str = "sweep.json";

/// The file every sensitivity report writes.
const MARK: &str = "sensitivity.csv";

/// Whether `dir` is a sweep directory (holds `sweep.json`).
pub fn is_sweep(dir: &Path) -> bool {
    dir.join(SWEEP_INDEX).is_file()
}

/// What [`write_sensitivity_report`] wrote.
#[derive(Clone, Debug)]
pub struct SensitivitySummary {
    /// Every file written, in writing order.
    pub files: Vec<PathBuf>,
    /// Settings of the sweep.
    pub settings: usize,
    /// Kept generations.
    pub generations: usize,
}

/// One output file.
struct OutFile {
    name: String,
    text: String,
}

fn read_err(path: &Path, what: impl Into<String>) -> ReportError {
    ReportError::Read {
        path: path.to_path_buf(),
        what: what.into(),
    }
}

/// A path of `sweep.json`, relative to the sweep directory, without `..` or a root.
fn relative(index: &Path, rel: &str) -> Result<PathBuf, ReportError> {
    let p = Path::new(rel);
    if rel.is_empty() || !p.components().all(|c| matches!(c, Component::Normal(_))) {
        return Err(read_err(
            index,
            format!("`{rel}` is not a path inside the sweep directory"),
        ));
    }
    Ok(p.to_path_buf())
}

/// The generation number of `gen-NNNN`.
fn generation_number(index: &Path, name: &str) -> Result<u32, ReportError> {
    name.strip_prefix("gen-")
        .and_then(|n| n.parse().ok())
        .ok_or_else(|| read_err(index, format!("`{name}` is not a generation (gen-NNNN)")))
}

/// A value, or the empty field.
fn opt(v: Option<f64>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

/// The states figure of one characterisation file (see the module's documentation).
fn states_figure(chars: &Characterisations) -> (&'static str, f64) {
    match chars {
        Characterisations::StateCounts(v) => {
            let n = v.len().max(1) as f64;
            let sum: usize = v.iter().map(|s| s.states.len()).sum();
            ("mean-distinct-states", sum as f64 / n)
        }
        Characterisations::Vectors(v) => {
            let n = v.len().max(1) as f64;
            let dims = v.first().map_or(0, |x| x.len());
            let mut total = 0.0;
            for d in 0..dims {
                let mean = v.iter().map(|x| x[d]).sum::<f64>() / n;
                let var = v.iter().map(|x| (x[d] - mean) * (x[d] - mean)).sum::<f64>() / n;
                total += var.sqrt();
            }
            ("vector-spread", total / dims.max(1) as f64)
        }
        Characterisations::Bits(v) => {
            let (ones, bits) = v
                .iter()
                .fold((0u64, 0u64), |(o, b), s| (o + s.count_ones(), b + s.len));
            (
                "mean-fraction-of-ones",
                if bits == 0 {
                    0.0
                } else {
                    ones as f64 / bits as f64
                },
            )
        }
    }
}

/// Whether `d` holds a sensitivity report: its [`MARK`], and nothing but `.csv`, `.svg`
/// and `.md` files.
fn is_sensitivity_dir(d: &Path) -> bool {
    d.join(MARK).is_file()
        && crate::store::output::entries(d).is_ok_and(|names| {
            names.iter().all(|n| {
                let p = d.join(n);
                p.is_file()
                    && p.extension()
                        .is_some_and(|e| ["csv", "svg", "md"].iter().any(|k| e == *k))
            })
        })
}

/// A sweep as read from its index: the settings (sorted by name) and their kept
/// generations.
struct Sweep {
    /// The index file.
    index_path: PathBuf,
    /// The index, settings sorted by name.
    index: SweepIndex,
    /// The kept generations (`gen-NNNN`), the same for every setting.
    gens: Vec<String>,
    /// Their generation numbers.
    numbers: Vec<u32>,
    /// The settings' names.
    names: Vec<String>,
}

/// Reads and checks the index of the sweep in `dir`: at least two settings, all with the
/// same kept generations, at least one.
fn read_sweep(dir: &Path) -> Result<Sweep, ReportError> {
    let index_path = dir.join(SWEEP_INDEX);
    let bytes =
        crate::store::read_input(&index_path, crate::store::TEXT_LIMIT).map_err(|source| {
            ReportError::Io {
                path: index_path.clone(),
                source,
            }
        })?;
    let mut index: SweepIndex = serde_json::from_slice(&bytes)
        .map_err(|e| read_err(&index_path, format!("not a sweep index: {e}")))?;
    index.settings.sort_by(|a, b| a.name.cmp(&b.name));
    if index.settings.len() < 2 {
        return Err(read_err(
            &index_path,
            format!(
                "{} setting(s); a sensitivity section compares at least two",
                index.settings.len()
            ),
        ));
    }
    let gens: Vec<String> = index.settings[0]
        .generations
        .iter()
        .map(|g| g.generation.clone())
        .collect();
    for s in &index.settings {
        let own: Vec<&str> = s
            .generations
            .iter()
            .map(|g| g.generation.as_str())
            .collect();
        if own != gens.iter().map(String::as_str).collect::<Vec<_>>() {
            return Err(read_err(
                &index_path,
                format!(
                    "setting `{}` has generations {own:?}, `{}` has {gens:?}; a sweep's settings cover the same generations",
                    s.name, index.settings[0].name
                ),
            ));
        }
    }
    if gens.is_empty() {
        return Err(read_err(&index_path, "no kept generations"));
    }
    let numbers = gens
        .iter()
        .map(|g| generation_number(&index_path, g))
        .collect::<Result<Vec<_>, _>>()?;
    let names: Vec<String> = index.settings.iter().map(|s| s.name.clone()).collect();
    Ok(Sweep {
        index_path,
        index,
        gens,
        numbers,
        names,
    })
}

/// One kept generation: the agreement matrix of the settings and each setting's states
/// figure.
type GenResult = (Vec<Vec<Option<f64>>>, Vec<(&'static str, f64)>);

/// The numbers of kept generation `gi`: each setting's distance matrix (off the diagonal)
/// and states figure are read, then every pair's Spearman agreement computed.
fn generation_result(dir: &Path, sw: &Sweep, gi: usize) -> Result<GenResult, ReportError> {
    let index_path = &sw.index_path;
    let n = sw.names.len();
    let mut cells = Vec::with_capacity(n);
    let mut figures = Vec::with_capacity(n);
    let mut shape = None;
    for s in &sw.index.settings {
        let files = &s.generations[gi];
        let dpath = dir.join(relative(index_path, &files.distances)?);
        let cpath = dir.join(relative(index_path, &files.characterisations)?);
        let d = read_distances(&dpath)
            .map_err(|e| read_err(index_path, format!("{}: {e}", files.distances)))?;
        let c = read_characterisations(&cpath)
            .map_err(|e| read_err(index_path, format!("{}: {e}", files.characterisations)))?;
        let (rows, cols) = (d.meta.rows as usize, d.meta.cols as usize);
        match shape {
            None => shape = Some((rows, cols, files.distances.clone())),
            Some((r, k, ref first)) if (r, k) != (rows, cols) => {
                return Err(read_err(
                    index_path,
                    format!(
                        "{}: a {rows} × {cols} matrix, {first} is {r} × {k}; the settings of a generation are of the same individuals",
                        files.distances
                    ),
                ));
            }
            _ => {}
        }
        if rows < 2 {
            return Err(read_err(
                index_path,
                format!(
                    "{}: {rows} rows; agreement needs at least 2",
                    files.distances
                ),
            ));
        }
        cells.push(off_self(&d.values, rows, cols));
        figures.push(states_figure(&c.chars));
    }
    Ok((agreement(&cells), figures))
}

/// The agreement matrix of the settings' off-diagonal cells: the Spearman correlation of
/// every pair, 1 on the diagonal (`None` where undefined).
fn agreement(cells: &[Vec<f64>]) -> Vec<Vec<Option<f64>>> {
    let n = cells.len();
    let mut m = vec![vec![None; n]; n];
    for i in 0..n {
        m[i][i] = spearman(&cells[i], &cells[i]).map(|_| 1.0);
        for j in i + 1..n {
            let r = spearman(&cells[i], &cells[j]);
            m[i][j] = r;
            m[j][i] = r;
        }
    }
    m
}

/// `sensitivity.csv`: the agreement of every pair of settings, per kept generation.
fn agreement_csv(sw: &Sweep, per_gen: &[GenResult]) -> OutFile {
    let mut agreement = String::from("generation,a,b,spearman\n");
    for (gi, (m, _)) in per_gen.iter().enumerate() {
        // The matrix is n × n, a row and a column per setting.
        for (a, row) in sw.names.iter().zip(m) {
            for (b, v) in sw.names.iter().zip(row) {
                agreement.push_str(&format!("{},{a},{b},{}\n", sw.gens[gi], opt(*v)));
            }
        }
    }
    OutFile {
        name: MARK.into(),
        text: agreement,
    }
}

/// `sensitivity-gen-NNNN.svg`: the agreement heatmap of each kept generation.
fn heatmaps(sw: &Sweep, per_gen: &[GenResult]) -> Vec<OutFile> {
    per_gen
        .iter()
        .enumerate()
        .map(|(gi, (m, _))| OutFile {
            name: format!("sensitivity-{}.svg", sw.gens[gi]),
            text: svg::standalone(&svg::heatmap(
                &format!(
                    "Spearman correlation of the distance matrices of every pair of settings, {}",
                    sw.gens[gi]
                ),
                &sw.names,
                m,
            )),
        })
        .collect()
}

/// `states-by-generation.csv`: each setting's states figure per kept generation.
fn states_csv(sw: &Sweep, per_gen: &[GenResult]) -> OutFile {
    let mut states = String::from("generation,setting,measure,figure,value\n");
    for (gi, (_, figures)) in per_gen.iter().enumerate() {
        for (s, (figure, v)) in sw.index.settings.iter().zip(figures) {
            states.push_str(&format!(
                "{},{},{},{figure},{v}\n",
                sw.gens[gi], s.name, s.measure
            ));
        }
    }
    OutFile {
        name: "states-by-generation.csv".into(),
        text: states,
    }
}

/// The line charts of the states figures by generation, one per kind of figure that some
/// setting has (file, figure, axis label): the files, and each chart's file and label.
fn line_charts(
    sw: &Sweep,
    per_gen: &[GenResult],
) -> (Vec<OutFile>, Vec<(&'static str, &'static str)>) {
    let n = sw.names.len();
    let numbers = &sw.numbers;
    let mut files = Vec::new();
    let mut charts = Vec::new();
    for (file, figure, label) in [
        (
            "states-by-generation.svg",
            "mean-distinct-states",
            "mean distinct states per individual",
        ),
        (
            "spread-by-generation.svg",
            "vector-spread",
            "vector spread (mean per-dimension SD)",
        ),
        (
            "ones-by-generation.svg",
            "mean-fraction-of-ones",
            "fraction of 1 bits (Hamming)",
        ),
    ] {
        let series: Vec<svg::Series> = (0..n)
            .filter(|&i| per_gen[0].1[i].0 == figure)
            .enumerate()
            .map(|(k, i)| svg::Series {
                name: sw.names[i].clone(),
                colour: svg::colour(k),
                dash: None,
                points: per_gen
                    .iter()
                    .zip(numbers)
                    .map(|((_, f), &g)| (g as f64, f[i].1))
                    .collect(),
                band: Vec::new(),
            })
            .collect();
        if series.is_empty() {
            continue;
        }
        let lo = *numbers.first().unwrap_or(&0) as f64;
        let hi = *numbers.last().unwrap_or(&0) as f64;
        files.push(OutFile {
            name: file.into(),
            text: svg::standalone(&svg::line_chart(&svg::LineChart {
                aria: format!("{label} by generation, per setting"),
                x_label: "generation".into(),
                y_label: label.into(),
                series,
                vlines: Vec::new(),
                x_range: (lo, hi.max(lo + 1.0)),
                y_from_zero: true,
            })),
        });
        charts.push((file, label));
    }
    (files, charts)
}

/// `sensitivity.md`: the page embedding the heatmaps and the line `charts` (file, label).
fn markdown(sw: &Sweep, charts: &[(&str, &str)]) -> OutFile {
    let n = sw.names.len();
    let mut md = String::from("# Sensitivity of the behaviour space to the sweep's settings\n\n");
    md.push_str(&format!(
        "{n} settings, {} kept generations. Agreement: the Spearman correlation of two settings' distance matrices (every cell but an individual's own), as `swarmtrace compare` reports it; numbers in [`sensitivity.csv`](sensitivity.csv).\n\n",
        sw.gens.len()
    ));
    for g in &sw.gens {
        md.push_str(&format!(
            "## {g}\n\n![Agreement of the settings, {g}](sensitivity-{g}.svg)\n\n"
        ));
    }
    md.push_str("## States by generation\n\nState count: the mean over individuals of their number of distinct states. Vector measures: the vector spread, the mean over dimensions of the population standard deviation of that dimension across the individuals. Hamming: the population's fraction of 1 bits (all individuals have sequences of one length, so this is also the mean over individuals). Numbers in [`states-by-generation.csv`](states-by-generation.csv).\n\n");
    if sw.index.settings.iter().any(|s| s.treatment.is_some()) {
        md.push_str("An external measure's setting (`external-TREATMENT-…`, a variant of that treatment's command) has the figure of its output: the spread for `vector`, the states for `state-count`, the fraction of 1 bits for `bits`.\n\n");
    }
    for (file, label) in charts {
        md.push_str(&format!("![{label}]({file})\n\n"));
    }
    OutFile {
        name: "sensitivity.md".into(),
        text: md,
    }
}

/// Reads the sweep in `dir` and writes its sensitivity section into `out` (created if
/// needed; by default `DIR/report`). A `sweep.json` that is malformed or names a missing
/// or foreign file is an error naming the file, and nothing is written.
pub fn write_sensitivity_report(dir: &Path, out: &Path) -> Result<SensitivitySummary, ReportError> {
    crate::store::check_output_dir(
        out,
        &[dir],
        Some(&super::default_out(dir)),
        &[],
        "a sensitivity report directory (sensitivity.csv and other .csv, .svg, .md files)",
        is_sensitivity_dir,
    )?;
    let sw = read_sweep(dir)?;
    // Per generation: the agreement matrix and each setting's states figure.
    let per_gen = (0..sw.gens.len())
        .into_par_iter()
        .map(|gi| generation_result(dir, &sw, gi))
        .collect::<Result<Vec<_>, _>>()?;

    let mut files = vec![agreement_csv(&sw, &per_gen)];
    files.extend(heatmaps(&sw, &per_gen));
    files.push(states_csv(&sw, &per_gen));
    let (charts_files, charts) = line_charts(&sw, &per_gen);
    files.extend(charts_files);
    files.push(markdown(&sw, &charts));

    std::fs::create_dir_all(out).map_err(|source| ReportError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    for f in &files {
        let path = out.join(&f.name);
        super::write_file(&path, &f.text)?;
        written.push(path);
    }
    Ok(SensitivitySummary {
        files: written,
        settings: sw.names.len(),
        generations: sw.gens.len(),
    })
}
