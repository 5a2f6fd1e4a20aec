//! The replication's figures, standalone SVG files: per task the paper's Figure 2
//! (`figure2-<task>.svg`, boxplots at the sampled generations), the fitness curves
//! (`curves-<task>.svg`), Figure 3 per state-count treatment
//! (`figure3-<task>-<treatment>.svg`), the novelty, archive and species curves
//! (`<quantity>-<task>.svg`) and every run's own curves (`runs-<quantity>-<task>.svg`,
//! `runs-fitness-<task>.svg`).

use super::writer::Out;
use crate::characterise::Measure;
use crate::report::ReportError;
use crate::report::analysis::Analysis;
use crate::report::evolution::{Quantity, curve_svg as evolution_svg, runs_svg};
use crate::report::html::{boxplot_svg, curve_svg, state_count_svg};
use crate::report::svg::standalone;

/// Writes the figures of every task of `all` into `out`, task by task.
pub(super) fn write_figures(out: &mut Out, all: &Analysis) -> Result<(), ReportError> {
    for t in &all.tasks {
        let task = t.task.name();
        out.put(format!("figure2-{task}.svg"), &standalone(&boxplot_svg(t)))?;
        out.put(format!("curves-{task}.svg"), &standalone(&curve_svg(t)))?;
        for tr in t
            .treatments
            .iter()
            .filter(|tr| matches!(tr.measure, Some(Measure::StateCount(_))))
        {
            out.put(
                format!("figure3-{task}-{}.svg", tr.name),
                &standalone(&state_count_svg(t, tr)),
            )?;
        }
        for q in Quantity::ALL {
            if let Some(svg) = evolution_svg(t, q) {
                out.put(format!("{}-{task}.svg", q.name()), &standalone(&svg))?;
            }
        }
        for q in std::iter::once(None).chain(Quantity::ALL.map(Some)) {
            if let Some(svg) = runs_svg(t, q) {
                let name = q.map_or("fitness", Quantity::name);
                out.put(format!("runs-{name}-{task}.svg"), &standalone(&svg))?;
            }
        }
    }
    Ok(())
}
