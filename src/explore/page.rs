//! The explorer's page: the runs' maps and paths as JSON inside one HTML file with its
//! hand-written script and style (`explore.js`, `explore.css`) inlined, so that it opens
//! from `file://` with no network.
//!
//! Numbers are written with six significant digits (`{:.5e}`, trailing zeros dropped),
//! integers as integers; objects are written in a fixed order. The same views give the
//! same bytes.

use std::collections::BTreeMap;
use std::fmt::Write;

use super::measures::Comparison;
use super::traj::{Paths, Source, encode_points};
use super::{RunView, mds::Map};
use crate::model::task::Task;

const SCRIPT: &str = include_str!("explore.js");
const STYLE: &str = include_str!("explore.css");

/// `x` with six significant digits, or `null` when not finite.
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return "null".into();
    }
    if x == 0.0 {
        return "0".into();
    }
    let s = format!("{x:.5e}");
    let (mant, exp) = s.split_once('e').expect("an exponent");
    let mant = if mant.contains('.') {
        mant.trim_end_matches('0').trim_end_matches('.')
    } else {
        mant
    };
    if exp == "0" {
        mant.to_string()
    } else {
        format!("{mant}e{exp}")
    }
}

fn opt(x: Option<f64>) -> String {
    x.map_or_else(|| "null".into(), num)
}

fn opt_u32(x: Option<u32>) -> String {
    x.map_or_else(|| "null".into(), |v| v.to_string())
}

fn string(s: &str) -> String {
    serde_json::to_string(s).expect("a string serialises")
}

/// What is known of an individual of a run, by genome id: (generation evaluated, fitness,
/// novelty, species, post-evaluated fitness).
type Known = BTreeMap<u32, (u32, f64, Option<f64>, Option<u32>, Option<f64>)>;

fn known(v: &RunView) -> (Known, BTreeMap<u32, u32>) {
    let mut k = Known::new();
    let mut joined = BTreeMap::new();
    for gn in &v.run.generations {
        for i in &gn.pop {
            let post = (gn.post.0 == i.id).then_some(gn.post.1);
            k.insert(i.id, (gn.g, i.fitness, i.novelty, i.species, post));
        }
        for &(id, j) in &gn.archive {
            joined.insert(id, j);
        }
    }
    (k, joined)
}

/// The JSON of one generation's map.
fn gen_json(out: &mut String, v: &RunView, m: &super::GenMap, prev: Option<u32>, k: &Known) {
    let gn = v
        .run
        .generations
        .iter()
        .find(|x| x.g == m.g)
        .expect("a map of a generation read");
    let t = &m.transform;
    let _ = write!(
        out,
        "{{\"g\":{},\"share\":{},\"l\":[{},{}],\"pos\":{},\"neg\":{},\"q\":[{}],\"t\":[{},{}],\"shared\":{},\"prev\":{},\"crit\":{},\"pop\":[",
        m.g,
        opt(m.map.variance_share()),
        num(m.map.lambda[0]),
        num(m.map.lambda[1]),
        num(m.map.positive_sum),
        num(m.map.negative_sum),
        t.q.iter().map(|&x| num(x)).collect::<Vec<_>>().join(","),
        num(t.t[0]),
        num(t.t[1]),
        m.shared,
        prev.map_or_else(|| "null".into(), |p| p.to_string()),
        opt(gn.criterion),
    );
    let joined_here: Vec<u32> = gn
        .archive
        .iter()
        .filter(|&&(_, j)| j == m.g)
        .map(|&(id, _)| id)
        .collect();
    for (i, (ind, c)) in gn.pop.iter().zip(&m.map.coords).enumerate() {
        let p = t.apply(*c);
        let post = (gn.post.0 == ind.id).then_some(gn.post.1);
        let _ = write!(
            out,
            "{}[{},{},{},{},{},{},{},{},{},{}]",
            if i > 0 { "," } else { "" },
            ind.id,
            num(p[0]),
            num(p[1]),
            num(ind.fitness),
            opt(ind.novelty),
            opt_u32(ind.species),
            opt(post),
            u8::from(joined_here.contains(&ind.id)),
            opt_u32(ind.front.map(|f| f.0)),
            // Infinite at a front's ends, which JSON cannot hold as a number.
            ind.front.map_or_else(
                || "null".into(),
                |(_, c)| if c.is_infinite() {
                    "\"inf\"".into()
                } else {
                    num(c)
                }
            ),
        );
    }
    out.push_str("],\"arc\":[");
    for (i, (id, c)) in m.archive.iter().enumerate() {
        let p = t.apply(*c);
        let (g, fit, nov, species, post) =
            k.get(id)
                .copied()
                .unwrap_or((0, f64::NAN, None, None, None));
        let _ = write!(
            out,
            "{}[{id},{},{},{g},{},{},{},{}]",
            if i > 0 { "," } else { "" },
            num(p[0]),
            num(p[1]),
            num(fit),
            opt(nov),
            opt_u32(species),
            opt(post)
        );
    }
    out.push_str("]}");
}

/// The JSON of an individual's paths.
fn paths_json(out: &mut String, p: &Paths) {
    let src = match p.source {
        Source::Recorded => "r",
        Source::Resimulated => "s",
    };
    let _ = write!(
        out,
        "\"{}\":{{\"g\":{},\"src\":\"{src}\",\"sims\":[",
        p.id, p.generation
    );
    for (k, s) in p.sims.iter().enumerate() {
        let _ = write!(
            out,
            "{}{{\"n\":{},\"s\":{},\"p\":[",
            if k > 0 { "," } else { "" },
            s.steps,
            s.stride
        );
        let pts: Vec<String> = s
            .robots
            .iter()
            .map(|r| format!("\"{}\"", encode_points(&r.points)))
            .collect();
        out.push_str(&pts.join(","));
        let deaths: Vec<String> = s
            .robots
            .iter()
            .map(|r| r.death.map_or_else(|| "-1".into(), |d| d.to_string()))
            .collect();
        let _ = write!(out, "],\"d\":[{}]}}", deaths.join(","));
    }
    out.push_str("]}");
}

/// The JSON of one run.
fn run_json(out: &mut String, v: &RunView) {
    let spec = &v.run.spec;
    let (k, _) = known(v);
    let station = match spec.task {
        Task::ResourceSharing => {
            let s = crate::model::world::STATION;
            format!(
                "{{\"x\":{},\"y\":{},\"r\":{}}}",
                num(s.x * 1000.0),
                num(s.y * 1000.0),
                num(spec.setting.station.charge_distance * 1000.0)
            )
        }
        Task::Aggregation => "null".into(),
    };
    let measure = match (&spec.treatment.measure, &spec.treatment.external) {
        (Some(m), _) => string(&m.params_json().to_string()),
        (None, Some(x)) => string(&x.params_json().to_string()),
        (None, None) => "null".into(),
    };
    let kept: Vec<String> = v
        .run
        .generations
        .iter()
        .filter(|g| g.traces.is_some())
        .map(|g| g.g.to_string())
        .collect();
    let _ = write!(
        out,
        "{{\"label\":{},\"treatment\":{},\"task\":{},\"measure\":{},\"generations\":{},\"sims\":{},\"steps\":{},\"robots\":{},\"arena\":{},\"dt\":{},\"station\":{station},\"kept\":[{}],\"recomputed\":{},\"gens\":[",
        string(&super::run_label(&v.run)),
        string(&spec.treatment.name),
        string(spec.task.name()),
        measure,
        spec.generations,
        spec.evaluation.sims,
        spec.evaluation.steps,
        spec.task.robots(),
        num(crate::model::world::ARENA * 1000.0),
        num(crate::model::world::DT),
        kept.join(","),
        v.run
            .generations
            .iter()
            .any(|g| g.dist.as_ref().is_some_and(|d| d.recomputed)),
    );
    let mut prev = None;
    for (i, m) in v.maps.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        gen_json(out, v, m, prev, &k);
        prev = Some(m.g);
    }
    out.push_str("],\"paths\":{");
    for (i, p) in v.paths.values().enumerate() {
        if i > 0 {
            out.push(',');
        }
        paths_json(out, p);
    }
    out.push_str("}}");
}

fn map_json(m: &Map) -> String {
    let xy: Vec<String> = m
        .coords
        .iter()
        .map(|c| format!("[{},{}]", num(c[0]), num(c[1])))
        .collect();
    format!(
        "{{\"share\":{},\"xy\":[{}]}}",
        opt(m.variance_share()),
        xy.join(",")
    )
}

fn cmp_json(out: &mut String, c: &Comparison) {
    let names: Vec<String> = c.measures.iter().map(|e| string(&e.label)).collect();
    let _ = write!(out, "{{\"measures\":[{}],\"mapped\":[", names.join(","));
    for (i, m) in c.mapped.iter().enumerate() {
        let ids: Vec<String> = m.ids.iter().map(u32::to_string).collect();
        let maps: Vec<String> = m.maps.iter().map(map_json).collect();
        let rho: Vec<String> = m
            .spearman
            .iter()
            .map(|(a, b, r)| format!("[{a},{b},{}]", opt(*r)))
            .collect();
        let _ = write!(
            out,
            "{}{{\"run\":{},\"g\":{},\"ids\":[{}],\"maps\":[{}],\"rho\":[{}]}}",
            if i > 0 { "," } else { "" },
            m.run,
            m.g,
            ids.join(","),
            maps.join(","),
            rho.join(",")
        );
    }
    out.push_str("]}");
}

/// The page's data: `{"title", "software", "maxPoints", "runs": […], "cmp"}`.
pub fn data_json(title: &str, views: &[RunView], cmp: Option<&Comparison>) -> String {
    let mut out = String::new();
    let _ = write!(
        out,
        "{{\"title\":{},\"software\":{},\"maxPoints\":{},\"runs\":[",
        string(title),
        string(&crate::trace::created_by()),
        super::traj::MAX_POINTS
    );
    for (i, v) in views.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        run_json(&mut out, v);
    }
    out.push_str("],\"cmp\":");
    match cmp {
        Some(c) => cmp_json(&mut out, c),
        None => out.push_str("null"),
    }
    out.push('}');
    out
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The HTML of the map panels, one per run.
fn panels(views: &[RunView]) -> String {
    let mut out = String::new();
    for (i, v) in views.iter().enumerate() {
        let t = &v.run.spec.treatment;
        let measure = match (&t.measure, &t.external) {
            (Some(m), _) => format!("{} ({} distance)", m.name(), m.distance().name()),
            (None, Some(x)) => format!(
                "external: {} ({} distance)",
                x.command.join(" "),
                x.distance.name()
            ),
            (None, None) => "fitness-only: no behaviour space stored".to_string(),
        };
        let _ = write!(
            out,
            "<div class=\"panel\" id=\"{}\"><h2>{}</h2><p class=\"measure\">{}</p>\
             <svg class=\"map\" id=\"map-{i}\" width=\"520\" height=\"520\" viewBox=\"0 0 520 520\"></svg>\
             <p class=\"legend\" id=\"legend-{i}\"></p><p class=\"variance\" id=\"variance-{i}\"></p>\
             <p class=\"align\" id=\"align-{i}\"></p></div>",
            esc(&v.run.spec.treatment.name),
            esc(&super::run_label(&v.run)),
            esc(&measure)
        );
    }
    out
}

const COMPARE_HTML: &str = "<section id=\"compare\"><h2>Measures side by side</h2>\
<p>One population (a generation whose traces were kept) characterised from its traces under two \
treatments' measures: each map is that measure's classical MDS of the same individuals (the second \
turned onto the first by Procrustes). Hover a point to find the same individual in both.</p>\
<p><label>population <select id=\"cmp-pop\"></select></label> \
<label>measure A <select id=\"cmp-a\"></select></label> \
<label>measure B <select id=\"cmp-b\"></select></label></p><p id=\"cmp-rho\"></p>\
<div class=\"panels\"><div class=\"panel\"><svg class=\"map\" id=\"cmp-map-a\" width=\"520\" height=\"520\"></svg>\
<p id=\"cmp-map-a-label\"></p></div><div class=\"panel\"><svg class=\"map\" id=\"cmp-map-b\" \
width=\"520\" height=\"520\"></svg><p id=\"cmp-map-b-label\"></p></div></div></section>";

const METHOD_HTML: &str = "<details><summary>How the maps and paths are made</summary>\
<p><b>Maps.</b> For each generation, the population's stored distances D (the run's \
<code>distances.parquet</code>, under the treatment's measure) are double-centred, \
B = −½ J D⁽²⁾ J, and B's two largest eigenpairs give the axes (classical MDS; each eigenvector's \
largest component positive). The share of variance is (λ₁ + λ₂) / Σ max(λ, 0). The archive members \
(the distances' extra columns: the archive at the start of the generation) are placed by Gower's \
formula from their distances to the population. Each map is turned and shifted (a rotation or \
reflection, no scaling) onto the previous generation's by Procrustes over the archive members both \
hold, so the axes stay put while the slider moves; with fewer than three shared members it is left \
as computed. Squares are archive members, circles the population; a black ring marks a member \
that joined the archive in this generation.</p>\
<p><b>Paths.</b> A generation whose traces were kept shows every individual's recorded paths; in \
the others, the fittest and the most novel individuals are re-simulated from their stored genomes \
and the generation's condition seeds (<code>--resimulate</code>). A robot's path keeps its position \
every s-th step, s = ⌈steps / 80⌉, rounded to the millimetre, and ends at its exact death (×). \
Faded points have no paths in this page.</p></details>";

/// The whole page.
pub fn page(title: &str, views: &[RunView], cmp: Option<&Comparison>) -> String {
    let data = data_json(title, views, cmp).replace("</", "<\\/");
    let compare = if cmp.is_some_and(|c| !c.mapped.is_empty()) {
        COMPARE_HTML
    } else {
        ""
    };
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}: swarmtrace explorer</title>\
         <style>{STYLE}</style></head><body><h1>{t}</h1>\
         <p class=\"sub\">The behaviour space of novelty search: each generation's population and archive \
         mapped from the run's stored distances. Hover a point for its numbers; click it for its robots' paths.</p>\
         <div class=\"controls\"><button id=\"play\">▶ play</button> <input type=\"range\" id=\"gen\" min=\"0\" \
         max=\"0\" step=\"1\" value=\"0\"> <span id=\"genlabel\"></span> · colour by \
         <label><input type=\"radio\" name=\"colour\" value=\"fitness\" checked> fitness</label> \
         <label><input type=\"radio\" name=\"colour\" value=\"novelty\"> novelty</label> \
         <label><input type=\"radio\" name=\"colour\" value=\"entry\"> generation of entry</label> · \
         <label><input type=\"checkbox\" id=\"show-pop\" checked> population</label> \
         <label><input type=\"checkbox\" id=\"show-archive\" checked> archive</label></div>\
         <div class=\"panels\">{panels}</div>\
         <section id=\"detail\"><h2 id=\"detail-title\">Click a point to see its simulations</h2>\
         <p id=\"detail-source\"></p><p><button id=\"tplay\">▶ play</button> <input type=\"range\" id=\"time\" \
         min=\"0\" max=\"0\" value=\"0\" disabled> <span id=\"timelabel\"></span> · paths coloured by time \
         (dark: start, yellow: end), × a robot's death</p><div id=\"traj\"></div></section>\
         {compare}{METHOD_HTML}<div id=\"tip\"></div>\
         <script id=\"data\" type=\"application/json\">{data}</script><script>{SCRIPT}</script></body></html>\n",
        t = esc(title),
        panels = panels(views),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_have_six_significant_digits_and_no_trailing_zeros() {
        assert_eq!(num(0.0), "0");
        assert_eq!(num(1.0), "1");
        assert_eq!(num(-0.0123456789), "-1.23457e-2");
        assert_eq!(num(2500.0), "2.5e3");
        assert_eq!(num(f64::NAN), "null");
        for x in [0.1, -3.25e-7, 12345.678] {
            let back: f64 = num(x).parse().unwrap();
            assert!((back - x).abs() <= 1e-5 * x.abs());
        }
    }
}
