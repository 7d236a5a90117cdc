//! The STMR agent: perception (panorama, optic flow, STMD), the dwell-time gate and the control
//! laws, with no I/O. [`Agent::decide`] is the whole per-tick computation; the in-process
//! simulator and the `stmr-agent` process both call it, so they decide bit-identically.

pub mod control;
pub mod dwell;
pub mod perception;

use stmr_proto::scenario::{ControllerKind, FlowForm, Limits};
use stmr_proto::{
    AgentId, AttentionEdge, AttentionReport, PoseFrame, Scenario, StmdReport, VelocityCommand, wrap_angle,
};

use control::TargetView;
use dwell::DwellGate;
use perception::{Body, Panorama, point_flow, stmd, strongest_on};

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
    kind: ControllerKind,
    gain: f64,
    speed: f64,
    dt: f64,
    form: FlowForm,
    limits: Limits,
    gate: DwellGate,
    panorama: Panorama,
    last_tick: Option<u64>,
}

impl Agent {
    /// Agent `id` of `scenario`.
    #[must_use]
    pub fn new(id: AgentId, scenario: &Scenario) -> Self {
        let d = &scenario.dwell;
        Self {
            id,
            kind: scenario.controller.kind,
            gain: scenario.controller.gain(),
            speed: scenario.speed,
            dt: scenario.dt,
            form: scenario.render.flow,
            limits: scenario.limits.clone(),
            gate: DwellGate::new(d.enabled, d.n0, d.average_dwell_time()),
            panorama: Panorama::new(&scenario.render),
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
    pub fn decide(&mut self, frame: &PoseFrame) -> Result<Decision, AgentError> {
        let me = frame.get(self.id).ok_or(AgentError::MissingSelf { agent: self.id, tick: frame.tick })?;
        let elapsed = match self.last_tick {
            Some(last) if frame.tick <= last => return Err(AgentError::Stale { tick: frame.tick, last }),
            Some(last) => (frame.tick - last) as f64 * self.dt,
            None => 0.0,
        };
        self.last_tick = Some(frame.tick);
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
        let omega = control::turn_rate(self.kind, self.gain, view, me.omega);
        let (v, omega) = control::saturate(&self.limits, self.speed, omega);
        let edges = gate.target.map(|t| AttentionEdge { neighbour: t, weight: 1.0 }).into_iter().collect();
        let stmd = StmdReport {
            peak_flow: peak.map_or(0.0, |s| s.flow.abs()),
            bearing: peak.map_or(0.0, |s| s.gamma),
            candidate: peak.map(|s| s.neighbour),
            target: gate.target,
            switched: gate.switched,
            tokens: self.gate.tokens(),
        };
        Ok(Decision {
            command: VelocityCommand { agent: self.id, tick: frame.tick, v, omega },
            attention: AttentionReport { agent: self.id, tick: frame.tick, edges, stmd: Some(stmd) },
        })
    }
}
