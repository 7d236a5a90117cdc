//! The STMR agent: perception (panorama, optic flow, STMD), the dwell-time gate and the
//! controllers (STMR pursuit and camouflage, and the classic models it is compared with: Vicsek,
//! Cucker–Smale, MA-WFI, non-reactive; one file each under `controllers/`), with no I/O.
//! [`Agent::decide`] is the whole per-tick computation; the in-process simulator and the
//! `stmr-agent` process both call it, so they decide bit-identically.

pub mod controllers;
pub mod dwell;
pub mod perception;
#[cfg(feature = "runtime")]
pub mod runtime;
pub mod sensing;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use stmr_config::Scenario;
use stmr_config::random::{Stream, stream_seed};
use stmr_config::scenario::{FlowForm, Limits, Render};
use stmr_proto::{AgentId, AttentionReport, PoseFrame, VelocityCommand};

use controllers::{ControlLaw, Sight, Tick};
use dwell::DwellGate;
use perception::camera::Eye;
use perception::{Panorama, Scene};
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
    /// Its controller (`controllers::build` of its `[controller]` section).
    law: Box<dyn ControlLaw>,
    dt: f64,
    limits: Limits,
    panorama: Panorama,
    /// The camera, when the scenario measures flow on images (`render.flow = "image"`).
    eye: Option<Eye>,
    /// The controller's noise stream, seeded from the scenario seed and the agent id.
    rng: ChaCha8Rng,
    /// Imperfect perception, when the scenario asks for it.
    sensor: Option<Sensor>,
    /// The vision range (m), when the scenario sets one.
    range: Option<f64>,
    last_tick: Option<u64>,
}

pub use stmr_proto::within;

impl Agent {
    /// Agent `id` of `scenario`.
    #[must_use]
    pub fn new(id: AgentId, scenario: &Scenario) -> Self {
        let stream = stream_seed(scenario.seed, Stream::Controller, id);
        Self {
            id,
            law: controllers::build(scenario.controller_of(id), scenario),
            dt: scenario.dt,
            limits: scenario.limits.clone(),
            panorama: Panorama::new(&Self::retina(scenario)),
            eye: Eye::new(id, scenario),
            rng: ChaCha8Rng::seed_from_u64(stream),
            sensor: Sensor::new(id, scenario),
            range: scenario.sensing.range,
            last_tick: None,
        }
    }

    /// The geometry the panorama is rendered with: the scenario's, at the camera's pixels when
    /// the flow is measured on images.
    fn retina(scenario: &Scenario) -> Render {
        let mut render = scenario.render.clone();
        if render.flow == FlowForm::Image {
            render.pixels = scenario.camera.pixels;
        }
        render
    }

    /// The camera, when the scenario measures flow on images.
    #[must_use]
    pub fn eye(&self) -> Option<&Eye> {
        self.eye.as_ref()
    }

    #[must_use]
    pub fn id(&self) -> AgentId {
        self.id
    }

    /// The dwell gate's state, for a controller that runs one (the STMR kinds).
    #[must_use]
    pub fn gate(&self) -> Option<&DwellGate> {
        self.law.gate()
    }

    /// The retina as rendered by the last decision whose controller looked at it.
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
        self.decide_in(frame, None)
    }

    /// [`Self::decide`] with a grid over `frame.poses` built once for every agent deciding on
    /// that frame ([`Scene::new`]). The decision is bit for bit [`Self::decide`]'s; the grid
    /// only saves work, and is ignored when it is not of this frame or the agent perceives
    /// through a `[sensing]` model (its frame is its own).
    pub fn decide_in(&mut self, frame: &PoseFrame, scene: Option<&Scene>) -> Result<Decision, AgentError> {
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
        // A vision range: the neighbours whose perceived centre is within it, and no grid of
        // the whole frame (it would see the rest).
        let near;
        let frame = match self.range {
            Some(range) => {
                near = within(frame, self.id, range);
                &near
            }
            None => frame,
        };
        let me = frame.get(self.id).ok_or(AgentError::MissingSelf { agent: self.id, tick: frame.tick })?;
        let scene = if self.sensor.is_some() || self.range.is_some() { None } else { scene };
        let sight = Sight { panorama: &mut self.panorama, eye: self.eye.as_mut(), scene };
        let mut tick = Tick::new(me, frame, self.dt, elapsed, &mut self.rng, sight);
        let steer = self.law.decide(&mut tick);
        let (v, omega) = self.limits.saturate(steer.v, steer.omega);
        Ok(Decision {
            command: VelocityCommand { agent: self.id, tick: frame.tick, v, omega },
            attention: AttentionReport { agent: self.id, tick: frame.tick, edges: steer.edges, stmd: steer.stmd },
        })
    }
}
