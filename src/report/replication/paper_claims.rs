//! The paper's claims (a)–(g), checked by fixed rules against the analysis of the
//! summaries: one function per claim, each giving the evidence and a verdict, and
//! [`claims`], which adds the two robustness readings (tests paired by run index, the
//! arithmetic post-evaluation mean) beside each verdict.

use std::fmt::Write;

use super::sampled::{At, min_runs};
use crate::characterise::Measure;
use crate::model::task::Task;
use crate::report::analysis::{ALPHA, Analysis, StateCountMean, TaskAnalysis, TreatmentAnalysis};
use crate::report::html::task_title;

/// The generation here (counted from 0) of the paper's generation `g` (counted from 1):
/// the claims quote the paper's numbers, their rules and evidence count as swarmtrace does.
fn here(paper: u32) -> u32 {
    paper - 1
}

/// A verdict on one of the paper's claims.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The summaries agree with the claim.
    Replicated,
    /// The summaries contradict it.
    NotReplicated,
    /// A treatment it needs has too few runs.
    NotYetTestable,
}

impl Verdict {
    /// Its words in the tables.
    pub fn words(self) -> &'static str {
        match self {
            Verdict::Replicated => "replicated",
            Verdict::NotReplicated => "not replicated",
            Verdict::NotYetTestable => "not yet testable",
        }
    }
}

/// One of the paper's claims, checked.
#[derive(Clone, Debug)]
pub struct Claim {
    /// Its label: `a` … `g`, with the task for claims checked per task.
    pub id: String,
    /// The claim, as the paper makes it.
    pub claim: String,
    /// The rule applied.
    pub rule: String,
    /// The numbers the verdict rests on.
    pub evidence: String,
    /// The verdict.
    pub verdict: Verdict,
    /// The verdict with every between-treatment test a paired Wilcoxon signed-rank test
    /// over run indices (run i of every treatment starts from the same population), where
    /// the claim rests on such tests.
    pub paired: Option<Verdict>,
    /// The verdict reading the champions' arithmetic post-evaluation mean instead of the
    /// harmonic one, where the claim reads post-evaluated fitness.
    pub arithmetic: Option<Verdict>,
}

/// Fitness-only's name, and the novelty treatments, in the paper's design.
const FIT: &str = "Fit";
const NOVELTY: [&str; 5] = ["SC", "AS-1", "AS-10", "AS-50", "DD"];
const GENERIC: [&str; 4] = ["SC", "AS-1", "AS-10", "AS-50"];

/// Bands of claim (a): "around 0.04" is at most [`NEAR_004`]; "around 0.38" lies in
/// [`NEAR_038`].
pub const NEAR_004: f64 = 0.1;
/// See [`NEAR_004`].
pub const NEAR_038: (f64, f64) = (0.3, 0.46);
/// "Almost all" runs of claim (a): at least this share.
pub const ALMOST_ALL: f64 = 0.7;
/// Claim (d) reports which treatments' medians at the last sampled generation are below
/// this share of the highest (its verdict is the paper's finding: DD above SC, no other
/// significant pair).
pub const GOOD_SHARE: f64 = 0.9;

/// "not yet testable at generation …": the runs each of `names` has, and the runs needed.
fn not_testable(at: &At, names: &[&str]) -> String {
    format!(
        "not yet testable at generation {}: {} (needs {} runs each)",
        at.g(),
        names
            .iter()
            .map(|n| format!("{n} n = {}", at.n(n)))
            .collect::<Vec<_>>()
            .join(", "),
        min_runs()
    )
}

/// The verdict of a claim that is `testable` (or not) and `holds` (or not).
fn verdict(testable: bool, holds: bool) -> Verdict {
    match (testable, holds) {
        (false, _) => Verdict::NotYetTestable,
        (true, true) => Verdict::Replicated,
        (true, false) => Verdict::NotReplicated,
    }
}

/// Whether every one of `winners` is significantly higher than `loser`, and the text of
/// the tests.
fn all_beat(at: &At, winners: &[&str], loser: &str) -> (bool, String) {
    let won: Vec<&str> = winners
        .iter()
        .copied()
        .filter(|w| at.beats(w, loser))
        .collect();
    let text = winners
        .iter()
        .map(|w| at.pair_text(w, loser))
        .collect::<Vec<_>>()
        .join("; ");
    (
        won.len() == winners.len(),
        format!(
            "{} of {} higher at p < {ALPHA}: {text}",
            won.len(),
            winners.len()
        ),
    )
}

/// Checks the paper's claims (a)–(g) against the analysis (see the module documentation
/// and `docs/replication.md` for each rule), with the two robustness readings beside each
/// verdict: every test paired by run index, and `arithmetic` (the same experiment analysed
/// with [`PostStatistic::Arithmetic`](crate::report::analysis::PostStatistic::Arithmetic)).
/// A claim whose task is not in the analysis is left
/// out.
pub fn claims(a: &Analysis, arithmetic: &Analysis) -> Vec<Claim> {
    let mut out = claims_with(a, false);
    let paired = claims_with(a, true);
    let arith = claims_with(arithmetic, false);
    for c in &mut out {
        // (a) reads bands of fitness-only alone and (g) state counts: no between-treatment
        // test; (g) reads no post-evaluated fitness either.
        let tested = !(c.id == "a" || c.id.starts_with("g"));
        let find = |v: &[Claim]| v.iter().find(|x| x.id == c.id).map(|x| x.verdict);
        c.paired = if tested { find(&paired) } else { None };
        c.arithmetic = if c.id.starts_with("g") {
            None
        } else {
            find(&arith)
        };
    }
    out
}

/// The claims under one reading: tests paired by run index or not.
fn claims_with(a: &Analysis, paired: bool) -> Vec<Claim> {
    let task = |t: Task| a.tasks.iter().find(|x| x.task == t);
    let rs = task(Task::ResourceSharing);
    let ag = task(Task::Aggregation);
    let mut out = Vec::new();
    if let Some(rs) = rs {
        out.extend(claim_a(rs, paired));
        out.extend(claim_b(rs, paired));
    }
    out.extend(ag.and_then(|t| claim_c_aggregation(t, paired)));
    out.extend(rs.and_then(|t| claim_c_resource_sharing(t, paired)));
    out.extend(ag.and_then(|t| claim_d(t, paired)));
    if let Some(rs) = rs {
        out.extend(claim_e(rs, paired));
        out.extend(claim_f(rs, paired));
    }
    out.extend([ag, rs].into_iter().flatten().filter_map(claim_g));
    out
}

/// The Fit runs of `at`: how many, how many at most [`NEAR_004`], how many in
/// [`NEAR_038`].
fn fit_bands(at: &At) -> (usize, usize, usize) {
    let v = at.values(FIT);
    let low = v.iter().filter(|&&x| x <= NEAR_004).count();
    let mid = v
        .iter()
        .filter(|&&x| (NEAR_038.0..=NEAR_038.1).contains(&x))
        .count();
    (v.len(), low, mid)
}

/// Claim (a), resource sharing: fitness-only stalls near 0.04 or 0.38. `None` without
/// generation 49 (the paper's 50) or a last sampled generation.
fn claim_a(rs: &TaskAnalysis, paired: bool) -> Option<Claim> {
    let early = At::new(rs, here(50), paired)?;
    let last = At::new(rs, *rs.samples.last().unwrap_or(&0), paired)?;
    let (n50, low50, _) = fit_bands(&early);
    let (nl, lowl, midl) = fit_bands(&last);
    let testable = early.testable(&[FIT]) && last.testable(&[FIT]);
    let holds =
        low50 as f64 >= ALMOST_ALL * n50 as f64 && (lowl + midl) as f64 >= ALMOST_ALL * nl as f64;
    let mut ev = format!(
        "generation 49: {low50} of {n50} Fit runs ≤ {NEAR_004}; generation {}: {lowl} of {nl} ≤ {NEAR_004}, {midl} in [{}, {}]",
        last.g(),
        NEAR_038.0,
        NEAR_038.1
    );
    if let Some(s) = early.summary(FIT) {
        let _ = write!(ev, "; Fit median at 49 {:.3}", s.median);
    }
    if !testable {
        ev = format!("{}; {ev}", not_testable(&early, &[FIT]));
    }
    Some(Claim {
        id: "a".into(),
        claim: "Resource sharing: fitness-only runs stall in two local maxima, robots that never move (≈ 0.04) or one robot that keeps the station (≈ 0.38); at generation 50 almost all are still near 0.04".into(),
        rule: format!("at generation 49 at least {:.0}% of Fit runs ≤ {NEAR_004}, and at the last generation at least {:.0}% ≤ {NEAR_004} or in [{}, {}]", ALMOST_ALL * 100.0, ALMOST_ALL * 100.0, NEAR_038.0, NEAR_038.1),
        evidence: ev,
        verdict: verdict(testable, holds),
        paired: None,
        arithmetic: None,
    })
}

/// Claim (b), resource sharing: every novelty treatment beats fitness-only at the end
/// (generation 249, the paper's 250).
fn claim_b(rs: &TaskAnalysis, paired: bool) -> Option<Claim> {
    let last = At::new(rs, here(250), paired)?;
    let mut names = NOVELTY.to_vec();
    names.push(FIT);
    let testable = last.testable(&names);
    let (holds, text) = all_beat(&last, &NOVELTY, FIT);
    Some(Claim {
        id: "b".into(),
        claim: "Resource sharing: every novelty treatment is superior to fitness-only at generation 250 (p < 0.05)".into(),
        rule: "each of SC, AS-1, AS-10, AS-50, DD has higher ranks than Fit at generation 249, p < 0.05".into(),
        evidence: prefix(testable, &last, &names, format!("medians {}; {text}", last.median_text(&names))),
        verdict: verdict(testable, holds),
        paired: None,
        arithmetic: None,
    })
}

/// Claim (c), aggregation: novelty bootstraps faster early on (generation 19, the paper's 20).
fn claim_c_aggregation(ag: &TaskAnalysis, paired: bool) -> Option<Claim> {
    let at = At::new(ag, here(20), paired)?;
    let winners = ["AS-1", "AS-10", "AS-50", "DD"];
    let mut names = winners.to_vec();
    names.push(FIT);
    let testable = at.testable(&names);
    let (holds, text) = all_beat(&at, &winners, FIT);
    let sc = at.pair_text("SC", FIT);
    Some(Claim {
        id: "c, aggregation".into(),
        claim: "Aggregation, generation 20: every measure except SC is superior to fitness-only (p < 0.05)".into(),
        rule: "each of AS-1, AS-10, AS-50, DD has higher ranks than Fit at generation 19, p < 0.05 (SC is reported, not required)".into(),
        evidence: prefix(testable, &at, &names, format!("medians {}; {text}; {sc}", at.median_text(&["SC", "AS-1", "AS-10", "AS-50", "DD", FIT]))),
        verdict: verdict(testable, holds),
        paired: None,
        arithmetic: None,
    })
}

/// Claim (c), resource sharing: every novelty treatment has bootstrapped by generation 49
/// (the paper's 50).
fn claim_c_resource_sharing(rs: &TaskAnalysis, paired: bool) -> Option<Claim> {
    let at = At::new(rs, here(50), paired)?;
    let mut names = NOVELTY.to_vec();
    names.push(FIT);
    let testable = at.testable(&names);
    let (holds, text) = all_beat(&at, &NOVELTY, FIT);
    Some(Claim {
        id: "c, resource sharing".into(),
        claim: "Resource sharing, generation 50: every novelty treatment has bootstrapped while fitness-only is still stuck".into(),
        rule: "each of SC, AS-1, AS-10, AS-50, DD has higher ranks than Fit at generation 49, p < 0.05".into(),
        evidence: prefix(testable, &at, &names, format!("medians {}; {text}", at.median_text(&names))),
        verdict: verdict(testable, holds),
        paired: None,
        arithmetic: None,
    })
}

/// "`x` > `y`" for every pair of `names` (in order) of which one is significantly higher.
fn significant_pairs(at: &At, names: &[&str]) -> Vec<String> {
    let mut sig = Vec::new();
    for (i, x) in names.iter().enumerate() {
        for y in &names[i + 1..] {
            if at.beats(x, y) {
                sig.push(format!("{x} > {y}"));
            } else if at.beats(y, x) {
                sig.push(format!("{y} > {x}"));
            }
        }
    }
    sig
}

/// Claim (d), aggregation: good solutions under every treatment at the last sampled
/// generation, only DD > SC significant.
fn claim_d(ag: &TaskAnalysis, paired: bool) -> Option<Claim> {
    let g = *ag.samples.last().unwrap_or(&0);
    let at = At::new(ag, g, paired)?;
    let names: Vec<&str> = ag.treatments.iter().map(|t| t.name.as_str()).collect();
    let testable = at.testable(&names);
    let medians: Vec<(String, f64)> = names
        .iter()
        .filter_map(|n| at.summary(n).map(|s| (n.to_string(), s.median)))
        .collect();
    let top = medians
        .iter()
        .map(|m| m.1)
        .fold(f64::NEG_INFINITY, f64::max);
    let low: Vec<&str> = medians
        .iter()
        .filter(|m| m.1 < GOOD_SHARE * top)
        .map(|m| m.0.as_str())
        .collect();
    let sig = significant_pairs(&at, &names);
    Some(Claim {
        id: "d".into(),
        claim: format!(
            "Aggregation, generation {}: every treatment reaches good solutions (fitness-only almost always does); only DD > SC is significant",
            g + 1
        ),
        rule: format!(
            "the paper's finding at generation {g} (the paper's {}): DD higher than SC (p < {ALPHA}) and no other pair of treatments significantly different; each median against {GOOD_SHARE} × the highest is reported",
            g + 1
        ),
        evidence: prefix(
            testable,
            &at,
            &names,
            if medians.is_empty() {
                format!("no run reached generation {g}")
            } else {
                format!(
                    "medians {}; below {GOOD_SHARE} × {top:.3}: {}; significant pairs (p < {ALPHA}): {}",
                    at.median_text(&names),
                    if low.is_empty() {
                        "none".to_string()
                    } else {
                        low.join(", ")
                    },
                    if sig.is_empty() {
                        "none".to_string()
                    } else {
                        sig.join(", ")
                    }
                )
            },
        ),
        verdict: verdict(testable && !medians.is_empty(), sig == ["DD > SC"]),
        paired: None,
        arithmetic: None,
    })
}

/// Claim (e), resource sharing: AS-50 against AS-1 and the other generic measures
/// (generations 124 and 249, the paper's 125 and 250).
fn claim_e(rs: &TaskAnalysis, paired: bool) -> Option<Claim> {
    let mid = At::new(rs, here(125), paired)?;
    let last = At::new(rs, here(250), paired)?;
    let names = GENERIC.to_vec();
    let testable = last.testable(&names);
    let holds = last.beats("AS-50", "SC") && last.beats("AS-50", "AS-1");
    let mut mid_sig = Vec::new();
    for (i, x) in GENERIC.iter().enumerate() {
        for y in &GENERIC[i + 1..] {
            if mid.beats(x, y) || mid.beats(y, x) {
                mid_sig.push(mid.pair_text(x, y));
            }
        }
    }
    Some(Claim {
        id: "e".into(),
        claim: "Resource sharing: no significant differences between the generic measures at generation 125; at 250, AS-50 is superior to SC and AS-1 (p < 0.05)".into(),
        rule: "AS-50 has higher ranks than SC and than AS-1 at generation 249, p < 0.05 (the pairs at 124 are reported)".into(),
        evidence: prefix(testable, &last, &names, format!(
            "generation 249: medians {}; {}; {}; {}; generation 124, significant generic pairs: {}",
            last.median_text(&names),
            last.pair_text("AS-50", "SC"),
            last.pair_text("AS-50", "AS-1"),
            last.pair_text("AS-50", "AS-10"),
            if mid_sig.is_empty() { "none".to_string() } else { mid_sig.join("; ") }
        )),
        verdict: verdict(testable, holds),
        paired: None,
        arithmetic: None,
    })
}

/// Claim (f), resource sharing: DD stands out by the middle (generation 124, the paper's
/// 125).
fn claim_f(rs: &TaskAnalysis, paired: bool) -> Option<Claim> {
    let mid = At::new(rs, here(125), paired)?;
    let losers = [FIT, "SC", "AS-1", "AS-10"];
    let mut names = losers.to_vec();
    names.push("DD");
    let testable = mid.testable(&names);
    let won: Vec<&str> = losers
        .iter()
        .copied()
        .filter(|l| mid.beats("DD", l))
        .collect();
    let text = losers
        .iter()
        .chain(["AS-50"].iter())
        .map(|l| mid.pair_text("DD", l))
        .collect::<Vec<_>>()
        .join("; ");
    Some(Claim {
        id: "f".into(),
        claim: "Resource sharing, generation 125: DD is superior to every other treatment (p < 0.05) except AS-50".into(),
        rule: "DD has higher ranks than Fit, SC, AS-1 and AS-10 at generation 124, p < 0.05 (DD vs AS-50 is reported)".into(),
        evidence: prefix(testable, &mid, &names, format!(
            "medians {}; DD higher than {} of 4: {text}",
            mid.median_text(&["DD", "AS-50", "AS-10", "AS-1", "SC", FIT]),
            won.len()
        )),
        verdict: verdict(testable, won.len() == losers.len()),
        paired: None,
        arithmetic: None,
    })
}

/// The evidence of claim (g) from the state-count means at generation 0 and `g`: whether
/// the claim holds, and its text.
fn shared_state_evidence(
    sc: &TreatmentAnalysis,
    g: usize,
    runs: usize,
    first: Option<StateCountMean>,
    last: Option<StateCountMean>,
) -> (bool, String) {
    match (first, last) {
        (Some(f), Some(l)) => {
            let (rf, rl) = (
                f.shared_population / f.states.max(f64::MIN_POSITIVE),
                l.shared_population / l.states.max(f64::MIN_POSITIVE),
            );
            (
                l.states > f.states && l.shared_population <= f.shared_population,
                format!(
                    "runs: {}; generation 0: {:.1} states per individual, {:.1} shared with the population ({:.0}%), {:.1} with the archive; generation {g}: {:.1} states, {:.1} shared ({:.0}%), {:.1} with the archive",
                    runs,
                    f.states,
                    f.shared_population,
                    rf * 100.0,
                    f.shared_archive,
                    l.states,
                    l.shared_population,
                    rl * 100.0,
                    l.shared_archive
                ),
            )
        }
        _ => (false, format!("no {} run reached generation {g}", sc.name)),
    }
}

/// Claim (g) of one task: the shared-state decline of Figure 3 under its state-count
/// treatment. `None` when the task has none.
fn claim_g(t: &TaskAnalysis) -> Option<Claim> {
    let sc = t
        .treatments
        .iter()
        .find(|tr| matches!(tr.measure, Some(Measure::StateCount(_))))?;
    let g = t.generations.saturating_sub(1) as usize;
    let first = sc.state_counts.first().copied().flatten();
    let last = sc.state_counts.get(g).copied().flatten();
    let runs = last.map(|l| l.runs).unwrap_or(0);
    let testable = runs >= min_runs();
    let (holds, ev) = shared_state_evidence(sc, g, runs, first, last);
    let ev = if testable {
        ev
    } else {
        format!(
            "not yet testable: runs of {} that reached generation {g}: {} (needs {}); {ev}",
            sc.name,
            runs,
            min_runs()
        )
    };
    Some(Claim {
        id: format!("g, {}", task_title(t.task).to_lowercase()),
        claim: format!(
            "{}, {} (Figure 3): the states an individual visits grow over evolution, the states it shares with the population and the archive do not follow",
            task_title(t.task),
            sc.name
        ),
        rule: format!(
            "mean states per individual higher at generation {g} than at 0, and the mean states shared with the population not higher (they do not follow the growth)"
        ),
        evidence: ev,
        verdict: verdict(testable, holds),
        paired: None,
        arithmetic: None,
    })
}

/// The evidence `ev`, after the [`not_testable`] text unless `testable`.
fn prefix(testable: bool, at: &At, names: &[&str], ev: String) -> String {
    if testable {
        ev
    } else {
        format!("{}; {ev}", not_testable(at, names))
    }
}
