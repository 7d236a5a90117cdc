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

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_config::Scenario;
use stmr_config::random::{Stream, gaussian, stream_seed};
use stmr_config::scenario::{FlowAlgorithm, FlowForm, RenderModel};
use stmr_proto::{AgentId, Pose, PoseFrame};

use super::farneback::{Expansion, FarnebackParams, flow_between};
use super::{Panorama, pixel_azimuth};

/// The walls' texture: a few seeded sinusoids over the world azimuth α, plus the mean level.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// Mean intensity (0…1).
    pub level: f64,
    /// (cycles per turn, amplitude, phase) of each component.
    waves: Vec<(f64, f64, f64)>,
    /// The texture sampled at TABLE + 1 azimuths over a turn, read with linear interpolation
    /// (error below 2·10⁻⁴ of the amplitude for 24 cycles a turn, well under one 8-bit level).
    table: Vec<f64>,
}

/// Samples of a wall texture's table over one turn.
const TABLE: usize = 8192;

impl Texture {
    /// `count` sinusoids of 2…`max_cycles` cycles per turn with amplitudes summing to
    /// `amplitude`, drawn from `rng`; no waves when `amplitude` is 0 (a blank wall).
    pub fn seeded<R: Rng + ?Sized>(level: f64, amplitude: f64, count: usize, max_cycles: u32, rng: &mut R) -> Self {
        if amplitude == 0.0 || count == 0 {
            return Self { level, waves: Vec::new(), table: Vec::new() };
        }
        let each = amplitude / count as f64;
        let waves: Vec<(f64, f64, f64)> = (0..count)
            .map(|_| {
                let cycles = f64::from(rng.random_range(2..=max_cycles.max(2)));
                (cycles, each, rng.random_range(0.0..TAU))
            })
            .collect();
        let exact = |alpha: f64| level + waves.iter().map(|&(c, a, p)| a * (c * alpha + p).sin()).sum::<f64>();
        let table = (0..=TABLE).map(|i| exact(i as f64 * TAU / TABLE as f64)).collect();
        Self { level, waves, table }
    }

    /// The components: (cycles per turn, amplitude, phase).
    #[must_use]
    pub fn waves(&self) -> &[(f64, f64, f64)] {
        &self.waves
    }

    /// Intensity at world azimuth `alpha`.
    #[must_use]
    pub fn at(&self, alpha: f64) -> f64 {
        if self.table.is_empty() {
            return self.level;
        }
        let u = alpha.rem_euclid(TAU) * (TABLE as f64 / TAU);
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // 0 ≤ u ≤ TABLE
        let i = (u as usize).min(TABLE - 1);
        let f = u - i as f64;
        self.table[i] * (1.0 - f) + self.table[i + 1] * f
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

impl Look {
    /// cos(cycles·φ) at the point (dx, dy) from the centre of a body of radius `radius` and
    /// heading `theta`, φ its angle in the body's frame: by Chebyshev's recurrence on cos φ for a
    /// whole number of cycles, else from the angle.
    fn stripe_at(&self, dx: f64, dy: f64, theta: f64, radius: f64) -> f64 {
        let whole = self.cycles.fract() == 0.0 && (0.0..=64.0).contains(&self.cycles);
        if !whole {
            return (self.cycles * (dy.atan2(dx) - theta)).cos();
        }
        let x = ((dx * theta.cos() + dy * theta.sin()) / radius).clamp(-1.0, 1.0);
        // T₀ = 1, T₁ = x, Tₙ₊₁ = 2x·Tₙ − Tₙ₋₁.
        let (mut prev, mut t) = (1.0, x);
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // whole, 0…64
        let n = self.cycles as usize;
        if n == 0 {
            return 1.0;
        }
        for _ in 1..n {
            (prev, t) = (t, 2.0 * x * t - prev);
        }
        t
    }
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
        self.render_with(viewer, others, look, rng, true)
    }

    /// [`Self::render`]; `bucketed`: test each ray only against the discs whose angular
    /// interval holds its pixel (else against every disc, the reference).
    fn render_with<R: Rng + ?Sized>(
        &self,
        viewer: &Pose,
        others: &[Pose],
        look: impl Fn(u32) -> Look,
        rng: &mut R,
        bucketed: bool,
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
        // The discs each pixel's rays can meet: a disc at range d subtends ±asin(ρ/d) about its
        // bearing; each is listed on the pixels of that interval, one pixel of margin each side.
        let mut bucket: Vec<Vec<usize>> = vec![Vec::new(); p];
        for (i, &(o, _)) in discs.iter().enumerate() {
            let (dx, dy) = (o.x - viewer.x, o.y - viewer.y);
            let half = (self.radius / dx.hypot(dy)).clamp(0.0, 1.0).asin();
            let centre = dy.atan2(dx) - viewer.theta;
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // 0 ≤ span ≤ p
            let span = ((2.0 * half / width).ceil() as usize + 3).min(p);
            let first = super::pixel_of(centre - half, p) + p - 1;
            for j in 0..if bucketed { span } else { p } {
                bucket[(first + j) % p].push(i);
            }
        }
        let mut image = vec![0.0; p];
        // The rays of a pixel are `step` apart: the first one's direction exactly, the others
        // by rotating it (a few ulps from exact over a pixel).
        let step = width / s as f64;
        let (cs, ss) = (step.cos(), step.sin());
        for (k, px) in image.iter_mut().enumerate() {
            let first = viewer.theta + pixel_azimuth(k, p) - width / 2.0 + 0.5 * step;
            let (mut ux, mut uy) = (first.cos(), first.sin());
            let mut sum = 0.0;
            for j in 0..s {
                if j > 0 {
                    (ux, uy) = (ux * cs - uy * ss, ux * ss + uy * cs);
                }
                let alpha = first + j as f64 * step;
                // Nearest hit along the ray.
                let mut best: Option<(f64, &Pose, Look)> = None;
                for &(o, l) in bucket[k].iter().map(|&i| &discs[i]) {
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
                        l.level + l.stripes * l.stripe_at(qx - o.x, qy - o.y, o.theta, self.radius)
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
pub(super) fn sample(image: &[f64], x: f64) -> f64 {
    let n = image.len();
    let nf = n as f64;
    // Most samples are already on the ring: skip the modulo then.
    let x = if (0.0..nf).contains(&x) { x } else { x.rem_euclid(nf) };
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // 0 ≤ x < n (NaN gives 0)
    let i = (x as usize).min(n - 1);
    let f = x - i as f64;
    let j = if i + 1 == n { 0 } else { i + 1 };
    image[i] * (1.0 - f) + image[j] * f
}

/// Half resolution: blur by ½-1-½ (wrapping), then every second pixel.
pub(super) fn downsample(image: &[f64]) -> Vec<f64> {
    let n = image.len();
    (0..n / 2)
        .map(|k| {
            let c = 2 * k;
            0.25 * image[(c + n - 1) % n] + 0.5 * image[c] + 0.25 * image[(c + 1) % n]
        })
        .collect()
}

/// The pyramids of two rings, finest first: `levels` levels in all, each half the one before
/// ([`downsample`]), stopping before a level would be shorter than `shortest` pixels.
fn pyramid(prev: &[f64], next: &[f64], levels: usize, shortest: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut out = vec![(prev.to_vec(), next.to_vec())];
    while out.len() < levels {
        let (a, b) = &out[out.len() - 1];
        if a.len() / 2 < shortest {
            break;
        }
        let coarser = (downsample(a), downsample(b));
        out.push(coarser);
    }
    out
}

/// Flow (pixels per frame, CCW positive: towards higher pixel indices) at every pixel of the
/// ring from `prev` to `next`; `NaN` where the window lacks texture.
#[must_use]
pub fn lucas_kanade(prev: &[f64], next: &[f64], params: LkParams) -> Vec<f64> {
    let n = prev.len();
    if n < 4 || next.len() != n {
        return vec![f64::NAN; n];
    }
    let pyramid = pyramid(prev, next, params.levels.max(1), 16);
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

/// The image method an [`Eye`] measures flow with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    Farneback(FarnebackParams),
    LucasKanade(LkParams),
}

/// One agent's camera (`render.flow = "image"`): it takes a frame at the first tick of each
/// frame period (`camera.rate`), measures the flow from the previous frame to it, and writes that
/// flow into the agent's [`Panorama`] in place of the analytic one, where it stays until the
/// next frame.
///
/// Which neighbour each pixel sees comes from the geometric render of the same frame (the
/// panorama's owners at the pixel centres), standing in for the segmentation that dark robots
/// against white walls make easy; wall pixels are never STMD candidates (the STMD's background
/// suppression). A pixel whose flow could not be measured (a window without texture) is no
/// candidate either, and counts as no flow on the ring.
#[derive(Debug, Clone)]
pub struct Eye {
    camera: LineCamera,
    look: Look,
    method: Method,
    /// Frames per tick, rate·dt (≤ 1).
    frames_per_tick: f64,
    dt: f64,
    derotate: bool,
    /// The sensor noise stream (`Stream::Camera` of the agent).
    rng: ChaCha8Rng,
    /// The last frame: its frame number, its tick and its image.
    last: Option<(u64, u64, Vec<f64>)>,
    /// The last frame's Farnebäck expansion (Farnebäck only): each frame is expanded once.
    expanded: Option<Expansion>,
    /// Flow (rad/s) measured at the last frame; empty before the second.
    measured: Vec<f64>,
}

impl Eye {
    /// Agent `id`'s camera in `scenario`, if its flow is measured on images.
    #[must_use]
    pub fn new(id: AgentId, scenario: &Scenario) -> Option<Self> {
        if scenario.render.flow != FlowForm::Image {
            return None;
        }
        let c = &scenario.camera;
        let seed = c.seed.unwrap_or(scenario.seed);
        let mut walls = ChaCha8Rng::seed_from_u64(stream_seed(seed, Stream::Walls, 0));
        let method = match c.algorithm {
            FlowAlgorithm::Farneback => Method::Farneback(FarnebackParams {
                levels: c.levels as usize,
                window: c.window as usize,
                iterations: c.iterations as usize,
                poly_n: c.poly_n as usize,
                poly_sigma: c.poly_sigma,
            }),
            FlowAlgorithm::LucasKanade => Method::LucasKanade(LkParams {
                window: f64::from(c.window) / 4.0,
                levels: c.levels as usize + 1,
                iterations: c.iterations as usize,
                ..LkParams::default()
            }),
        };
        Some(Self {
            camera: LineCamera {
                pixels: c.pixels as usize,
                oversample: c.oversample as usize,
                radius: scenario.render.radius,
                walls: Texture::seeded(c.wall, c.texture, 6, 24, &mut walls),
                blur: c.blur,
                noise: c.noise,
            },
            look: Look { level: c.wall - c.contrast, stripes: c.stripes, cycles: 6.0 },
            method,
            frames_per_tick: c.rate * scenario.dt,
            dt: scenario.dt,
            derotate: c.derotate,
            rng: ChaCha8Rng::seed_from_u64(stream_seed(seed, Stream::Camera, id)),
            last: None,
            expanded: None,
            measured: Vec::new(),
        })
    }

    /// The frame period tick `tick` falls in.
    fn frame_of(&self, tick: u64) -> u64 {
        // tick·rate·dt is below 2⁶³ for any run's tick; the small offset keeps an exact
        // multiple from rounding down.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let f = (tick as f64 * self.frames_per_tick + 1e-9).floor() as u64;
        f
    }

    /// Whether tick `tick` takes a frame: the first tick of a frame period.
    #[must_use]
    pub fn due(&self, tick: u64) -> bool {
        self.last.as_ref().is_none_or(|(f, t, _)| tick > *t && self.frame_of(tick) > *f)
    }

    /// The camera.
    #[must_use]
    pub fn camera(&self) -> &LineCamera {
        &self.camera
    }

    /// The flow (rad/s) measured at the last frame, one per pixel (`NaN`: not measured);
    /// empty until two frames were taken.
    #[must_use]
    pub fn measured(&self) -> &[f64] {
        &self.measured
    }

    /// Take tick `tick`'s frame of `others` seen from `viewer` and measure the flow since the
    /// previous frame into `panorama`, which must hold the geometric render of this same view
    /// at the camera's pixels.
    pub fn capture(&mut self, tick: u64, viewer: &Pose, others: &[Pose], panorama: &mut Panorama) {
        let look = self.look;
        let image = self.camera.render(viewer, others, |_| look, &mut self.rng);
        // A second frame of the same tick has no interval to measure over.
        let since = self.last.as_ref().filter(|(_, t0, _)| tick > *t0).map(|(_, t0, prev)| (tick - t0, prev));
        let pixels = match self.method {
            Method::Farneback(params) => {
                let expanded = Expansion::new(&image, params);
                let flow = since.and(self.expanded.as_ref()).map(|prev| flow_between(prev, &expanded, params));
                self.expanded = Some(expanded);
                flow
            }
            Method::LucasKanade(params) => since.map(|(_, prev)| lucas_kanade(prev, &image, params)),
        };
        self.measured = match (pixels, since) {
            (Some(flow), Some((ticks, _))) => {
                let per_pixel = TAU / image.len() as f64 / (ticks as f64 * self.dt);
                let turn = if self.derotate { viewer.omega } else { 0.0 };
                flow.iter().map(|u| u * per_pixel + turn).collect()
            }
            _ => Vec::new(),
        };
        let frame = self.frame_of(tick);
        self.last = Some((frame, tick, image));
        let background = if self.derotate { 0.0 } else { -viewer.omega };
        panorama.measured(&self.measured, background);
    }
}

/// How often the STMD on measured flow picks the neighbour the STMD on the analytic flow
/// picks, frame by frame, for every agent of a swarm: the camera of `scenario` against the
/// physical flow of the same disc geometry at the camera's pixels, on the same poses.
#[derive(Debug, Clone)]
pub struct StmdAgreement {
    /// Per agent: its camera and its camera's panorama. The panorama's geometric render carries
    /// the physical flow until the camera writes its measurement over it: the analytic STMD is
    /// taken in between.
    agents: Vec<(AgentId, Eye, Panorama)>,
    /// Agent-frames at which the analytic STMD had a candidate and the camera a measured flow.
    pub compared: u64,
    /// Of those, how many picked the same neighbour.
    pub agreed: u64,
    /// Of those, how many the camera saw no candidate at (no measured pixel on any neighbour).
    pub unseen: u64,
}

impl StmdAgreement {
    /// Every agent of `scenario`, whose `[camera]` is used whatever its `render.flow`, with its
    /// neighbours as discs of `render.radius` (0.10 m if it gives none) whatever its
    /// `render.model`.
    #[must_use]
    pub fn new(scenario: &Scenario) -> Self {
        let mut camera = scenario.clone();
        camera.render.flow = FlowForm::Image;
        camera.render.model = RenderModel::Disc;
        if camera.render.radius <= 0.0 {
            camera.render.radius = 0.10;
        }
        camera.render.pixels = scenario.camera.pixels;
        let agents = (0..scenario.agents)
            .filter_map(|id| Some((id, Eye::new(id, &camera)?, Panorama::new(&camera.render))))
            .collect();
        Self { agents, compared: 0, agreed: 0, unseen: 0 }
    }

    /// Compare on one frame (the frames in tick order).
    pub fn observe(&mut self, frame: &PoseFrame) {
        for (id, eye, seen) in &mut self.agents {
            let Some(me) = frame.get(*id) else { continue };
            if !eye.due(frame.tick) {
                continue;
            }
            seen.render(me, &frame.poses);
            let want = super::stmd(seen.samples()).map(|s| s.neighbour);
            eye.capture(frame.tick, me, &frame.poses, seen);
            if eye.measured().is_empty() {
                continue;
            }
            let Some(want) = want else { continue };
            self.compared += 1;
            match super::stmd(seen.samples()) {
                Some(got) if got.neighbour == want => self.agreed += 1,
                Some(_) => {}
                None => self.unseen += 1,
            }
        }
    }

    /// `agreed / compared` (`NaN` before anything was compared).
    #[must_use]
    pub fn fraction(&self) -> f64 {
        self.agreed as f64 / self.compared as f64
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

    use super::*;
    use crate::perception::farneback::farneback;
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
        measure_with(cam, at, rate, |a, b| lucas_kanade(a, b, params))
    }

    fn measure_with(cam: &LineCamera, at: &[Pose], rate: f64, method: impl Fn(&[f64], &[f64]) -> Vec<f64>) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let later: Vec<Pose> = at.iter().map(|p| advance(p, 1.0 / rate)).collect();
        let a = cam.render(&at[0], at, striped, &mut rng);
        let b = cam.render(&later[0], &later, striped, &mut rng);
        flow_rad_s(&method(&a, &b), rate)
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
    fn a_moving_disc_is_measured_at_its_analytic_flow_by_lucas_kanade() {
        let lk = LkParams::default();
        let reach = 3.0 * lk.window * f64::from(1 << (lk.levels - 1));
        crossing_disc(|a, b| lucas_kanade(a, b, lk), reach, 0.05);
    }

    #[test]
    fn a_moving_disc_is_measured_at_its_analytic_flow_by_farneback() {
        let fb = FarnebackParams::default();
        let reach = (fb.window / 2 + fb.poly_n) as f64 * f64::from(1 << fb.levels);
        crossing_disc(|a, b| farneback(a, b, fb), reach, 0.08);
    }

    /// A still viewer; one neighbour 1 m ahead crossing to the left at 0.1 m/s, turning a
    /// little: its analytic flow near its centre is about +0.1 rad/s, the walls' 0. The flow
    /// `method` measures on the disc's central pixels is within a relative error of the
    /// analytic flow of `coarse` on average (15 % at worst) at P = 360 and 720, and of 1.5 % on
    /// average (5 % at worst) at P = 1440, where the disc spans 46 pixels; the STMD's peak is
    /// within `reach` pixels of the disc.
    fn crossing_disc(method: impl Fn(&[f64], &[f64]) -> Vec<f64>, reach: f64, coarse: f64) {
        let viewer = pose(0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let other = pose(1, 1.0, 0.0, PI / 2.0, 0.1, 0.05);
        let rate = 20.0;
        for pixels in [360, 720, 1440] {
            let cam = camera(pixels);
            let flow = measure_with(&cam, &[viewer, other], rate, &method);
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
            let (mean_tol, worst_tol) = if pixels >= 1440 { (0.015, 0.05) } else { (coarse, 0.15) };
            assert!(
                mean < mean_tol && worst < worst_tol,
                "P = {pixels}: relative error mean {mean:.4}, worst {worst:.4}"
            );
            // The STMD's peak is on the moving disc, or within one window of its edges at the
            // coarsest level (what a pixel's estimate depends on): the background a moving edge
            // covers and uncovers flows too, an image method's own error, which the analytic
            // flow does not have.
            let (_, g, _) = peak(&flow).unwrap();
            let window = reach * TAU / pixels as f64;
            assert!((g - bearing).abs() < half + window, "P = {pixels}: peak at {g}, disc at {bearing} ± {half}");
        }
    }

    #[test]
    fn the_bucketed_renderer_draws_what_testing_every_disc_draws() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for pixels in [90, 360, 641] {
            let cam = camera(pixels);
            // 40 agents in a 3 m square, some overlapping, some close to the viewer.
            let at: Vec<Pose> = (0..40)
                .map(|i| {
                    let (x, y) = (rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5));
                    pose(i, x, y, rng.random_range(-PI..PI), 0.1, 0.0)
                })
                .collect();
            let mut quiet = ChaCha8Rng::seed_from_u64(0);
            for viewer in &at[..5] {
                let fast = cam.render_with(viewer, &at, striped, &mut quiet, true);
                let slow = cam.render_with(viewer, &at, striped, &mut quiet, false);
                assert_eq!(fast, slow, "P = {pixels}, viewer {}", viewer.agent);
            }
        }
    }

    #[test]
    fn stripes_by_chebyshev_are_the_cosine_of_the_body_angle() {
        for cycles in [1.0, 2.0, 5.0, 6.0] {
            let look = Look { level: 0.3, stripes: 0.1, cycles };
            for i in 0..50 {
                let (phi, theta) = (f64::from(i) * 0.37 - 3.0, f64::from(i) * 0.11 - 1.0);
                let (dx, dy) = (0.1 * (phi + theta).cos(), 0.1 * (phi + theta).sin());
                let want = (cycles * phi).cos();
                assert!((look.stripe_at(dx, dy, theta, 0.1) - want).abs() < 1e-9, "{cycles} cycles at φ = {phi}");
            }
        }
    }

    #[test]
    fn the_wall_table_reads_the_texture_within_a_fraction_of_a_grey_level() {
        let walls = camera(90).walls;
        for i in 0..10_000 {
            let alpha = f64::from(i) * 0.001_37 - 7.0;
            let exact = walls.level + walls.waves().iter().map(|&(c, a, p)| a * (c * alpha + p).sin()).sum::<f64>();
            assert!((walls.at(alpha) - exact).abs() < 1e-4, "at {alpha}");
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
