//! `ma-wfi`: wide-field integration of the whole flow ring, ω = K_w·a₁ with a₁ its first cosine
//! harmonic; one edge per neighbour seen on the ring, of coupling 1 and feedback that
//! neighbour's share of ω: K_w·|(Δγ/π) Σₖ (Q̇ₖ − Q̇_bg) cos γₖ| over the pixels that see it (the
//! shares and the background's term, which is 0 on a whole ring, sum to ω).

use stmr_config::Scenario;
use stmr_config::scenario::{Controller, RenderModel};
use stmr_proto::AgentId;

use super::{ControlLaw, Steer, Tick, edge};
use crate::perception::Sample;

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
        let shares = wfi_shares(panorama.samples(), panorama.background_flow(), self.pixels);
        let edges = shares.into_iter().map(|(j, share)| edge(j, 1.0, self.gain * share)).collect();
        Steer::new(self.speed, self.gain * a1, edges)
    }
}

/// Each seen neighbour's term of a₁, (Δγ/π) Σ (Q̇ₖ − Q̇_bg) cos γₖ over its samples (Δγ/π =
/// 2/P), signed, in id order; each neighbour's samples summed in pixel order.
#[must_use]
pub fn wfi_shares(samples: &[Sample], background: f64, pixels: u32) -> Vec<(AgentId, f64)> {
    let scale = 2.0 / f64::from(pixels.max(1));
    let mut order: Vec<usize> = (0..samples.len()).collect();
    order.sort_by_key(|&k| samples[k].neighbour); // stable: pixel order within a neighbour
    let mut shares: Vec<(AgentId, f64)> = Vec::new();
    for k in order {
        let s = &samples[k];
        let term = (s.flow - background) * s.gamma.cos();
        match shares.last_mut() {
            Some((j, sum)) if *j == s.neighbour => *sum += term,
            _ => shares.push((s.neighbour, term)),
        }
    }
    for (_, sum) in &mut shares {
        *sum *= scale;
    }
    shares
}

/// The first cosine harmonic of the flow ring, a₁ = (Δγ/π) Σₖ Q̇ₖ cos γₖ, given as the ring's
/// (azimuth, flow) pairs.
#[must_use]
pub fn wfi_a1(azimuths: &[f64], flows: &[f64]) -> f64 {
    let dgamma = std::f64::consts::TAU / azimuths.len().max(1) as f64;
    azimuths.iter().zip(flows).map(|(g, q)| q * g.cos()).sum::<f64>() * dgamma / std::f64::consts::PI
}
