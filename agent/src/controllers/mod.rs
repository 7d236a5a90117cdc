//! The controllers, one file each, behind one small trait ([`ControlLaw`]).
//!
//! A controller is built once per agent from its `[controller]` section and the scenario
//! ([`build`], the one place a [`ControllerKind`] is tied to its law), then asked every tick for
//! a command: it sees its own pose, the frame, dt, the time since its last decision, its noise
//! stream and, on demand, the rendered panorama ([`Tick`]); it answers (v, ω) before saturation,
//! its attention edges and, for the STMR kinds, an STMD report ([`Steer`]).
//!
//! Adding a controller: a line in `controller_kinds!` (`proto/config/src/scenario.rs`: its name,
//! default gain and label), a file here implementing [`ControlLaw`] with its tests, and its
//! `mod` line and arm in [`build`] (the compiler asks for the arm).

mod cucker_smale;
mod ma_wfi;
mod none;
mod stmr;
mod stmr_camouflage;
mod stmr_pursuit;
mod vicsek;

use std::fmt;

use rand_chacha::ChaCha8Rng;
use stmr_config::Scenario;
use stmr_config::scenario::{Controller, ControllerKind};
use stmr_proto::{AgentId, AttentionEdge, Pose, PoseFrame, StmdReport};

use crate::dwell::DwellGate;
use crate::perception::camera::Eye;
use crate::perception::{Panorama, Sample, Scene, stmd};

pub use cucker_smale::{CuckerSmale, cucker_smale, reach_velocity};
pub use ma_wfi::{MaWfi, wfi_a1, wfi_shares};
pub use none::NonReactive;
pub use stmr::{Stmr, TargetLaw, TargetView};
pub use stmr_camouflage::Camouflage;
pub use stmr_pursuit::Pursuit;
pub use vicsek::{Vicsek, vicsek_mean};

/// The law of `controller` (agent `scenario`'s section for it), ready for its first tick.
#[must_use]
pub fn build(controller: &Controller, scenario: &Scenario) -> Box<dyn ControlLaw> {
    let (c, s) = (controller, scenario);
    match c.kind {
        ControllerKind::StmrPursuit => Box::new(Stmr::new(Pursuit, c, s)),
        ControllerKind::StmrCamouflage => Box::new(Stmr::new(Camouflage, c, s)),
        ControllerKind::Vicsek => Box::new(Vicsek::new(c, s)),
        ControllerKind::CuckerSmale => Box::new(CuckerSmale::new(c, s)),
        ControllerKind::MaWfi => Box::new(MaWfi::new(c, s)),
        ControllerKind::None => Box::new(NonReactive),
    }
}

/// One controller: from what the agent perceives this tick to its command and attention.
///
/// Implementors derive `Clone` and `Debug` (an [`Agent`](crate::Agent) is both); their gains
/// come from the `[controller]` section at construction.
pub trait ControlLaw: fmt::Debug + Send + Sync + CloneLaw {
    /// This tick's command (before saturation) and attention.
    fn decide(&mut self, tick: &mut Tick<'_>) -> Steer;

    /// The dwell gate, for a controller that runs one.
    fn gate(&self) -> Option<&DwellGate> {
        None
    }
}

/// What a controller sees on one tick.
#[derive(Debug)]
pub struct Tick<'a> {
    /// The agent's own pose (as perceived).
    pub me: &'a Pose,
    /// Every pose of the (perceived) frame, the agent's own included.
    pub frame: &'a PoseFrame,
    /// Step length dt (s).
    pub dt: f64,
    /// Time since the previous decision (s): (ticks since)·dt, 0 on the first.
    pub elapsed: f64,
    /// The controller's noise stream, seeded from the scenario seed and the agent id
    /// (`Stream::Controller`); draw from it only when the law is noisy.
    pub rng: &'a mut ChaCha8Rng,
    panorama: &'a mut Panorama,
    /// The agent's camera, when its flow is measured on images: the panorama is then only
    /// refreshed on the ticks that take a frame.
    eye: Option<&'a mut Eye>,
    /// A grid over `frame`'s poses shared by every agent deciding on it, if the caller has one.
    scene: Option<&'a Scene>,
    rendered: bool,
    /// The STMD's winner, once asked for.
    peak: Option<Option<Sample>>,
}

/// What an agent perceives with: its retina, its camera when the flow is measured on images,
/// and the grid over the frame its caller shares, if any.
#[derive(Debug)]
pub(crate) struct Sight<'a> {
    pub(crate) panorama: &'a mut Panorama,
    pub(crate) eye: Option<&'a mut Eye>,
    pub(crate) scene: Option<&'a Scene>,
}

impl<'a> Tick<'a> {
    pub(crate) fn new(
        me: &'a Pose,
        frame: &'a PoseFrame,
        dt: f64,
        elapsed: f64,
        rng: &'a mut ChaCha8Rng,
        sight: Sight<'a>,
    ) -> Self {
        let Sight { panorama, eye, scene } = sight;
        Self { me, frame, dt, elapsed, rng, panorama, eye, scene, rendered: false, peak: None }
    }

    /// The panorama seen from `me` this tick, rendered on the first call; with a camera, the
    /// flow it measured at its last frame (taken now if this tick starts a frame period).
    pub fn panorama(&mut self) -> &Panorama {
        if !self.rendered {
            let poses = &self.frame.poses;
            match self.eye.as_deref_mut() {
                Some(eye) => {
                    if eye.due(self.frame.tick) {
                        self.panorama.render_in(self.me, poses, self.scene);
                        eye.capture(self.frame.tick, self.me, poses, self.panorama);
                    }
                }
                None => self.panorama.render_in(self.me, poses, self.scene),
            }
            self.rendered = true;
        }
        self.panorama
    }

    /// The STMD's winner this tick ([`stmd`] of the panorama's samples).
    ///
    /// Asked before [`Self::panorama`], a point-model panorama may find it without sampling
    /// every neighbour ([`Panorama::peak_in`]); its samples are then empty, and a controller
    /// takes any other neighbour's bearing and flow from its pose.
    pub fn peak(&mut self) -> Option<Sample> {
        if let Some(peak) = self.peak {
            return peak;
        }
        let peak = if self.rendered || self.eye.is_some() {
            stmd(self.panorama().samples()).copied()
        } else {
            self.rendered = true;
            self.panorama.peak_in(self.me, &self.frame.poses, self.scene)
        };
        self.peak = Some(peak);
        peak
    }
}

/// A controller's answer for one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Steer {
    /// Speed (m/s) and turn rate (rad/s), saturated by the agent at the scenario's limits.
    pub v: f64,
    pub omega: f64,
    /// Whom it attended to, and how much.
    pub edges: Vec<AttentionEdge>,
    /// What its STMD saw and the dwell gate did (STMR kinds only).
    pub stmd: Option<StmdReport>,
}

impl Steer {
    /// A command with these edges and no STMD report.
    #[must_use]
    pub fn new(v: f64, omega: f64, edges: Vec<AttentionEdge>) -> Self {
        Self { v, omega, edges, stmd: None }
    }
}

/// An edge to `neighbour` with coupling `weight` and the feedback term `term` the law took
/// from it, as a magnitude. A non-finite term (a degenerate law's, which the agent's command
/// saturation zeroes too) is reported as 0: no feedback, and a report the codec accepts.
#[must_use]
pub fn edge(neighbour: AgentId, weight: f64, term: f64) -> AttentionEdge {
    AttentionEdge { neighbour, weight, feedback: if term.is_finite() { term.abs() } else { 0.0 } }
}

/// Cloning a boxed law; implemented for every `Clone` law, nothing to write.
pub trait CloneLaw {
    fn clone_law(&self) -> Box<dyn ControlLaw>;
}

impl<T: ControlLaw + Clone + 'static> CloneLaw for T {
    fn clone_law(&self) -> Box<dyn ControlLaw> {
        Box::new(self.clone())
    }
}

impl Clone for Box<dyn ControlLaw> {
    fn clone(&self) -> Self {
        (**self).clone_law()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

    use stmr_config::Scenario;
    use stmr_config::scenario::ControllerKind;
    use stmr_proto::{Pose, PoseFrame};

    use crate::Agent;

    /// A scenario of `agents` agents under controller `kind`, with `extra` TOML appended.
    pub(crate) fn scenario(agents: u32, kind: &str, extra: &str) -> Scenario {
        let text = format!(
            "name = \"c\"\nagents = {agents}\ndt = 0.05\nduration = 1.0\nspeed = 0.1\n[controller]\nkind = \"{kind}\"\n{extra}"
        );
        Scenario::from_toml_str(&text, "c.toml").unwrap()
    }

    /// Tick `tick` of agents at `(x, y, θ)`, each moving at 0.1 m/s without turning.
    pub(crate) fn frame(tick: u64, at: &[(f64, f64, f64)]) -> PoseFrame {
        let poses = (0u32..)
            .zip(at)
            .map(|(agent, &(x, y, theta))| Pose { agent, tick, stamp: 0.0, x, y, theta, v: 0.1, omega: 0.0 })
            .collect();
        PoseFrame { tick, stamp: 0.0, poses }
    }

    #[test]
    fn every_declared_kind_is_registered_and_reports_stmd_exactly_when_it_runs_a_gate() {
        let at = [(0.0, 0.0, 0.0), (1.0, 0.3, 0.5), (-0.5, 0.8, 2.0)];
        for &kind in ControllerKind::ALL {
            let mut a = Agent::new(0, &scenario(3, kind.name(), ""));
            let d = a.decide(&frame(0, &at)).unwrap();
            assert!(d.command.v.is_finite() && d.command.omega.is_finite(), "{kind:?}");
            assert_eq!(d.attention.stmd.is_some(), a.gate().is_some(), "{kind:?}");
            // A clone carries the controller's state (gate, noise stream) along.
            let mut b = a.clone();
            assert_eq!(a.decide(&frame(1, &at)).unwrap(), b.decide(&frame(1, &at)).unwrap(), "{kind:?}");
        }
    }
}
