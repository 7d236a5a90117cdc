//! The paper's set-ups (SPEC §7) as scenarios built from the shipped scenario files.

use stmr_config::scenario::{Controller, ControllerKind, FlowForm, Initial, InitialKind, InitialPose, Override};
use stmr_config::{Scenario, ScenarioError};

use stmr_config::cli::{self as scenarios, LoadError};

/// The four controllers of the comparison study, in the order of the paper's legends.
pub const COMPARED: [ControllerKind; 4] =
    [ControllerKind::StmrPursuit, ControllerKind::MaWfi, ControllerKind::Vicsek, ControllerKind::CuckerSmale];

/// How a controller is named in figures and claims (declared with the kind in `stmr-config`).
#[must_use]
pub fn label(kind: ControllerKind) -> &'static str {
    kind.label()
}

/// The sensing of the simulated Turtlebot trials: trial r (0-based) sees its neighbours through
/// Gaussian noise of 2 cm in position and 0.03 rad in heading, 50, 100 or 150 ms late (cycling
/// with r), from noise stream r + 1. A 20 fps camera and on-board flow computation give delays of
/// this order.
pub const TRIAL_POSITION_NOISE: f64 = 0.02;
pub const TRIAL_HEADING_NOISE: f64 = 0.03;

#[must_use]
pub fn trial_latency(trial: u64) -> f64 {
    0.05 * (1 + trial % 3) as f64
}

/// Gains of the bi-agent runs (paper Sec. "Bi-agent stability"): the stable side K > 0 (with
/// the simulations' K = 0.1) and the unstable side K < 0.
pub const BI_AGENT_GAINS: [f64; 5] = [0.05, 0.1, 1.0, -0.05, -0.1];
/// Initial errors of the bi-agent runs, γ_a = γ_b (rad): small, so the linearisation applies.
pub const BI_AGENT_OFFSET: f64 = 0.02;
/// Their initial range (m): α = v/r = 0.1 /s at the paper's 0.1 m/s.
pub const BI_AGENT_RANGE: f64 = 1.0;

/// The dwell bounds of the ε / μ(k) trade-off: (μ, ε) with λ = 1, N̄ₐ = ln μ / (λ − ε) from
/// 0.99 s to 23 s (the paper's (10, 0.3) gives 3.29 s).
pub const TRADE_OFF: [(f64, f64); 5] = [(2.0, 0.3), (10.0, 0.1), (10.0, 0.3), (10.0, 0.6), (10.0, 0.9)];

/// The suite's sizes: the full one for people, `--quick` for the tests.
#[derive(Debug, Clone, Copy)]
pub struct Suite {
    pub quick: bool,
}

impl Suite {
    /// The initial conditions of Figs. sim1a–c (seeds).
    #[must_use]
    pub fn seeds(self) -> Vec<u64> {
        if self.quick { vec![1, 2] } else { (1..=6).collect() }
    }

    /// Seed and agent of Fig. simexp2 ("the fifth agent of the bottom-centre axes").
    #[must_use]
    pub fn simexp2(self) -> (u64, u32) {
        (if self.quick { 1 } else { 5 }, 4)
    }

    /// Trials per Turtlebot case.
    #[must_use]
    pub fn trials(self) -> u64 {
        if self.quick { 4 } else { 15 }
    }

    /// Swarm sizes of the scalability runs, at the density of `paper-sim-20`.
    #[must_use]
    pub fn sizes(self) -> Vec<u32> {
        if self.quick { vec![20, 100] } else { vec![20, 100, 1000] }
    }

    /// Seeds of the scalability runs.
    #[must_use]
    pub fn sweep_seeds(self) -> Vec<u64> {
        if self.quick { vec![1] } else { vec![1, 2] }
    }

    /// The bi-agent system of the stability analysis: agent 0 (a) pursues agent 1 (b) with gain
    /// `k`; b drives straight (K_b = 0). They start [`BI_AGENT_RANGE`] apart with
    /// γ_a = γ_b = [`BI_AGENT_OFFSET`], long enough for the linearised error to shrink or grow
    /// tenfold (1.5× and 2× that time).
    pub fn bi_agent(self, k: f64) -> Result<Scenario, LoadError> {
        let mut s = scenarios::load(Some("paper-sim-20"), &[], Some(1))?;
        let e = BI_AGENT_OFFSET;
        s.agents = 2;
        s.initial = Initial {
            kind: InitialKind::Poses,
            poses: vec![
                InitialPose { x: 0.0, y: 0.0, theta: -e, v: None },
                InitialPose { x: BI_AGENT_RANGE, y: 0.0, theta: e, v: None },
            ],
            ..Initial::default()
        };
        s.controller = Controller { kind: ControllerKind::StmrPursuit, gain: Some(k), ..Controller::default() };
        s.overrides = vec![Override {
            agents: vec![1],
            controller: Controller { kind: ControllerKind::None, ..Controller::default() },
        }];
        let rate = super::measure::bi_agent_rate(s.speed / BI_AGENT_RANGE, k);
        let tenfold = std::f64::consts::LN_10 / rate.abs();
        s.duration = (if rate < 0.0 { 1.5 } else { 2.0 } * tenfold).ceil();
        s.name = format!("bi-agent-K{k}");
        finish(s, "paper-sim-20")
    }

    /// [`Self::sim1`] with the dwell bound of `mu` and `epsilon` (λ = 1).
    pub fn trade_off(self, seed: u64, mu: f64, epsilon: f64) -> Result<Scenario, LoadError> {
        let mut s = self.sim1(seed, true)?;
        s.dwell.mu = mu;
        s.dwell.epsilon = epsilon;
        // Resolved from the file's μ and ε: derive it again from these.
        s.dwell.na = None;
        s.name = format!("paper-sim-20-mu{mu}-eps{epsilon}");
        finish(s, "paper-sim-20")
    }

    /// [`Self::sim1`] with `n` agents at its density (side 3·√(n/20) m).
    pub fn scaled(self, seed: u64, n: u32) -> Result<Scenario, LoadError> {
        let mut s = self.sim1(seed, true)?;
        s.agents = n;
        s.initial.side = 3.0 * (f64::from(n) / 20.0).sqrt();
        s.name = format!("paper-sim-{n}");
        finish(s, "paper-sim-20")
    }

    /// `--set` overrides that shorten the long runs in the quick suite.
    fn shorten(self) -> Vec<String> {
        if self.quick { vec!["duration=20.0".to_owned()] } else { Vec::new() }
    }

    /// Figs. sim1a/b (dwell on) and sim1c (`dwell = false`): N = 20, seed `seed`.
    pub fn sim1(self, seed: u64, dwell: bool) -> Result<Scenario, LoadError> {
        let name = if dwell { "paper-sim-20" } else { "paper-sim-20-nodwell" };
        scenarios::load(Some(name), &self.shorten(), Some(seed))
    }

    /// [`Self::sim1`] with the flow of Eq. 2 as printed (`render.flow = "printed"`).
    pub fn sim1_printed(self, seed: u64, dwell: bool) -> Result<Scenario, LoadError> {
        let mut s = self.sim1(seed, dwell)?;
        s.render.flow = FlowForm::Printed;
        s.name = format!("{}-printed", s.name);
        let source = s.name.clone();
        finish(s, &source)
    }

    /// Fig. comp_a: agent 0 under `kind` with its heading offset, inside the non-reactive ring.
    pub fn comp_a(self, kind: ControllerKind) -> Result<Scenario, LoadError> {
        let mut s = scenarios::load(Some("paper-comp-a"), &self.shorten(), None)?;
        for o in &mut s.overrides {
            o.controller = Controller { kind, ..Controller::default() };
        }
        s.name = format!("paper-comp-a-{}", kind.name());
        finish(s, "paper-comp-a")
    }

    /// Fig. compare: the same initial conditions, every agent under `kind`.
    pub fn compare(self, kind: ControllerKind) -> Result<Scenario, LoadError> {
        let mut s = scenarios::load(Some("paper-comp-a"), &self.shorten(), None)?;
        s.overrides.clear();
        s.controller = Controller { kind, ..Controller::default() };
        // "The C-S agents have varying initial velocity": speeds from ½ to 3⁄2 of the others',
        // in id order (the other laws drive at constant speed).
        if kind == ControllerKind::CuckerSmale {
            let last = s.initial.poses.len().saturating_sub(1).max(1) as f64;
            for (k, p) in s.initial.poses.iter_mut().enumerate() {
                p.v = Some(s.speed * (0.5 + k as f64 / last));
            }
        }
        s.name = format!("paper-compare-{}", kind.name());
        finish(s, "paper-comp-a")
    }

    /// Figs. connectivity / connectivity2: N = 50 under `kind`.
    pub fn connectivity(self, kind: ControllerKind) -> Result<Scenario, LoadError> {
        let mut s = scenarios::load(Some("connectivity-50"), &self.shorten(), None)?;
        s.controller = Controller { kind, ..Controller::default() };
        s.name = format!("connectivity-50-{}", kind.name());
        finish(s, "connectivity-50")
    }

    /// The Turtlebot experiment simulated: 5 agents, pursuit or camouflage, trial `trial` with
    /// its own sensing noise and latency, the same initial conditions in every trial.
    pub fn turtlebot(self, kind: ControllerKind, trial: u64) -> Result<Scenario, LoadError> {
        let mut s = scenarios::load(Some("turtlebot-5"), &[], None)?;
        s.controller = Controller { kind, ..Controller::default() };
        s.sensing.position_noise = TRIAL_POSITION_NOISE;
        s.sensing.heading_noise = TRIAL_HEADING_NOISE;
        s.sensing.latency = trial_latency(trial);
        s.sensing.seed = Some(trial + 1);
        s.name = format!("turtlebot-5-{}-trial{}", kind.name(), trial + 1);
        finish(s, "turtlebot-5")
    }

    /// The Turtlebot experiment simulated with camera perception, as on the robots: each agent
    /// measures flow on its rendered 640-pixel line at 20 fps with Farnebäck (`[camera]`'s
    /// defaults), trial `trial` with its own camera noise stream (seed r + 1) and the same
    /// sensing noise and latency as the analytic trial r, so the two are comparable; the same
    /// initial conditions in every trial.
    pub fn turtlebot_camera(self, kind: ControllerKind, trial: u64) -> Result<Scenario, LoadError> {
        let mut s = self.turtlebot(kind, trial)?;
        s.render.flow = FlowForm::Image;
        s.camera.seed = Some(trial + 1);
        s.name = format!("turtlebot-5-camera-{}-trial{}", kind.name(), trial + 1);
        finish(s, "turtlebot-5")
    }
}

/// Resolve the defaults of a scenario edited in code and validate it again.
fn finish(mut s: Scenario, source: &str) -> Result<Scenario, LoadError> {
    let checked = s.check();
    s.resolve();
    checked.map_err(|e| {
        LoadError::Invalid(ScenarioError {
            file: format!("{source} (as edited by stmr paper)"),
            line: None,
            field: Some(e.field.to_owned()),
            message: e.reason,
        })
    })?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_ups_state_the_papers_parameters() {
        let full = Suite { quick: false };
        assert_eq!(full.seeds(), vec![1, 2, 3, 4, 5, 6]);
        assert_eq!(full.trials(), 15);
        let s = full.sim1(3, false).unwrap();
        assert_eq!((s.agents, s.seed, s.duration, s.dwell.enabled), (20, 3, 50.0, false));
        let a = full.comp_a(ControllerKind::Vicsek).unwrap();
        assert_eq!(a.controller_of(0).kind, ControllerKind::Vicsek);
        assert_eq!(a.controller_of(0).gain(), ControllerKind::Vicsek.default_gain());
        assert!((1..17).all(|i| a.controller_of(i).kind == ControllerKind::None));
        assert_eq!(a.initial.poses[0].theta, 0.4);
        assert!(a.initial.poses[1..].iter().all(|p| p.theta == 0.0 && (p.x.hypot(p.y) - 0.6).abs() < 1e-6));
        let c = full.compare(ControllerKind::MaWfi).unwrap();
        assert!((0..17).all(|i| c.controller_of(i).kind == ControllerKind::MaWfi));
        assert_eq!(c.initial, a.initial);
        // Cucker–Smale's agents start at varying speeds, ½ to 3⁄2 of the scenario's.
        let cs = full.compare(ControllerKind::CuckerSmale).unwrap();
        let speeds: Vec<f64> = cs.initial.poses.iter().map(|p| p.v.unwrap()).collect();
        assert_eq!((speeds[0], speeds[16]), (0.5 * cs.speed, 1.5 * cs.speed));
        assert!(speeds.windows(2).all(|w| w[1] > w[0]));
        let k = full.connectivity(ControllerKind::CuckerSmale).unwrap();
        assert_eq!((k.agents, k.controller.gain()), (50, ControllerKind::CuckerSmale.default_gain()));
        let t = full.turtlebot(ControllerKind::StmrCamouflage, 4).unwrap();
        assert_eq!((t.agents, t.speed, t.duration, t.seed), (5, 0.11, 15.0, 1));
        assert_eq!(t.controller.gain(), ControllerKind::StmrCamouflage.default_gain());
        assert_eq!((t.sensing.latency, t.sensing.seed), (0.1, Some(5)));
        // Robots that start apart and cannot overlap, in the paper's arena.
        assert!(t.contact.enabled && t.initial.min_separation >= 0.5 && t.contact.arena_width > 2.4);
        let camera = full.turtlebot_camera(ControllerKind::StmrCamouflage, 4).unwrap();
        assert_eq!(
            (camera.sensing.clone(), camera.initial.clone(), camera.contact.clone()),
            (t.sensing, t.initial, t.contact)
        );
        // The trade-off's dwell bounds are N̄ₐ = ln μ / (λ − ε) of each pair.
        for (mu, eps) in TRADE_OFF {
            let d = full.trade_off(2, mu, eps).unwrap().dwell;
            assert!((d.average_dwell_time() - mu.ln() / (1.0 - eps)).abs() < 1e-12, "{d:?}");
        }
        let big = full.scaled(1, 1000).unwrap();
        assert_eq!(big.agents, 1000);
        assert!((big.initial.side - 3.0 * 50f64.sqrt()).abs() < 1e-12);
        // The bi-agent runs: a pursues b, which drives straight; γ_a = γ_b = 0.02 rad.
        let b = full.bi_agent(-0.1).unwrap();
        assert_eq!((b.agents, b.controller_of(0).gain(), b.controller_of(1).kind), (2, -0.1, ControllerKind::None));
        let quick = Suite { quick: true };
        assert_eq!(quick.sim1(1, true).unwrap().duration, 20.0);
        assert_eq!(quick.turtlebot(ControllerKind::StmrPursuit, 0).unwrap().duration, 15.0);
    }
}
