//! Camera-like perception, as on the paper's Turtlebots: a grayscale panoramic line image rendered
//! per agent per frame, and optic flow measured from two consecutive images by a real image
//! method, instead of computed from the neighbours' poses.
//!
//! - [`LineCamera::render`]: one row of P pixels around the viewer (pixel k at the same azimuth
//!   γ_k as the analytic panorama). The walls are at infinity, with a seeded texture over the
//!   world azimuth (the paper's robots saw white, low-texture walls); each neighbour is a disc of
//!   radius ρ with its own grey level and stripes fixed to its body, so that its image moves as
//!   its material points do. Occlusion is exact per ray (nearest hit wins); each pixel is the
//!   mean of `oversample` rays across its angular width (pixel-area antialiasing); then an
//!   optional Gaussian blur (σ in pixels, around the ring) and additive Gaussian sensor noise.
//! - [`lucas_kanade`]: 1-D Lucas–Kanade on the ring, coarse to fine over a pyramid, iterated
//!   with warping at each level, with a Gaussian window; flow in pixels per frame, `NaN` where
//!   the window holds too little texture to measure it. [`flow_rad_s`] turns it into rad/s.
//!
//! The flow measured so approximates the analytic flow of [`crate::perception`] (the
//! "physical" form: Q̇ = −θ̇ₐ + μ·e⊥(β)·(v_q − v_a)), which the tests check.

use std::f64::consts::TAU;

use rand::{Rng, RngExt};
use stmr_config::random::gaussian;
use stmr_proto::Pose;

use super::pixel_azimuth;

/// The walls' texture: a few seeded sinusoids over the world azimuth α, plus the mean level.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// Mean intensity (0…1).
    pub level: f64,
    /// (cycles per turn, amplitude, phase) of each component.
    pub waves: Vec<(f64, f64, f64)>,
}

impl Texture {
    /// `count` sinusoids of 2…`max_cycles` cycles per turn with amplitudes summing to
    /// `amplitude`, drawn from `rng`; no waves when `amplitude` is 0 (a blank wall).
    pub fn seeded<R: Rng + ?Sized>(level: f64, amplitude: f64, count: usize, max_cycles: u32, rng: &mut R) -> Self {
        if amplitude == 0.0 || count == 0 {
            return Self { level, waves: Vec::new() };
        }
        let each = amplitude / count as f64;
        let waves = (0..count)
            .map(|_| {
                let cycles = f64::from(rng.random_range(2..=max_cycles.max(2)));
                (cycles, each, rng.random_range(0.0..TAU))
            })
            .collect();
        Self { level, waves }
    }

    fn at(&self, alpha: f64) -> f64 {
        self.level + self.waves.iter().map(|&(c, a, p)| a * (c * alpha + p).sin()).sum::<f64>()
    }
}

/// How a neighbour looks: its grey level and the stripes painted around its body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    /// Mean intensity of the disc (0…1).
    pub level: f64,
    /// Amplitude of the stripes.
    pub stripes: f64,
    /// Stripe cycles around the body.
    pub cycles: f64,
}

/// One camera: a ring of P pixels and what it sees.
#[derive(Debug, Clone, PartialEq)]
pub struct LineCamera {
    pub pixels: usize,
    /// Rays per pixel, spread evenly over its angular width.
    pub oversample: usize,
    /// Radius ρ of every neighbour's disc (m).
    pub radius: f64,
    pub walls: Texture,
    /// Gaussian blur σ (pixels); 0: none.
    pub blur: f64,
    /// Sensor noise σ (intensity units); 0: none.
    pub noise: f64,
}

impl LineCamera {
    /// The image `viewer` sees of `others` (the viewer itself, by id, is skipped), each other
    /// agent looking as `look(agent)` says; noise, if any, drawn from `rng`.
    pub fn render<R: Rng + ?Sized>(
        &self,
        viewer: &Pose,
        others: &[Pose],
        look: impl Fn(u32) -> Look,
        rng: &mut R,
    ) -> Vec<f64> {
        let p = self.pixels.max(1);
        let s = self.oversample.max(1);
        let width = TAU / p as f64;
        let rho2 = self.radius * self.radius;
        // Discs that could be hit: not the viewer, and the viewer not inside them.
        let discs: Vec<(&Pose, Look)> = others
            .iter()
            .filter(|o| o.agent != viewer.agent)
            .filter(|o| (o.x - viewer.x).powi(2) + (o.y - viewer.y).powi(2) > rho2)
            .map(|o| (o, look(o.agent)))
            .collect();
        let mut image = vec![0.0; p];
        for (k, px) in image.iter_mut().enumerate() {
            let start = pixel_azimuth(k, p) - width / 2.0;
            let mut sum = 0.0;
            for j in 0..s {
                let gamma = start + (j as f64 + 0.5) * width / s as f64;
                let alpha = viewer.theta + gamma;
                let (ux, uy) = (alpha.cos(), alpha.sin());
                // Nearest hit along the ray.
                let mut best: Option<(f64, &Pose, Look)> = None;
                for &(o, l) in &discs {
                    let (dx, dy) = (o.x - viewer.x, o.y - viewer.y);
                    let along = dx * ux + dy * uy;
                    if along <= 0.0 {
                        continue;
                    }
                    let across2 = dx * dx + dy * dy - along * along;
                    if across2 >= rho2 {
                        continue;
                    }
                    let t = along - (rho2 - across2).sqrt();
                    if best.is_none_or(|(bt, _, _)| t < bt) {
                        best = Some((t, o, l));
                    }
                }
                sum += match best {
                    None => self.walls.at(alpha),
                    Some((t, o, l)) => {
                        let (qx, qy) = (viewer.x + t * ux, viewer.y + t * uy);
                        // The angle of the hit point on the body, in the body's frame.
                        let phi = (qy - o.y).atan2(qx - o.x) - o.theta;
                        l.level + l.stripes * (l.cycles * phi).cos()
                    }
                };
            }
            *px = sum / s as f64;
        }
        if self.blur > 0.0 {
            image = blur_ring(&image, self.blur);
        }
        if self.noise > 0.0 {
            for px in &mut image {
                *px += self.noise * gaussian(rng);
            }
        }
        image
    }
}

/// Gaussian blur of σ pixels around the ring (kernel to ±3σ, normalised).
#[must_use]
pub fn blur_ring(image: &[f64], sigma: f64) -> Vec<f64> {
    let n = image.len();
    if n == 0 || sigma <= 0.0 {
        return image.to_vec();
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // small and positive
    let half = ((3.0 * sigma).ceil() as usize).min(n / 2);
    let weights: Vec<f64> = (0..=half).map(|d| (-0.5 * (d as f64 / sigma).powi(2)).exp()).collect();
    let total = weights[0] + 2.0 * weights[1..].iter().sum::<f64>();
    (0..n)
        .map(|k| {
            let mut acc = weights[0] * image[k];
            for (d, w) in weights.iter().enumerate().skip(1) {
                acc += w * (image[(k + d) % n] + image[(k + n - d % n) % n]);
            }
            acc / total
        })
        .collect()
}

/// Lucas–Kanade's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LkParams {
    /// σ of the Gaussian window (pixels).
    pub window: f64,
    /// Pyramid levels (1: the image only).
    pub levels: usize,
    /// Warping iterations per level.
    pub iterations: usize,
    /// Least Σ w·I_x² a window needs for its flow to count (else `NaN`).
    pub min_texture: f64,
}

impl Default for LkParams {
    fn default() -> Self {
        Self { window: 3.0, levels: 3, iterations: 4, min_texture: 1e-6 }
    }
}

/// Sample of the ring `image` at the fractional pixel `x` (linear interpolation, wrapping).
fn sample(image: &[f64], x: f64) -> f64 {
    let n = image.len() as f64;
    let x = x.rem_euclid(n);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // 0 ≤ x < n
    let i = x.floor() as usize % image.len();
    let f = x - x.floor();
    image[i] * (1.0 - f) + image[(i + 1) % image.len()] * f
}

/// Half resolution: blur by ½-1-½ (wrapping), then every second pixel.
fn downsample(image: &[f64]) -> Vec<f64> {
    let n = image.len();
    (0..n / 2)
        .map(|k| {
            let c = 2 * k;
            0.25 * image[(c + n - 1) % n] + 0.5 * image[c] + 0.25 * image[(c + 1) % n]
        })
        .collect()
}

/// Flow (pixels per frame, CCW positive: towards higher pixel indices) at every pixel of the
/// ring from `prev` to `next`; `NaN` where the window lacks texture.
#[must_use]
pub fn lucas_kanade(prev: &[f64], next: &[f64], params: LkParams) -> Vec<f64> {
    let n = prev.len();
    if n < 4 || next.len() != n {
        return vec![f64::NAN; n];
    }
    // Pyramids, finest first; stop before a level gets too short for its window.
    let mut pyramid = vec![(prev.to_vec(), next.to_vec())];
    while pyramid.len() < params.levels.max(1) {
        let (a, b) = &pyramid[pyramid.len() - 1];
        if a.len() / 2 < 16 {
            break;
        }
        let next_level = (downsample(a), downsample(b));
        pyramid.push(next_level);
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // small and positive
    let half = (3.0 * params.window.max(0.1)).ceil() as usize;
    let weights: Vec<f64> = (0..=half).map(|d| (-0.5 * (d as f64 / params.window).powi(2)).exp()).collect();
    let mut flow: Vec<f64> = vec![0.0; pyramid[pyramid.len() - 1].0.len()];
    let mut valid = vec![true; flow.len()];
    for (level, (a, b)) in pyramid.iter().enumerate().rev() {
        let m = a.len();
        if flow.len() != m {
            // From the coarser level: twice the displacement, at twice the pixels.
            flow = (0..m).map(|k| 2.0 * flow[(k / 2).min(flow.len() - 1)]).collect();
            valid = (0..m).map(|k| valid[(k / 2).min(valid.len() - 1)]).collect();
        }
        let ix: Vec<f64> = (0..m).map(|k| 0.5 * (a[(k + 1) % m] - a[(k + m - 1) % m])).collect();
        // Each pixel's window is warped by that pixel's own displacement (as Lucas–Kanade
        // solves one displacement per window), iterated to convergence.
        let width = weights.len().min(m.div_ceil(2));
        for k in 0..m {
            let window = |d: usize| [(k + d) % m, (k + m - d) % m];
            let mut sxx = weights[0] * ix[k] * ix[k];
            for (d, &w) in weights.iter().enumerate().take(width).skip(1) {
                sxx += window(d).iter().map(|&j| w * ix[j] * ix[j]).sum::<f64>();
            }
            if sxx <= params.min_texture {
                if level == 0 {
                    valid[k] = false;
                }
                continue;
            }
            for _ in 0..params.iterations.max(1) {
                let u = flow[k];
                let term = |j: usize| ix[j] * (sample(b, j as f64 + u) - a[j]);
                let mut sxt = weights[0] * term(k);
                for (d, &w) in weights.iter().enumerate().take(width).skip(1) {
                    sxt += window(d).iter().map(|&j| w * term(j)).sum::<f64>();
                }
                flow[k] = u - sxt / sxx;
            }
        }
    }
    flow.iter().zip(&valid).map(|(&f, &v)| if v && f.is_finite() { f } else { f64::NAN }).collect()
}

/// Flow in rad/s from pixels per frame: one pixel is 2π/P rad, one frame 1/rate s.
#[must_use]
pub fn flow_rad_s(pixels_per_frame: &[f64], rate_hz: f64) -> Vec<f64> {
    let per_pixel = TAU / pixels_per_frame.len().max(1) as f64;
    pixels_per_frame.iter().map(|u| u * per_pixel * rate_hz).collect()
}

/// The STMD on a measured flow: the pixel of the largest |flow| (ignoring `NaN`; the first of
/// equal ones), with its azimuth and its flow.
#[must_use]
pub fn peak(flow: &[f64]) -> Option<(usize, f64, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for (k, &f) in flow.iter().enumerate().filter(|(_, f)| f.is_finite()) {
        if best.is_none_or(|(_, b)| f.abs() > b.abs()) {
            best = Some((k, f));
        }
    }
    best.map(|(k, f)| (k, pixel_azimuth(k, flow.len()), f))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

    use super::*;
    use crate::perception::{Body, point_flow};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;
    use stmr_config::scenario::FlowForm;

    fn pose(agent: u32, x: f64, y: f64, theta: f64, v: f64, omega: f64) -> Pose {
        Pose { agent, tick: 0, stamp: 0.0, x, y, theta, v, omega }
    }

    /// `p` after `dt` of straight or turning unicycle motion (exact).
    fn advance(p: &Pose, dt: f64) -> Pose {
        let mut q = *p;
        if p.omega.abs() < 1e-12 {
            q.x += p.v * p.theta.cos() * dt;
            q.y += p.v * p.theta.sin() * dt;
        } else {
            let th = p.theta + p.omega * dt;
            q.x += p.v / p.omega * (th.sin() - p.theta.sin());
            q.y -= p.v / p.omega * (th.cos() - p.theta.cos());
            q.theta = th;
        }
        q
    }

    fn camera(pixels: usize) -> LineCamera {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        LineCamera {
            pixels,
            oversample: 8,
            radius: 0.1,
            walls: Texture::seeded(0.8, 0.15, 6, 24, &mut rng),
            blur: 0.0,
            noise: 0.0,
        }
    }

    fn striped(_: u32) -> Look {
        Look { level: 0.3, stripes: 0.15, cycles: 5.0 }
    }

    /// The image two frames apart at `rate`, and the measured flow in rad/s.
    fn measure(cam: &LineCamera, at: &[Pose], rate: f64, params: LkParams) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let later: Vec<Pose> = at.iter().map(|p| advance(p, 1.0 / rate)).collect();
        let a = cam.render(&at[0], at, striped, &mut rng);
        let b = cam.render(&later[0], &later, striped, &mut rng);
        flow_rad_s(&lucas_kanade(&a, &b, params), rate)
    }

    #[test]
    fn a_turning_viewer_in_a_still_world_measures_minus_its_turn_rate_everywhere() {
        // Background and discs alike flow at −θ̇ₐ when nothing else moves.
        let at =
            [pose(0, 0.0, 0.0, 0.2, 0.0, 0.3), pose(1, 1.0, 0.4, 2.0, 0.0, 0.0), pose(2, -0.7, -0.9, 0.0, 0.0, 0.0)];
        let flow = measure(&camera(720), &at, 20.0, LkParams::default());
        let valid: Vec<f64> = flow.iter().copied().filter(|f| f.is_finite()).collect();
        assert!(valid.len() > 600, "{} of 720 pixels measured", valid.len());
        let mean = valid.iter().sum::<f64>() / valid.len() as f64;
        assert!((mean + 0.3).abs() < 0.003, "mean flow {mean} rad/s, want −0.3");
        let within = valid.iter().filter(|f| (**f + 0.3).abs() < 0.03).count();
        assert!(within as f64 >= 0.95 * valid.len() as f64, "{within} of {} within 10 %", valid.len());
    }

    #[test]
    fn a_moving_disc_is_measured_at_its_analytic_flow() {
        // A still viewer; one neighbour 1 m ahead crossing to the left at 0.1 m/s, turning a
        // little: its analytic flow near its centre is about +0.1 rad/s, the walls' 0.
        let viewer = pose(0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let other = pose(1, 1.0, 0.0, PI / 2.0, 0.1, 0.05);
        let rate = 20.0;
        for pixels in [360, 720, 1440] {
            let cam = camera(pixels);
            let flow = measure(&cam, &[viewer, other], rate, LkParams::default());
            // The disc's pixels, away from its edges (a window there sees two motions): the
            // analytic flow of the material point each pixel's central ray hits, half a frame on.
            let mid = advance(&other, 0.5 / rate);
            let (vb, ob) = (Body::from(&viewer), Body::from(&mid));
            let half = (cam.radius / 1.0_f64).asin();
            let bearing = mid.y.atan2(mid.x);
            let mut errors = Vec::new();
            for (k, f) in flow.iter().enumerate() {
                let g = pixel_azimuth(k, pixels);
                if (g - bearing).abs() > 0.5 * half || !f.is_finite() {
                    continue;
                }
                // The ray's hit on the disc.
                let (ux, uy) = (g.cos(), g.sin());
                let along = mid.x * ux + mid.y * uy;
                let across2 = mid.x * mid.x + mid.y * mid.y - along * along;
                let t = along - (cam.radius * cam.radius - across2).sqrt();
                let want = point_flow(FlowForm::Physical, &vb, &ob, t * ux, t * uy);
                errors.push((f - want).abs() / want.abs());
            }
            assert!(errors.len() >= pixels / 200, "P = {pixels}: {} pixels compared", errors.len());
            let worst = errors.iter().copied().fold(0.0, f64::max);
            let mean = errors.iter().sum::<f64>() / errors.len() as f64;
            assert!(mean < 0.05 && worst < 0.15, "P = {pixels}: relative error mean {mean:.4}, worst {worst:.4}");
            // The STMD's peak is on the moving disc, or within one window of its edges at the
            // coarsest level (what a pixel's estimate depends on): the background a moving edge
            // covers and uncovers flows too, an image method's own error, which the analytic
            // flow does not have.
            let (_, g, _) = peak(&flow).unwrap();
            let lk = LkParams::default();
            let window = 3.0 * lk.window * f64::from(1 << (lk.levels - 1)) * TAU / pixels as f64;
            assert!((g - bearing).abs() < half + window, "P = {pixels}: peak at {g}, disc at {bearing} ± {half}");
        }
    }

    #[test]
    fn blur_keeps_the_mean_and_noise_is_seeded() {
        let img: Vec<f64> = (0..64).map(|k| if k % 8 < 4 { 1.0 } else { 0.0 }).collect();
        let b = blur_ring(&img, 1.5);
        let (m0, m1) = (img.iter().sum::<f64>(), b.iter().sum::<f64>());
        assert!((m0 - m1).abs() < 1e-9, "{m0} vs {m1}");
        assert!(b.iter().all(|x| (0.0..=1.0).contains(x)) && b.iter().any(|x| *x > 0.0 && *x < 1.0));
        let cam = LineCamera { noise: 0.02, ..camera(90) };
        let at = [pose(0, 0.0, 0.0, 0.0, 0.0, 0.0), pose(1, 1.0, 0.0, 0.0, 0.0, 0.0)];
        let shot = |seed| cam.render(&at[0], &at, striped, &mut ChaCha8Rng::seed_from_u64(seed));
        assert_eq!(shot(3), shot(3));
        assert_ne!(shot(3), shot(4));
    }
}
