//! What the two STMR controllers share: render, STMD, dwell gate, then a turn-rate law
//! ([`TargetLaw`]) on the tracked target at constant forward speed.

use stmr_config::Scenario;
use stmr_config::scenario::{Controller, FlowForm};
use stmr_proto::{StmdReport, wrap_angle};

use super::{ControlLaw, Steer, Tick, edge};
use crate::dwell::DwellGate;
use crate::perception::{Body, point_flow, strongest_on};

/// What the agent knows of its tracked target this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetView {
    /// Body azimuth γ of the target (rad).
    pub gamma: f64,
    /// Optic flow at the target (rad/s): at its strongest pixel, or at its centre when occluded.
    pub flow: f64,
    /// Line-of-sight flow of the target: the physical flow of its centre (rad/s), which holds no
    /// part of its spin; plus the viewer's own turn rate, the line-of-sight rate.
    pub los_flow: f64,
}

/// How an STMR controller turns towards the target its STMD and dwell gate track.
pub trait TargetLaw: std::fmt::Debug + Clone + Send + Sync + 'static {
    /// ω from the tracked target, given the gain and the viewer's own turn rate `own_omega`
    /// (the rotational flow component it removes to get the line-of-sight rate).
    fn turn_rate(&self, gain: f64, target: TargetView, own_omega: f64) -> f64;
}

/// An STMR controller: the STMD picks a candidate, the dwell gate decides whom to track, `L`
/// steers towards it (ω = 0 while nobody is tracked).
#[derive(Debug, Clone)]
pub struct Stmr<L> {
    law: L,
    gain: f64,
    speed: f64,
    form: FlowForm,
    gate: DwellGate,
}

impl<L: TargetLaw> Stmr<L> {
    #[must_use]
    pub fn new(law: L, controller: &Controller, scenario: &Scenario) -> Self {
        let d = &scenario.dwell;
        Self {
            law,
            gain: controller.gain(),
            speed: scenario.speed,
            form: scenario.render.flow,
            gate: DwellGate::new(d.enabled, d.n0, d.average_dwell_time()),
        }
    }
}

impl<L: TargetLaw> ControlLaw for Stmr<L> {
    fn decide(&mut self, tick: &mut Tick<'_>) -> Steer {
        let (me, frame, elapsed) = (tick.me, tick.frame, tick.elapsed);
        let body = Body::from(me);
        let peak = tick.peak();
        let samples = tick.panorama().samples();
        let present = self.gate.tracked().is_some_and(|t| frame.get(t).is_some());
        let gate = self.gate.step(elapsed, peak.map(|s| s.neighbour), present);
        let view = gate.target.and_then(|t| {
            let pose = frame.get(t);
            let los = pose.map(|p| point_flow(FlowForm::Physical, &body, &Body::from(p), p.x, p.y));
            match strongest_on(samples, t) {
                Some(s) => Some(TargetView { gamma: s.gamma, flow: s.flow, los_flow: los.unwrap_or(s.flow) }),
                // Occluded: bearing and flow of its centre, from its pose.
                None => pose.map(|p| {
                    let gamma = wrap_angle((p.y - me.y).atan2(p.x - me.x) - me.theta);
                    let flow = point_flow(self.form, &body, &Body::from(p), p.x, p.y);
                    TargetView { gamma, flow, los_flow: los.unwrap_or(flow) }
                }),
            }
        });
        let omega = view.map_or(0.0, |t| self.law.turn_rate(self.gain, t, me.omega));
        // The tracked target's term is the whole law: feedback |ω|.
        let edges = gate.target.map(|t| edge(t, 1.0, omega)).into_iter().collect();
        let stmd = StmdReport {
            peak_flow: peak.map_or(0.0, |s| s.flow.abs()),
            bearing: peak.map_or(0.0, |s| s.gamma),
            candidate: peak.map(|s| s.neighbour),
            target: gate.target,
            switched: gate.switched,
            tokens: self.gate.tokens(),
        };
        Steer { v: self.speed, omega, edges, stmd: Some(stmd) }
    }

    fn gate(&self) -> Option<&DwellGate> {
        Some(&self.gate)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

    use crate::Agent;
    use crate::controllers::tests::{frame, scenario};

    #[test]
    fn nobody_in_view_means_no_target_no_turn_and_no_edges() {
        for kind in ["stmr-pursuit", "stmr-camouflage"] {
            // Alone: the STMD has no candidate, the gate tracks nobody, ω = 0 at speed.
            let mut a = Agent::new(0, &scenario(1, kind, ""));
            let d = a.decide(&frame(0, &[(0.0, 0.0, 0.3)])).unwrap();
            assert_eq!((d.command.v, d.command.omega), (0.1, 0.0), "{kind}");
            assert!(d.attention.edges.is_empty(), "{kind}");
            let stmd = d.attention.stmd.unwrap();
            assert_eq!((stmd.candidate, stmd.target), (None, None), "{kind}");
        }
    }
}
