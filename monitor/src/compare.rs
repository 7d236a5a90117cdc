//! A comparison of recorded runs (`stmr-monitor compare RUN_DIR...`): the time series of several recorded runs (e.g. one per
//! controller) overlaid in one set of plots, plus a table of their final metrics.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use stmr_metrics::MetricsRow;
use stmr_rundir::runlog::LogError;

use crate::plot::{LinePlot, Series, line_plot};
use crate::report::{Recomputed, ReportError, io, read_run_log, recompute};

/// A run recomputed, and where its log is damaged if it is (the records before are used).
fn load(dir: &std::path::Path) -> Result<(Recomputed, Option<LogError>), ReportError> {
    let log = read_run_log(dir)?;
    Ok((recompute(log.records, 0, None)?, log.error))
}

/// Every leaf of a JSON value as `dotted.key` → value.
fn flatten(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&key, x, out);
            }
        }
        other => {
            out.insert(prefix.to_owned(), other.to_string());
        }
    }
}

/// One label per run: scenario, controller and seed, and where two runs share those, what else
/// tells them apart (the first few scenario keys that differ among them, `—` where a run has
/// no such key), and where even the scenarios are the same, their directories.
fn labels(runs: &[(PathBuf, Recomputed)]) -> Vec<String> {
    let base: Vec<String> = runs
        .iter()
        .map(|(_, r)| format!("{} {} (seed {})", r.scenario.name, r.scenario.controller.kind.name(), r.scenario.seed))
        .collect();
    let flat: Vec<BTreeMap<String, String>> = runs
        .iter()
        .map(|(_, r)| {
            let mut m = BTreeMap::new();
            flatten("", &serde_json::to_value(&r.scenario).unwrap_or_default(), &mut m);
            m
        })
        .collect();
    let labels: Vec<String> = (0..runs.len())
        .map(|i| {
            let group: Vec<usize> = (0..runs.len()).filter(|&j| base[j] == base[i]).collect();
            if group.len() < 2 {
                return base[i].clone();
            }
            let keys: BTreeSet<&String> = group.iter().flat_map(|&j| flat[j].keys()).collect();
            let differing: Vec<&String> =
                keys.into_iter().filter(|k| group.iter().any(|&j| flat[j].get(*k) != flat[group[0]].get(*k))).collect();
            if differing.is_empty() {
                return base[i].clone();
            }
            let shown: Vec<String> = differing
                .iter()
                .take(3)
                .map(|k| format!("{k}={}", flat[i].get(*k).map_or("—", String::as_str)))
                .collect();
            let more = if differing.len() > 3 { ", …" } else { "" };
            format!("{} [{}{more}]", base[i], shown.join(", "))
        })
        .collect();
    // Runs of the very same scenario: by their directories.
    (0..runs.len())
        .map(|i| {
            if labels.iter().filter(|l| **l == labels[i]).count() > 1 {
                format!("{} in {}", labels[i], runs[i].0.display())
            } else {
                labels[i].clone()
            }
        })
        .collect()
}

/// Overlay `runs` (run directories) in `out`: `compare.md` and the plots. Returns the runs whose
/// log is damaged, with where (each is compared up to its damage).
pub fn compare(runs: &[PathBuf], out: &Path, force: bool) -> Result<Vec<(PathBuf, LogError)>, ReportError> {
    let mut loaded: Vec<(PathBuf, Recomputed)> = Vec::new();
    let mut damaged = Vec::new();
    for d in runs {
        let (r, damage) = load(d)?;
        if let Some(e) = damage {
            damaged.push((d.clone(), e));
        }
        loaded.push((d.clone(), r));
    }
    let runs: Vec<(String, Recomputed)> = labels(&loaded).into_iter().zip(loaded.into_iter().map(|(_, r)| r)).collect();
    stmr_rundir::output::claim(out, stmr_rundir::output::Layout::compare(), force)?;
    let plots = out.join("plots");
    std::fs::create_dir_all(&plots).map_err(io("creating", &plots))?;
    let mut md = String::from(
        "# Comparison\n\n| run | ticks | λ₂(G) | λ₂(G∪) | attentional work | polarisation | heading variance |\n|---|---|---|---|---|---|---|\n",
    );
    for (label, r) in &runs {
        if let Some(m) = r.rows.last() {
            let _ = writeln!(
                md,
                "| {label} | {} | {:.4} | {:.4} | {:.3} | {:.4} | {:.4} |",
                r.rows.len(),
                m.lambda2,
                m.lambda2_union,
                m.attentional_work,
                m.polarisation,
                m.heading_variance
            );
        }
    }
    md.push('\n');
    type Field = fn(&MetricsRow) -> f64;
    let quantities: [(&str, &str, &str, Field); 6] = [
        ("lambda2", "λ₂ of the instantaneous graph G", "λ₂(G)", |m| m.lambda2),
        ("lambda2_union", "λ₂ of the union graph G∪", "λ₂(G∪)", |m| m.lambda2_union),
        ("attentional_work", "Attentional work", "W = ∫ λ₂(G∪) dt (s)", |m| m.attentional_work),
        ("polarisation", "Polarisation", "polarisation", |m| m.polarisation),
        ("mean_heading", "Mean heading", "mean heading (rad)", |m| m.mean_heading),
        ("heading_variance", "Heading variance", "heading variance (rad²)", |m| m.heading_variance),
    ];
    for (stem, title, y, f) in quantities {
        let series = runs
            .iter()
            .map(|(label, r)| Series { label: label.clone(), points: r.rows.iter().map(|m| (m.t, f(m))).collect() })
            .collect();
        let plot = LinePlot { title: title.to_owned(), x_label: "time (s)".to_owned(), y_label: y.to_owned(), series };
        line_plot(&plot, &plots.join(format!("{stem}.png")), &plots.join(format!("{stem}.svg")))
            .map_err(|source| ReportError::Plot { what: stem.to_owned(), source })?;
        let _ = writeln!(md, "![{title}](plots/{stem}.png)\n");
    }
    let md_path = out.join("compare.md");
    std::fs::write(&md_path, md).map_err(io("writing", &md_path))?;
    Ok(damaged)
}
