//! Perception: the agent's 360° panorama, the optic flow on it, and the STMD.
//!
//! Conventions (SPEC §5): world frame x, y (m), heading θ CCW from +x; body azimuth γ CCW from the
//! heading, wrapped to (−π, π]; pixel k of P sits at γ_k = −π + (k + ½)·2π/P. Flow is the angular
//! velocity (rad/s, CCW positive) of the imaged world point relative to the body:
//! Q̇ = −θ̇_a + μ·e⊥(β)·(v_q − v_a), with β the world bearing of the imaged point q, μ = 1/|q − p_a|,
//! e⊥(β) = (−sin β, cos β) and v_q = v_b + θ̇_b·(q − p_b)⊥ the velocity of that material point.

use std::f64::consts::{PI, TAU};

use stmr_config::scenario::{FlowForm, Render, RenderModel};
use stmr_proto::{AgentId, Pose, wrap_angle};

/// Neighbours closer than this to the viewer's centre have no defined bearing and are ignored.
pub const MIN_RANGE: f64 = 1e-9;

/// One place on the retina that sees a neighbour: a pixel (disc model) or a bearing (point model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Body azimuth (rad): the pixel centre (disc model) or the exact bearing (point model).
    pub gamma: f64,
    /// Optic flow (rad/s).
    pub flow: f64,
    /// The neighbour imaged there.
    pub neighbour: AgentId,
    /// Range to the imaged point (m).
    pub range: f64,
    /// The imaged world point.
    pub qx: f64,
    pub qy: f64,
}

/// Kinematic state of a body: position, heading, forward speed, turn rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub v: f64,
    pub omega: f64,
}

impl From<&Pose> for Body {
    fn from(p: &Pose) -> Self {
        Self { x: p.x, y: p.y, theta: p.theta, v: p.v, omega: p.omega }
    }
}

impl Body {
    /// World-frame velocity of the centre.
    #[must_use]
    pub fn velocity(&self) -> (f64, f64) {
        (self.v * self.theta.cos(), self.v * self.theta.sin())
    }
}

/// Flow of the world point (qx, qy), a material point of `target`, seen by `viewer`.
#[must_use]
pub fn point_flow(form: FlowForm, viewer: &Body, target: &Body, qx: f64, qy: f64) -> f64 {
    let (dx, dy) = (qx - viewer.x, qy - viewer.y);
    let range = dx.hypot(dy);
    let (ex, ey) = (-dy / range, dx / range); // e⊥(β)
    let (vax, vay) = viewer.velocity();
    let (vbx, vby) = target.velocity();
    match form {
        FlowForm::Physical => {
            // Material point velocity includes the target's spin about its centre.
            let vqx = vbx - target.omega * (qy - target.y);
            let vqy = vby + target.omega * (qx - target.x);
            -viewer.omega + (ex * (vqx - vax) + ey * (vqy - vay)) / range
        }
        FlowForm::Printed => {
            // Eq. 2 as printed, with the world bearing β: −θ̇_a − μθ̇_b + μ{Δẋ sin β − Δẏ cos β}.
            let mu = 1.0 / range;
            -viewer.omega - mu * target.omega - mu * (ex * (vbx - vax) + ey * (vby - vay))
        }
    }
}

/// Azimuth of pixel `k` of `pixels`.
#[must_use]
pub fn pixel_azimuth(k: usize, pixels: usize) -> f64 {
    -PI + (k as f64 + 0.5) * TAU / pixels as f64
}

/// The pixel whose angular interval contains azimuth `gamma`.
#[must_use]
pub fn pixel_of(gamma: f64, pixels: usize) -> usize {
    let u = (wrap_angle(gamma) + PI) / TAU * pixels as f64;
    // u ∈ (0, P]; the cast saturates and the `min` folds γ = π onto the last pixel.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let k = u.floor() as usize;
    k.min(pixels - 1)
}

const NONE: u32 = u32::MAX;

/// The rendered retina of one agent. Buffers are reused between frames.
#[derive(Debug, Clone)]
pub struct Panorama {
    model: RenderModel,
    form: FlowForm,
    radius: f64,
    gamma: Vec<f64>,
    depth: Vec<f64>,
    owner: Vec<u32>,
    qx: Vec<f64>,
    qy: Vec<f64>,
    flow: Vec<f64>,
    samples: Vec<Sample>,
    background: f64,
}

impl Panorama {
    /// A retina with the scenario's rendering settings.
    #[must_use]
    pub fn new(render: &Render) -> Self {
        let p = render.pixels as usize;
        Self {
            model: render.model,
            form: render.flow,
            radius: render.radius,
            gamma: (0..p).map(|k| pixel_azimuth(k, p)).collect(),
            depth: vec![f64::INFINITY; p],
            owner: vec![NONE; p],
            qx: vec![0.0; p],
            qy: vec![0.0; p],
            flow: vec![0.0; p],
            samples: Vec::new(),
            background: 0.0,
        }
    }

    /// Render what `viewer` sees of `others` (the viewer itself, by id, is skipped).
    pub fn render(&mut self, viewer: &Pose, others: &[Pose]) {
        let me = Body::from(viewer);
        self.background = -me.omega;
        self.samples.clear();
        match self.model {
            RenderModel::Point => self.render_points(viewer.agent, &me, others),
            RenderModel::Disc => self.render_discs(viewer.agent, &me, others),
        }
    }

    fn render_points(&mut self, id: AgentId, me: &Body, others: &[Pose]) {
        for p in others.iter().filter(|p| p.agent != id) {
            let (dx, dy) = (p.x - me.x, p.y - me.y);
            let range = dx.hypot(dy);
            if range.is_nan() || range < MIN_RANGE {
                continue;
            }
            let target = Body::from(p);
            self.samples.push(Sample {
                gamma: wrap_angle(dy.atan2(dx) - me.theta),
                flow: point_flow(self.form, me, &target, p.x, p.y),
                neighbour: p.agent,
                range,
                qx: p.x,
                qy: p.y,
            });
        }
    }

    fn render_discs(&mut self, id: AgentId, me: &Body, others: &[Pose]) {
        let p = self.gamma.len();
        let dgamma = TAU / p as f64;
        let rho = self.radius;
        self.depth.fill(f64::INFINITY);
        self.owner.fill(NONE);
        for (slot, b) in others.iter().enumerate() {
            if b.agent == id {
                continue;
            }
            let (cx, cy) = (b.x - me.x, b.y - me.y);
            let d = cx.hypot(cy);
            if d.is_nan() || d < MIN_RANGE {
                continue;
            }
            let psi = wrap_angle(cy.atan2(cx) - me.theta);
            let inside = d <= rho;
            let alpha = if inside { PI } else { (rho / d).asin() };
            let reach = alpha + 0.5 * dgamma;
            // Pixels whose interval [γ_k ± Δ/2] overlaps the disc's image [ψ ± α]: a disc is
            // never lost between pixel centres, however small.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let half = (reach / dgamma).ceil() as usize + 1;
            let centre = pixel_of(psi, p);
            let count = (2 * half + 1).min(p);
            let first = if count == p { 0 } else { centre + p - half };
            for j in 0..count {
                let k = (first + j) % p;
                let off = wrap_angle(self.gamma[k] - psi);
                if off.abs() > reach {
                    continue;
                }
                let (qx, qy, range) = if off.abs() <= alpha {
                    // The pixel's central ray hits the disc: nearest intersection (far one when
                    // the viewer's centre is inside the disc).
                    let beta = me.theta + self.gamma[k];
                    let (ux, uy) = (beta.cos(), beta.sin());
                    let along = ux * cx + uy * cy;
                    let disc = (rho * rho - (d * d - along * along)).max(0.0).sqrt();
                    let t = if inside { along + disc } else { along - disc };
                    (me.x + t * ux, me.y + t * uy, t)
                } else {
                    // Partly covered pixel: it images the disc's silhouette edge (tangent point).
                    let edge = psi + alpha.copysign(off);
                    let beta = me.theta + edge;
                    let t = (d * d - rho * rho).max(0.0).sqrt();
                    (me.x + t * beta.cos(), me.y + t * beta.sin(), t)
                };
                if range < self.depth[k] {
                    self.depth[k] = range;
                    // `others` is a frame of at most MAX_AGENTS entries, so the slot fits in u32.
                    #[allow(clippy::cast_possible_truncation)]
                    let s = slot as u32;
                    self.owner[k] = s;
                    self.qx[k] = qx;
                    self.qy[k] = qy;
                }
            }
        }
        for k in 0..p {
            let o = self.owner[k];
            if o == NONE {
                self.flow[k] = self.background;
                continue;
            }
            let b = &others[o as usize];
            let f = if self.depth[k] >= MIN_RANGE {
                point_flow(self.form, me, &Body::from(b), self.qx[k], self.qy[k])
            } else {
                self.background
            };
            self.flow[k] = f;
            self.samples.push(Sample {
                gamma: self.gamma[k],
                flow: f,
                neighbour: b.agent,
                range: self.depth[k],
                qx: self.qx[k],
                qy: self.qy[k],
            });
        }
    }

    /// Everything that sees a neighbour, in pixel (disc) or input (point) order.
    #[must_use]
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    /// Flow of every pixel of the ring (disc model; background pixels carry −θ̇_a).
    #[must_use]
    pub fn ring_flow(&self) -> &[f64] {
        &self.flow
    }

    /// Pixel azimuths γ_k.
    #[must_use]
    pub fn azimuths(&self) -> &[f64] {
        &self.gamma
    }

    /// Flow of a background pixel: −θ̇_a.
    #[must_use]
    pub fn background_flow(&self) -> f64 {
        self.background
    }
}

/// Order of STMD preference: larger |flow|, then smaller |γ|, then lower id, then smaller γ.
fn better(a: &Sample, b: &Sample) -> bool {
    let (fa, fb) = (a.flow.abs(), b.flow.abs());
    if fa != fb {
        return fa > fb;
    }
    let (ga, gb) = (a.gamma.abs(), b.gamma.abs());
    if ga != gb {
        return ga < gb;
    }
    if a.neighbour != b.neighbour {
        return a.neighbour < b.neighbour;
    }
    a.gamma < b.gamma
}

/// The STMD (paper Eq. 1): y₁ = max |Q̇| over samples that see a neighbour, y₂ = γ at the argmax.
/// Returns the winning sample, `None` when nothing is seen.
#[must_use]
pub fn stmd(samples: &[Sample]) -> Option<&Sample> {
    samples.iter().fold(None, |best, s| match best {
        Some(b) if !better(s, b) => Some(b),
        _ => Some(s),
    })
}

/// The strongest sample on one neighbour (same order as [`stmd`]).
#[must_use]
pub fn strongest_on(samples: &[Sample], neighbour: AgentId) -> Option<&Sample> {
    samples.iter().filter(|s| s.neighbour == neighbour).fold(None, |best, s| match best {
        Some(b) if !better(s, b) => Some(b),
        _ => Some(s),
    })
}
