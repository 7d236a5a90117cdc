//! "Where the claims hold": the claim that fails at the paper's set-up, directional consensus
//! (the first criterion of `sim1.directional-consensus`, polarisation ≥ 0.8), swept over the
//! pursuit gain K and the spread of the initial headings around one heading, at the paper's
//! N = 20 and density. The README's sweeps (`stmr sweep`) go further: speed, the dwell bound,
//! sensing noise and N up to 1,000.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use stmr_monitor::plot::{HeatMap, heat_map};

use super::PaperError;
use super::verdicts::GROUP_LINK;
use crate::scenarios;
use crate::sweep::{run_one, stats};

/// Polarisation at or above this is directional consensus (the first criterion).
pub const CONSENSUS: f64 = 0.8;

/// The late polarisation (mean over the second half of each run, then over the seeds) of
/// `paper-sim-20` over K × initial heading spread.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    pub gains: Vec<f64>,
    /// Half-widths s (rad): headings uniform in [θ − s, θ + s].
    pub spreads: Vec<f64>,
    /// `late[gain][spread]`.
    pub late: Vec<Vec<f64>>,
    pub seeds: Vec<u64>,
    pub seconds: f64,
}

/// Run the grid (the quick suite: a coarser grid, one seed, 20 s runs).
///
/// # Errors
/// A run failed.
pub fn consensus_region(quick: bool, mut progress: impl FnMut(&str)) -> Result<Region, PaperError> {
    let (gains, spreads, seeds, seconds): (Vec<f64>, Vec<f64>, Vec<u64>, f64) = if quick {
        (vec![0.01, 0.1, 1.0], vec![0.0, 1.0, PI], vec![1], 20.0)
    } else {
        (vec![0.01, 0.03, 0.1, 0.3, 1.0], vec![0.0, 0.5, 1.0, 2.0, PI], vec![1, 2, 3], 100.0)
    };
    let mut late = Vec::new();
    for &k in &gains {
        let mut row = Vec::new();
        for &s in &spreads {
            progress(&format!("where the claims hold: K = {k}, spread {s:.2} rad"));
            let overrides = [
                format!("controller.gain={k}"),
                "initial.headings=\"spread\"".to_owned(),
                format!("initial.spread={s}"),
                format!("duration={seconds}"),
            ];
            let mut values = Vec::new();
            for &seed in &seeds {
                let scenario = scenarios::load(Some("paper-sim-20"), &overrides, Some(seed))?;
                values.push(run_one(&scenario, None, GROUP_LINK)?.late_polarisation);
            }
            row.push(stats(&values).0);
        }
        late.push(row);
    }
    Ok(Region { gains, spreads, late, seeds, seconds })
}

impl Region {
    /// The (K, spread) cells where consensus holds.
    #[must_use]
    pub fn holding(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for (k, row) in self.gains.iter().zip(&self.late) {
            for (s, p) in self.spreads.iter().zip(row) {
                if *p >= CONSENSUS {
                    out.push((*k, *s));
                }
            }
        }
        out
    }

    /// The section of `claims.md` and `paper.md`.
    #[must_use]
    pub fn markdown(&self, figure: &str) -> String {
        let mut md = String::from("\n## Where the claims hold\n\n");
        let _ = writeln!(
            md,
            "Directional consensus (polarisation ≥ {CONSENSUS}) fails at the paper's set-up. Here it is swept over the pursuit gain K and the initial headings' spread: uniform within ±s of one heading (s = π: uniform, as in the paper). `paper-sim-20`, {} s runs, seeds {:?}; each cell is the late polarisation (mean over the second half of the run), averaged over the seeds.\n",
            self.seconds, self.seeds
        );
        md.push_str("| K \\ spread s (rad) |");
        for s in &self.spreads {
            let _ = write!(md, " {s:.2} |");
        }
        md.push_str("\n|---|");
        md.push_str(&"---|".repeat(self.spreads.len()));
        md.push('\n');
        for (k, row) in self.gains.iter().zip(&self.late) {
            let _ = write!(md, "| {k} |");
            for p in row {
                let mark = if *p >= CONSENSUS { " **" } else { " " };
                let _ = write!(md, "{mark}{p:.2}{} |", mark.trim());
            }
            md.push('\n');
        }
        let holding = self.holding();
        let uniform = self.spreads.iter().position(|s| (*s - PI).abs() < 1e-12);
        md.push('\n');
        if holding.is_empty() {
            md.push_str("It holds nowhere in the range tried.\n");
        } else {
            let cells: Vec<String> = holding.iter().map(|(k, s)| format!("K = {k}, s = {s:.2}")).collect();
            let _ = writeln!(md, "It holds only at {} (bold).", cells.join("; "));
            if let Some(u) = uniform.filter(|&u| holding.iter().all(|(_, s)| (*s - self.spreads[u]).abs() > 1e-12)) {
                let _ = writeln!(
                    md,
                    "It never holds from uniform initial headings (s = {:.2}): where it holds, the alignment was there at the start and the gain was too weak to undo it.",
                    self.spreads[u]
                );
            }
        }
        let _ = writeln!(md, "\n![late polarisation over K × initial heading spread]({figure})");
        md
    }

    /// The heat map, as `dir/where-consensus.{png,svg}`; returns the PNG's path.
    ///
    /// # Errors
    /// The figure could not be drawn.
    pub fn figure(&self, dir: &Path) -> Result<PathBuf, PaperError> {
        let png = dir.join("where-consensus.png");
        let map = HeatMap {
            title: format!("late polarisation (≥ {CONSENSUS}: directional consensus)"),
            x_label: "initial heading spread s (rad)".to_owned(),
            y_label: "pursuit gain K".to_owned(),
            xs: self.spreads.iter().map(|s| format!("{s:.2}")).collect(),
            ys: self.gains.iter().map(ToString::to_string).collect(),
            values: self.late.clone(),
            range: Some((0.0, 1.0)),
        };
        heat_map(&map, &png, &dir.join("where-consensus.svg"))?;
        Ok(png)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_section_names_the_cells_that_hold_and_says_when_none_starts_uniform() {
        let r = Region {
            gains: vec![0.01, 0.1],
            spreads: vec![0.0, PI],
            late: vec![vec![0.95, 0.3], vec![0.2, 0.1]],
            seeds: vec![1],
            seconds: 20.0,
        };
        assert_eq!(r.holding(), vec![(0.01, 0.0)]);
        let md = r.markdown("figures/where-consensus.png");
        assert!(md.contains("| 0.01 | **0.95** | 0.30 |"), "{md}");
        assert!(md.contains("It holds only at K = 0.01, s = 0.00"), "{md}");
        assert!(md.contains("never holds from uniform initial headings"), "{md}");
        let none = Region { late: vec![vec![0.5, 0.3], vec![0.2, 0.1]], ..r };
        assert!(none.markdown("f.png").contains("It holds nowhere in the range tried."));
    }
}
