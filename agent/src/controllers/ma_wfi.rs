//! `ma-wfi`: wide-field integration of the whole flow ring, ω = K_w·a₁ with a₁ its first cosine
//! harmonic; one edge per neighbour seen on the ring.

use stmr_config::Scenario;
use stmr_config::scenario::{Controller, RenderModel};
use stmr_proto::AgentId;

use super::{ControlLaw, Steer, Tick, attend};

#[derive(Debug, Clone)]
pub struct MaWfi {
    gain: f64,
    speed: f64,
    model: RenderModel,
    pixels: u32,
}

impl MaWfi {
    #[must_use]
    pub fn new(controller: &Controller, scenario: &Scenario) -> Self {
        let r = &scenario.render;
        Self { gain: controller.gain(), speed: scenario.speed, model: r.model, pixels: r.pixels }
    }
}

impl ControlLaw for MaWfi {
    fn decide(&mut self, tick: &mut Tick<'_>) -> Steer {
        let panorama = tick.panorama();
        let a1 = match self.model {
            RenderModel::Disc => wfi_a1(panorama.azimuths(), panorama.ring_flow()),
            // Point model: each neighbour fills the one pixel at its bearing and the background
            // (−θ̇ₐ on every pixel) integrates to zero against cos γ.
            RenderModel::Point => {
                let bg = panorama.background_flow();
                let sum: f64 = panorama.samples().iter().map(|s| (s.flow - bg) * s.gamma.cos()).sum();
                sum * 2.0 / f64::from(self.pixels)
            }
        };
        let mut seen: Vec<AgentId> = panorama.samples().iter().map(|s| s.neighbour).collect();
        seen.sort_unstable();
        seen.dedup();
        Steer::new(self.speed, self.gain * a1, attend(seen))
    }
}

/// The first cosine harmonic of the flow ring, a₁ = (Δγ/π) Σₖ Q̇ₖ cos γₖ, given as the ring's
/// (azimuth, flow) pairs.
#[must_use]
pub fn wfi_a1(azimuths: &[f64], flows: &[f64]) -> f64 {
    let dgamma = std::f64::consts::TAU / azimuths.len().max(1) as f64;
    azimuths.iter().zip(flows).map(|(g, q)| q * g.cos()).sum::<f64>() * dgamma / std::f64::consts::PI
}
