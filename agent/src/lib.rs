//! The STMR agent: perception (panorama, optic flow, STMD), the dwell-time gate and the control
//! laws (STMR pursuit and camouflage, and the classic models it is compared with: Vicsek,
//! Cucker–Smale, MA-WFI, non-reactive), with no I/O. [`Agent::decide`] is the whole per-tick
//! computation; the in-process simulator and the `stmr-agent` process both call it, so they
//! decide bit-identically.

pub mod control;
pub mod dwell;
pub mod perception;
#[cfg(feature = "runtime")]
pub mod runtime;
pub mod sensing;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_config::Scenario;
use stmr_config::random::{Stream, stream_seed};
use stmr_config::scenario::{Controller, ControllerKind, FlowForm, Limits, RenderModel};
use stmr_proto::{AgentId, AttentionEdge, AttentionReport, Pose, PoseFrame, StmdReport, VelocityCommand, wrap_angle};

use control::TargetView;
use dwell::DwellGate;
use perception::{Body, Panorama, point_flow, stmd, strongest_on};
use sensing::Sensor;

/// Why a frame could not be decided on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AgentError {
    #[error("frame of tick {tick} has no pose for agent {agent}")]
    MissingSelf { agent: AgentId, tick: u64 },
    #[error("frame of tick {tick} is not newer than the last decided tick {last}")]
    Stale { tick: u64, last: u64 },
}

/// One tick's output: the command for the world and the report for the monitor.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub command: VelocityCommand,
    pub attention: AttentionReport,
}

/// One agent's controller state.
#[derive(Debug, Clone)]
pub struct Agent {
    id: AgentId,
    controller: Controller,
    gain: f64,
    speed: f64,
    dt: f64,
    form: FlowForm,
    model: RenderModel,
    pixels: u32,
    limits: Limits,
    gate: DwellGate,
    panorama: Panorama,
    /// Vicsek noise, seeded from the scenario seed and the agent id.
    rng: ChaCha8Rng,
    /// Imperfect perception, when the scenario asks for it.
    sensor: Option<Sensor>,
    last_tick: Option<u64>,
}

impl Agent {
    /// Agent `id` of `scenario`.
    #[must_use]
    pub fn new(id: AgentId, scenario: &Scenario) -> Self {
        let d = &scenario.dwell;
        let controller = scenario.controller_of(id).clone();
        let stream = stream_seed(scenario.seed, Stream::Controller, id);
        Self {
            id,
            gain: controller.gain(),
            controller,
            speed: scenario.speed,
            dt: scenario.dt,
            form: scenario.render.flow,
            model: scenario.render.model,
            pixels: scenario.render.pixels,
            limits: scenario.limits.clone(),
            gate: DwellGate::new(d.enabled, d.n0, d.average_dwell_time()),
            panorama: Panorama::new(&scenario.render),
            rng: ChaCha8Rng::seed_from_u64(stream),
            sensor: Sensor::new(id, scenario),
            last_tick: None,
        }
    }

    #[must_use]
    pub fn id(&self) -> AgentId {
        self.id
    }

    /// The dwell gate's state.
    #[must_use]
    pub fn gate(&self) -> &DwellGate {
        &self.gate
    }

    /// The retina as rendered by the last decision.
    #[must_use]
    pub fn panorama(&self) -> &Panorama {
        &self.panorama
    }

    /// Decide tick `frame.tick`'s command from that tick's raw poses.
    ///
    /// The gate refills by (ticks since the last decision)·dt, so a skipped frame still counts
    /// its time and the result depends on tick numbers only, never on wall-clock stamps.
    ///
    /// With `[sensing]` in the scenario the decision is taken from the delayed, noisy frame the
    /// agent's [`Sensor`] perceives instead of `frame` itself.
    pub fn decide(&mut self, frame: &PoseFrame) -> Result<Decision, AgentError> {
        if frame.get(self.id).is_none() {
            return Err(AgentError::MissingSelf { agent: self.id, tick: frame.tick });
        }
        let elapsed = match self.last_tick {
            Some(last) if frame.tick <= last => return Err(AgentError::Stale { tick: frame.tick, last }),
            Some(last) => (frame.tick - last) as f64 * self.dt,
            None => 0.0,
        };
        self.last_tick = Some(frame.tick);
        let perceived;
        let frame = match &mut self.sensor {
            Some(sensor) => {
                perceived = sensor.perceive(frame);
                &perceived
            }
            None => frame,
        };
        let me = frame.get(self.id).ok_or(AgentError::MissingSelf { agent: self.id, tick: frame.tick })?;
        let (v, omega, edges) = match self.controller.kind {
            ControllerKind::StmrPursuit | ControllerKind::StmrCamouflage => return Ok(self.stmr(frame, me, elapsed)),
            ControllerKind::Vicsek => self.vicsek(me, &frame.poses),
            ControllerKind::CuckerSmale => self.cucker_smale(me, &frame.poses),
            ControllerKind::MaWfi => self.wfi(me, &frame.poses),
            ControllerKind::None => (me.v, me.omega, Vec::new()),
        };
        let (v, omega) = self.limits.saturate(v, omega);
        Ok(Decision {
            command: VelocityCommand { agent: self.id, tick: frame.tick, v, omega },
            attention: AttentionReport { agent: self.id, tick: frame.tick, edges, stmd: None },
        })
    }

    /// Vicsek: turn towards the (optionally noisy) circular mean heading of the neighbours within
    /// R; one attention edge per such neighbour.
    fn vicsek(&mut self, me: &Pose, poses: &[Pose]) -> (f64, f64, Vec<AttentionEdge>) {
        let (mut mean, within) = control::vicsek_mean(me, poses, self.controller.radius);
        let eta = self.controller.noise;
        if eta > 0.0 {
            mean += self.rng.random_range(-0.5 * eta..0.5 * eta);
        }
        let omega = self.gain * wrap_angle(mean - me.theta);
        (self.speed, omega, within.into_iter().map(|neighbour| AttentionEdge { neighbour, weight: 1.0 }).collect())
    }

    /// Cucker–Smale: move with the velocity one step of the alignment dynamics gives; one edge
    /// per other agent, weighted by ψ(r).
    fn cucker_smale(&self, me: &Pose, poses: &[Pose]) -> (f64, f64, Vec<AttentionEdge>) {
        let c = &self.controller;
        let (u, weights) = control::cucker_smale(me, poses, self.gain, c.sigma, c.beta, c.coupling, self.dt);
        let (v, omega) = control::reach_velocity(me.theta, u, self.dt);
        let edges = weights.into_iter().map(|(neighbour, weight)| AttentionEdge { neighbour, weight }).collect();
        (v, omega, edges)
    }

    /// MA-WFI: ω = K_w·a₁ from the whole ring; one edge per neighbour seen on it.
    fn wfi(&mut self, me: &Pose, poses: &[Pose]) -> (f64, f64, Vec<AttentionEdge>) {
        self.panorama.render(me, poses);
        let a1 = match self.model {
            RenderModel::Disc => control::wfi_a1(self.panorama.azimuths(), self.panorama.ring_flow()),
            // Point model: each neighbour fills the one pixel at its bearing and the background
            // (−θ̇ₐ on every pixel) integrates to zero against cos γ.
            RenderModel::Point => {
                let bg = self.panorama.background_flow();
                let sum: f64 = self.panorama.samples().iter().map(|s| (s.flow - bg) * s.gamma.cos()).sum();
                sum * 2.0 / f64::from(self.pixels)
            }
        };
        let mut seen: Vec<AgentId> = self.panorama.samples().iter().map(|s| s.neighbour).collect();
        seen.sort_unstable();
        seen.dedup();
        (
            self.speed,
            self.gain * a1,
            seen.into_iter().map(|neighbour| AttentionEdge { neighbour, weight: 1.0 }).collect(),
        )
    }

    /// STMR: render, STMD, dwell gate, then pursuit or camouflage of the tracked target.
    fn stmr(&mut self, frame: &PoseFrame, me: &Pose, elapsed: f64) -> Decision {
        let body = Body::from(me);
        self.panorama.render(me, &frame.poses);
        let samples = self.panorama.samples();
        let peak = stmd(samples).copied();
        let present = self.gate.tracked().is_some_and(|t| frame.get(t).is_some());
        let gate = self.gate.step(elapsed, peak.map(|s| s.neighbour), present);
        let view = gate.target.and_then(|t| match strongest_on(samples, t) {
            Some(s) => Some(TargetView { gamma: s.gamma, flow: s.flow }),
            // Occluded: bearing and flow of its centre, from its pose.
            None => frame.get(t).map(|p| {
                let gamma = wrap_angle((p.y - me.y).atan2(p.x - me.x) - me.theta);
                TargetView { gamma, flow: point_flow(self.form, &body, &Body::from(p), p.x, p.y) }
            }),
        });
        let omega = control::turn_rate(self.controller.kind, self.gain, view, me.omega);
        let (v, omega) = self.limits.saturate(self.speed, omega);
        let edges = gate.target.map(|t| AttentionEdge { neighbour: t, weight: 1.0 }).into_iter().collect();
        let stmd = StmdReport {
            peak_flow: peak.map_or(0.0, |s| s.flow.abs()),
            bearing: peak.map_or(0.0, |s| s.gamma),
            candidate: peak.map(|s| s.neighbour),
            target: gate.target,
            switched: gate.switched,
            tokens: self.gate.tokens(),
        };
        Decision {
            command: VelocityCommand { agent: self.id, tick: frame.tick, v, omega },
            attention: AttentionReport { agent: self.id, tick: frame.tick, edges, stmd: Some(stmd) },
        }
    }
}
