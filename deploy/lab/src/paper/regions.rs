//! "Where the claims hold": the claims that fail at the paper's set-up, swept in process over the
//! parameters they plausibly depend on, at the paper's N = 20 and density unless N is swept:
//! - directional consensus (the first criterion of `sim1.directional-consensus`, late
//!   polarisation ≥ 0.8) over the pursuit gain K × the spread of the initial headings around one
//!   heading, and over the dwell bound N̄ₐ × the speed;
//! - bounded states (`sim1.bounded-states`, `compare.stmr-cohesion`: the swarm ends within twice
//!   its initial radius) over K × N at constant density;
//! - Vicsek's convergence (`connectivity2.vicsek-cs-converge`) over its radius R and gain, whose
//!   values the paper does not give;
//! - the Turtlebot claims over the gains the paper calls arbitrary: pursuit convergence over K,
//!   camouflage without contact over K_mc, each × the trials' sensing latency.
//!
//! The README's sweeps (`stmr sweep`) go further: sensing noise and N up to 1,000.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use stmr_monitor::plot::{HeatMap, heat_map};

use super::PaperError;
use super::verdicts::GROUP_LINK;
use stmr_config::cli as scenarios;
use stmr_proto::Pose;
use stmr_run::sim::Simulation;
use stmr_run::sweep::{Measures, run_one, stats};

use super::measure::{mean_pairwise_distance, min_pairwise_distance};
use super::setups::{TRIAL_HEADING_NOISE, TRIAL_POSITION_NOISE};

/// Polarisation at or above this is directional consensus (the first criterion).
pub const CONSENSUS: f64 = 0.8;
/// Two simulated Turtlebots this close touch (2ρ = 0.2 m, within a micrometre).
const TOUCHING: f64 = 0.2 + 1e-6;
/// Final over initial RMS radius at or below this is a bounded swarm.
pub const BOUNDED: f64 = 2.0;

/// What a cell is judged by: the claim holds where the measure is at least, or at most, a level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Holds {
    AtLeast(f64),
    AtMost(f64),
    /// Strictly below.
    Below(f64),
}

impl Holds {
    fn test(self, x: f64) -> bool {
        match self {
            Self::AtLeast(l) => x >= l,
            Self::AtMost(l) => x <= l,
            Self::Below(l) => x < l,
        }
    }

    fn words(self) -> String {
        match self {
            Self::AtLeast(l) => format!("≥ {l}"),
            Self::AtMost(l) => format!("≤ {l}"),
            Self::Below(l) => format!("< {l}"),
        }
    }
}

/// One axis of a grid: the scenario overrides of each value.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// As in the table's corner and on the figure.
    pub label: String,
    pub values: Vec<f64>,
    /// Decimals of the values in the table.
    pub decimals: usize,
}

/// One sweep of a scenario and its outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// File stem of the figure (`where-consensus`, …).
    pub stem: &'static str,
    /// The claims it is about.
    pub claims: &'static str,
    /// The scenario swept.
    pub scenario: &'static str,
    /// The sentence that introduces it.
    pub intro: String,
    /// The measure in each cell, in words.
    pub measure: &'static str,
    pub holds: Holds,
    /// Columns and rows.
    pub x: Axis,
    pub y: Axis,
    /// `cells[row][column]`: the measure averaged over the seeds.
    pub cells: Vec<Vec<f64>>,
    pub seeds: Vec<u64>,
    pub seconds: f64,
    /// A column of `x` whose value is the paper's own (e.g. uniform headings), for a remark
    /// when the claim never holds there.
    pub paper_column: Option<(usize, &'static str)>,
}

/// What a cell measures: a measure of `stmr sweep`'s, or one of the poses of every tick.
#[derive(Clone, Copy)]
enum Of {
    Sweep(fn(&Measures) -> f64),
    Poses(fn(&[Vec<Pose>]) -> f64),
}

/// Where a cell's seed goes: the scenario's seed (initial conditions), or the sensing noise's
/// (the Turtlebot trials keep one set of initial conditions).
#[derive(Clone, Copy, PartialEq)]
enum Seed {
    Scenario,
    Sensing,
}

/// How one sweep is set up: its axes, and the overrides of a cell.
struct Plan {
    stem: &'static str,
    claims: &'static str,
    scenario: &'static str,
    /// The regions' run length replaces the scenario's (`false`: the scenario's own).
    shorten: bool,
    seed: Seed,
    intro: &'static str,
    measure: &'static str,
    holds: Holds,
    x: Axis,
    y: Axis,
    of: Of,
    overrides: fn(f64, f64) -> Vec<String>,
    paper_column: Option<(usize, &'static str)>,
}

fn axis(label: &str, values: Vec<f64>, decimals: usize) -> Axis {
    Axis { label: label.to_owned(), values, decimals }
}

fn plans(quick: bool) -> Vec<Plan> {
    let pick = |q: Vec<f64>, full: Vec<f64>| if quick { q } else { full };
    let spreads = pick(vec![0.0, 1.0, PI], vec![0.0, 0.5, 1.0, 2.0, PI]);
    let uniform = spreads.len() - 1;
    // The Turtlebot trials' latencies (50–150 ms).
    let latency = axis("sensing latency (s)", pick(vec![0.05, 0.15], vec![0.05, 0.1, 0.15]), 2);
    vec![
        Plan {
            stem: "where-consensus",
            scenario: "paper-sim-20",
            shorten: true,
            seed: Seed::Scenario,
            claims: "`sim1.directional-consensus` (first criterion)",
            intro: "Directional consensus (late polarisation ≥ 0.8) over the pursuit gain K and the initial headings' spread: uniform within ±s of one heading (s = π: uniform, as in the paper).",
            measure: "late polarisation",
            holds: Holds::AtLeast(CONSENSUS),
            x: axis("initial heading spread s (rad)", spreads, 2),
            y: axis("pursuit gain K", pick(vec![0.01, 0.1, 1.0], vec![0.01, 0.03, 0.1, 0.3, 1.0]), 2),
            of: Of::Sweep(|m| m.late_polarisation),
            overrides: |s, k| {
                vec![
                    format!("controller.gain={k}"),
                    "initial.headings=\"spread\"".to_owned(),
                    format!("initial.spread={s}"),
                ]
            },
            paper_column: Some((uniform, "uniform initial headings")),
        },
        Plan {
            stem: "where-consensus-dwell",
            scenario: "paper-sim-20",
            shorten: true,
            seed: Seed::Scenario,
            claims: "`sim1.directional-consensus` (first criterion)",
            intro: "Directional consensus (late polarisation ≥ 0.8) over the dwell bound N̄ₐ (the average dwell time the gate enforces; the paper's is 3.29 s) and the forward speed.",
            measure: "late polarisation",
            holds: Holds::AtLeast(CONSENSUS),
            x: axis("speed v (m/s)", pick(vec![0.1], vec![0.05, 0.1, 0.2]), 2),
            y: axis("dwell bound N̄ₐ (s)", pick(vec![0.5, 3.0], vec![0.5, 1.5, 3.0, 6.0]), 1),
            of: Of::Sweep(|m| m.late_polarisation),
            overrides: |v, na| vec![format!("speed={v}"), format!("dwell.na={na}")],
            paper_column: None,
        },
        Plan {
            stem: "where-bounded",
            scenario: "paper-sim-20",
            shorten: true,
            seed: Seed::Scenario,
            claims: "`sim1.bounded-states`, `compare.stmr-cohesion`",
            intro: "Bounded states (the swarm ends within twice its initial radius: final over initial RMS distance from the centroid ≤ 2) over the pursuit gain K and the swarm size N, at the density of 20 agents in the paper's 3 m square (side 3·√(N/20) m).",
            measure: "final / initial RMS radius",
            holds: Holds::AtMost(BOUNDED),
            x: axis("agents N", pick(vec![20.0, 50.0], vec![20.0, 50.0, 100.0]), 0),
            y: axis("pursuit gain K", pick(vec![0.1, 1.0], vec![0.03, 0.1, 0.3, 1.0]), 2),
            of: Of::Sweep(|m| m.cohesion),
            overrides: |n, k| {
                vec![
                    format!("agents={n}"),
                    format!("initial.side={}", 3.0 * (n / 20.0).sqrt()),
                    format!("controller.gain={k}"),
                ]
            },
            paper_column: Some((0, "the paper's N = 20")),
        },
        Plan {
            stem: "where-vicsek",
            claims: "`connectivity2.vicsek-cs-converge` (Vicsek)",
            scenario: "connectivity-50",
            shorten: false,
            seed: Seed::Scenario,
            intro: "Vicsek's convergence (final polarisation ≥ 0.95) over its interaction radius R and gain K_v, which the paper does not give (ours: R = 1 m, K_v = 1 /s), on the connectivity set-up (N = 50 in a 3 m square).",
            measure: "final polarisation",
            holds: Holds::AtLeast(0.95),
            x: axis("radius R (m)", pick(vec![1.0, 4.0], vec![0.5, 1.0, 2.0, 4.0]), 1),
            y: axis("gain K_v (1/s)", pick(vec![1.0], vec![0.3, 1.0, 3.0]), 1),
            of: Of::Sweep(|m| m.final_polarisation),
            overrides: |r, k| {
                vec![
                    "controller.kind=\"vicsek\"".to_owned(),
                    format!("controller.radius={r}"),
                    format!("controller.gain={k}"),
                ]
            },
            paper_column: None,
        },
        Plan {
            stem: "where-turtlebot-pursuit",
            claims: "`turtlebot.pursuit-converges`",
            scenario: "turtlebot-5",
            shorten: false,
            seed: Seed::Sensing,
            intro: "Pure-pursuit convergence of the simulated Turtlebots (final / initial mean pairwise distance < 1) over the gain K, which the paper calls arbitrary (ours: 0.1, the simulations'), and the sensing latency of the trials (noise 2 cm / 0.03 rad), from the trials' one set of initial conditions.",
            measure: "final / initial mean pairwise distance",
            holds: Holds::Below(1.0),
            x: latency.clone(),
            y: axis("pursuit gain K", pick(vec![0.1, 1.0], vec![0.1, 0.3, 1.0, 3.0]), 1),
            of: Of::Poses(|poses| {
                let at = |k: usize| {
                    poses.get(k).map(|ps| ps.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>()).unwrap_or_default()
                };
                mean_pairwise_distance(&at(poses.len().saturating_sub(1))) / mean_pairwise_distance(&at(0)).max(1e-9)
            }),
            overrides: |latency, k| trial("stmr-pursuit", k, latency),
            paper_column: None,
        },
        Plan {
            stem: "where-turtlebot-camouflage",
            claims: "`turtlebot.camouflage-no-collision`",
            scenario: "turtlebot-5",
            shorten: false,
            seed: Seed::Sensing,
            intro: "Motion camouflage without contact (no two simulated Turtlebots closer than the 0.2 m footprint at any tick) over the gain K_mc, which the paper calls arbitrary (ours: 10), and the sensing latency of the trials.",
            measure: "fraction of trials with contact",
            holds: Holds::AtMost(0.0),
            x: latency.clone(),
            y: axis("camouflage gain K_mc", pick(vec![3.0, 10.0], vec![1.0, 3.0, 10.0, 30.0]), 0),
            of: Of::Poses(|poses| {
                let closest = poses
                    .iter()
                    .map(|ps| min_pairwise_distance(&ps.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>()))
                    .fold(f64::INFINITY, f64::min);
                // In contact the model holds two robots exactly 2ρ apart.
                f64::from(u8::from(closest <= TOUCHING))
            }),
            overrides: |latency, k| trial("stmr-camouflage", k, latency),
            paper_column: None,
        },
    ]
}

/// A Turtlebot trial's overrides: controller `kind` with gain `k`, the trials' sensing noise,
/// `latency` late.
fn trial(kind: &str, k: f64, latency: f64) -> Vec<String> {
    vec![
        format!("controller.kind=\"{kind}\""),
        format!("controller.gain={k}"),
        format!("sensing.position_noise={TRIAL_POSITION_NOISE}"),
        format!("sensing.heading_noise={TRIAL_HEADING_NOISE}"),
        format!("sensing.latency={latency}"),
    ]
}

/// Every tick's poses of an in-process run of `scenario`.
fn run_poses(scenario: &stmr_config::Scenario) -> Result<Vec<Vec<Pose>>, stmr_run::simulate::RunError> {
    let mut poses = Vec::new();
    Simulation::new(scenario).run(|view| -> Result<(), stmr_run::simulate::RunError> {
        poses.push(view.frame.poses.clone());
        Ok(())
    })?;
    Ok(poses)
}

/// Run every sweep (the quick suite: coarser grids, one seed, 20 s runs).
///
/// # Errors
/// A run failed.
pub fn regions(quick: bool, mut progress: impl FnMut(&str)) -> Result<Vec<Region>, PaperError> {
    let (seeds, seconds): (Vec<u64>, f64) = if quick { (vec![1], 20.0) } else { (vec![1, 2, 3], 100.0) };
    let mut out = Vec::new();
    for plan in plans(quick) {
        let mut cells = Vec::new();
        let mut ran = seconds;
        for &y in &plan.y.values {
            let mut row = Vec::new();
            for &x in &plan.x.values {
                progress(&format!("where the claims hold: {} = {y}, {} = {x}", plan.y.label, plan.x.label));
                let mut overrides = (plan.overrides)(x, y);
                if plan.shorten {
                    overrides.push(format!("duration={seconds}"));
                }
                let mut values = Vec::new();
                for &seed in &seeds {
                    let scenario = match plan.seed {
                        Seed::Scenario => scenarios::load(Some(plan.scenario), &overrides, Some(seed))?,
                        Seed::Sensing => {
                            let mut o = overrides.clone();
                            o.push(format!("sensing.seed={seed}"));
                            scenarios::load(Some(plan.scenario), &o, None)?
                        }
                    };
                    ran = scenario.duration;
                    values.push(match plan.of {
                        Of::Sweep(of) => of(&run_one(&scenario, None, GROUP_LINK)?),
                        Of::Poses(of) => of(&run_poses(&scenario)?),
                    });
                }
                row.push(stats(&values).0);
            }
            cells.push(row);
        }
        out.push(Region {
            stem: plan.stem,
            claims: plan.claims,
            scenario: plan.scenario,
            intro: plan.intro.to_owned(),
            measure: plan.measure,
            holds: plan.holds,
            x: plan.x,
            y: plan.y,
            cells,
            seeds: seeds.clone(),
            seconds: ran,
            paper_column: plan.paper_column,
        });
    }
    Ok(out)
}

/// The section of `claims.md` and `paper.md`: every region, each with its figure
/// (`figures/<stem>.png`).
#[must_use]
pub fn markdown(regions: &[Region]) -> String {
    let mut md = String::from("\n## Where the claims hold\n\n");
    md.push_str("The claims that fail at the paper's set-up, swept over what they plausibly depend on, each cell averaged over the seeds (initial conditions; for the Turtlebots, whose trials share one set of initial conditions, the sensing noise).\n");
    for r in regions {
        md.push_str(&r.markdown(&format!("figures/{}.png", r.stem)));
    }
    md
}

impl Region {
    /// The (x, y) cells where the claim holds.
    #[must_use]
    pub fn holding(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for (y, row) in self.y.values.iter().zip(&self.cells) {
            for (x, v) in self.x.values.iter().zip(row) {
                if self.holds.test(*v) {
                    out.push((*x, *y));
                }
            }
        }
        out
    }

    /// This region's part of the section.
    #[must_use]
    pub fn markdown(&self, figure: &str) -> String {
        let mut md = String::new();
        let _ = writeln!(
            md,
            "\n### {}\n\n{} `{}`, {} s runs, seeds {:?}; each cell is the {}.\n",
            self.claims, self.intro, self.scenario, self.seconds, self.seeds, self.measure
        );
        let (xd, yd) = (self.x.decimals, self.y.decimals);
        let _ = write!(md, "| {} \\ {} |", self.y.label, self.x.label);
        for x in &self.x.values {
            let _ = write!(md, " {x:.xd$} |");
        }
        md.push_str("\n|---|");
        md.push_str(&"---|".repeat(self.x.values.len()));
        md.push('\n');
        for (y, row) in self.y.values.iter().zip(&self.cells) {
            let _ = write!(md, "| {y:.yd$} |");
            for v in row {
                let mark = if self.holds.test(*v) { " **" } else { " " };
                let _ = write!(md, "{mark}{v:.2}{} |", mark.trim());
            }
            md.push('\n');
        }
        let holding = self.holding();
        md.push('\n');
        let total = self.x.values.len() * self.y.values.len();
        if holding.is_empty() {
            let _ = writeln!(md, "It holds nowhere in the range tried ({} {}).", self.measure, self.holds.words());
        } else if holding.len() == total {
            let _ = writeln!(md, "It holds everywhere in the range tried ({} {}).", self.measure, self.holds.words());
        } else {
            let cells: Vec<String> = holding
                .iter()
                .map(|(x, y)| format!("{} = {y:.yd$}, {} = {x:.xd$}", self.y.label, self.x.label))
                .collect();
            let _ =
                writeln!(md, "It holds only at {} (bold: {} {}).", cells.join("; "), self.measure, self.holds.words());
            if let Some((column, name)) = self.paper_column
                && let Some(&at) = self.x.values.get(column)
                && holding.iter().all(|(x, _)| (*x - at).abs() > 1e-12)
            {
                let _ = writeln!(md, "It never holds with {name} ({} = {at:.xd$}).", self.x.label);
            }
        }
        let _ = writeln!(md, "\n![{} over {} × {}]({figure})", self.measure, self.y.label, self.x.label);
        md
    }

    /// The heat map, as `dir/<stem>.{png,svg}`; returns the PNG's path.
    ///
    /// # Errors
    /// The figure could not be drawn.
    pub fn figure(&self, dir: &Path) -> Result<PathBuf, PaperError> {
        let png = dir.join(format!("{}.png", self.stem));
        let (xd, yd) = (self.x.decimals, self.y.decimals);
        // Polarisation and fractions live in [0, 1]; the other measures have no fixed range.
        let range = ["polarisation", "fraction"].iter().any(|m| self.measure.contains(m)).then_some((0.0, 1.0));
        let map = HeatMap {
            title: format!("{} ({}: {})", self.measure, self.holds.words(), self.claims.replace('`', "")),
            x_label: self.x.label.clone(),
            y_label: self.y.label.clone(),
            xs: self.x.values.iter().map(|x| format!("{x:.xd$}")).collect(),
            ys: self.y.values.iter().map(|y| format!("{y:.yd$}")).collect(),
            values: self.cells.clone(),
            range,
        };
        heat_map(&map, &png, &dir.join(format!("{}.svg", self.stem)))?;
        Ok(png)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn region(cells: Vec<Vec<f64>>, holds: Holds) -> Region {
        Region {
            stem: "where-x",
            claims: "`c`",
            scenario: "paper-sim-20",
            intro: "Swept.".to_owned(),
            measure: "late polarisation",
            holds,
            x: axis("spread s (rad)", vec![0.0, PI], 2),
            y: axis("K", vec![0.01, 0.1], 2),
            cells,
            seeds: vec![1],
            seconds: 20.0,
            paper_column: Some((1, "uniform initial headings")),
        }
    }

    #[test]
    fn the_section_names_the_cells_that_hold_and_says_when_none_is_at_the_papers_value() {
        let r = region(vec![vec![0.95, 0.3], vec![0.2, 0.1]], Holds::AtLeast(0.8));
        assert_eq!(r.holding(), vec![(0.0, 0.01)]);
        let md = r.markdown("figures/where-x.png");
        assert!(md.contains("| K \\ spread s (rad) | 0.00 | 3.14 |"), "{md}");
        assert!(md.contains("| 0.01 | **0.95** | 0.30 |"), "{md}");
        assert!(md.contains("It holds only at K = 0.01, spread s (rad) = 0.00"), "{md}");
        assert!(md.contains("It never holds with uniform initial headings (spread s (rad) = 3.14)"), "{md}");
        assert!(md.contains("![late polarisation over K × spread s (rad)](figures/where-x.png)"), "{md}");
        let none = region(vec![vec![0.5, 0.3], vec![0.2, 0.1]], Holds::AtLeast(0.8));
        assert!(none.markdown("f.png").contains("It holds nowhere in the range tried (late polarisation ≥ 0.8)."));
        // An upper bound: the cells at or below it hold, and one of them is at the paper's value.
        let below = region(vec![vec![2.5, 1.5], vec![2.0, 3.0]], Holds::AtMost(2.0));
        assert_eq!(below.holding(), vec![(PI, 0.01), (0.0, 0.1)]);
        assert!(!below.markdown("f.png").contains("never holds"));
        let all = region(vec![vec![1.0, 1.5], vec![2.0, 0.5]], Holds::AtMost(2.0));
        assert!(all.markdown("f.png").contains("It holds everywhere in the range tried (late polarisation ≤ 2)."));
    }

    #[test]
    fn every_sweep_sets_keys_a_scenario_accepts() {
        for quick in [true, false] {
            for plan in plans(quick) {
                for &x in &plan.x.values {
                    for &y in &plan.y.values {
                        let mut o = (plan.overrides)(x, y);
                        o.push("duration=1".to_owned());
                        let s = scenarios::load(Some(plan.scenario), &o, Some(1));
                        assert!(s.is_ok(), "{}: {o:?}: {:?}", plan.stem, s.err());
                    }
                }
            }
        }
    }
}
