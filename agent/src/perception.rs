//! Perception: the agent's 360° panorama, the optic flow on it, and the STMD. The flow is
//! computed from the neighbours' poses here, or measured on rendered camera images by
//! [`camera`] (`render.flow = "image"`, with [`farneback`] or Lucas–Kanade).
//!
//! Conventions (SPEC §5): world frame x, y (m), heading θ CCW from +x; body azimuth γ CCW from the
//! heading, wrapped to (−π, π]; pixel k of P sits at γ_k = −π + (k + ½)·2π/P. Flow is the angular
//! velocity (rad/s, CCW positive) of the imaged world point relative to the body:
//! Q̇ = −θ̇_a + μ·e⊥(β)·(v_q − v_a), with β the world bearing of the imaged point q, μ = 1/|q − p_a|,
//! e⊥(β) = (−sin β, cos β) and v_q = v_b + θ̇_b·(q − p_b)⊥ the velocity of that material point.

pub mod camera;
pub mod farneback;
pub mod scene;

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, TAU};

use stmr_config::scenario::{FlowForm, Render, RenderModel};
use stmr_proto::{AgentId, Pose, wrap_angle};

pub use scene::Scene;
use scene::{GRID_MIN_POSES, SLACK};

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
    flow_with(form, viewer, viewer.velocity(), target, target.velocity(), qx, qy)
}

/// [`point_flow`] with both centres' world velocities given (computed once per body).
fn flow_with(form: FlowForm, viewer: &Body, va: (f64, f64), target: &Body, vb: (f64, f64), qx: f64, qy: f64) -> f64 {
    let (dx, dy) = (qx - viewer.x, qy - viewer.y);
    let range = dx.hypot(dy);
    let (ex, ey) = (-dy / range, dx / range); // e⊥(β)
    let (vax, vay) = va;
    let (vbx, vby) = vb;
    match form {
        FlowForm::Physical | FlowForm::Image => {
            // Material point velocity includes the target's spin about its centre.
            let vqx = vbx - target.omega * (qy - target.y);
            let vqy = vby + target.omega * (qx - target.x);
            -viewer.omega + (ex * (vqx - vax) + ey * (vqy - vay)) / range
        }
        FlowForm::Printed => {
            // Eq. 2 as printed: −θ̇_a − μθ̇_b + μ{Δẋ sin γ − Δẏ cos γ}, γ the body azimuth
            // β − θ_a beside world-frame velocities (the frames mixed as in the paper).
            let mu = 1.0 / range;
            let (sa, ca) = viewer.theta.sin_cos();
            let (sb, cb) = (-ex, ey); // sin β, cos β
            let (sg, cg) = (sb * ca - cb * sa, cb * ca + sb * sa);
            -viewer.omega - mu * target.omega + mu * ((vbx - vax) * sg - (vby - vay) * cg)
        }
    }
}

/// ⌈q⌉ of a positive q below 2⁵³, without a libm call (NaN gives 0).
fn ceil_count(q: f64) -> usize {
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let t = q as usize;
    if (t as f64) < q { t + 1 } else { t }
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
    // u ∈ (0, P]: the truncating cast is its floor (NaN gives 0), and the `min` folds γ = π
    // onto the last pixel.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let k = u as usize;
    k.min(pixels - 1)
}

const NONE: u32 = u32::MAX;

/// Pixels per block of [`Panorama`]'s coarse depth bounds.
const BLOCK: usize = 8;

/// The rendered retina of one agent. Buffers are reused between frames.
#[derive(Debug, Clone)]
pub struct Panorama {
    model: RenderModel,
    form: FlowForm,
    radius: f64,
    gamma: Vec<f64>,
    depth: Vec<f64>,
    /// The largest depth of each run of [`BLOCK`] pixels, as of the start of a ring.
    block: Vec<f64>,
    owner: Vec<u32>,
    qx: Vec<f64>,
    qy: Vec<f64>,
    flow: Vec<f64>,
    samples: Vec<Sample>,
    background: f64,
    /// The grid over the frame when the caller has none to share.
    own: Option<Box<Scene>>,
    /// Pixels per radian, P / 2π.
    per_radian: f64,
    /// The slots that owned a pixel after the last grid render, drawn first next time: they
    /// are most likely what the viewer sees again, and the nearer the depths are early, the
    /// more the culling skips. Only the amount of work depends on them.
    seen: Vec<u32>,
    /// One bit per slot of the frame: already drawn this render.
    drawn: Vec<u64>,
    /// One bit per slot: already in `seen`.
    listed: Vec<u64>,
    /// A depth fell since the blocks were last refreshed.
    dirty: bool,
    stats: RenderStats,
}

/// What the last render did, to see what the culling saves.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RenderStats {
    /// Poses rendered with a grid (0: the plain renderer, or the point model).
    pub grid_poses: u32,
    /// Discs whose pixels were computed (the plain renderer computes every one).
    pub discs_drawn: u32,
    /// Points whose bearing and flow were computed by [`Panorama::peak_in`] with a grid.
    pub points_sampled: u32,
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
            block: vec![f64::INFINITY; p.div_ceil(BLOCK)],
            owner: vec![NONE; p],
            qx: vec![0.0; p],
            qy: vec![0.0; p],
            flow: vec![0.0; p],
            samples: Vec::new(),
            background: 0.0,
            own: Some(Box::new(Scene::for_model(render.model))),
            per_radian: p as f64 / TAU,
            seen: Vec::new(),
            drawn: Vec::new(),
            listed: Vec::new(),
            dirty: true,
            stats: RenderStats::default(),
        }
    }

    /// Render what `viewer` sees of `others` (the viewer itself, by id, is skipped).
    pub fn render(&mut self, viewer: &Pose, others: &[Pose]) {
        self.render_in(viewer, others, None);
    }

    /// [`Self::render`] with a grid over `others` that the caller built once for all its
    /// viewers (`scene`, ignored unless built from this very slice).
    ///
    /// With 64 poses or more the discs are drawn nearest ring first, and a disc, or a pixel of
    /// one, is skipped when every pixel it could touch already holds something nearer than any
    /// point of it. Nothing else changes, and equal ranges go to the earlier pose as in input
    /// order, so the result is bit for bit [`Self::render_plain`]'s.
    pub fn render_in(&mut self, viewer: &Pose, others: &[Pose], scene: Option<&Scene>) {
        self.render_with(viewer, others, scene, true);
    }

    /// The reference renderer: every pose, in input order, with no grid and no culling.
    pub fn render_plain(&mut self, viewer: &Pose, others: &[Pose]) {
        self.render_with(viewer, others, None, false);
    }

    fn render_with(&mut self, viewer: &Pose, others: &[Pose], scene: Option<&Scene>, culled: bool) {
        let me = Body::from(viewer);
        self.background = -me.omega;
        self.samples.clear();
        match self.model {
            RenderModel::Point => self.render_points(viewer.agent, &me, others),
            RenderModel::Disc => {
                self.clear_ring();
                match if culled { self.grid(viewer, others, scene) } else { None } {
                    Some(grid) => {
                        self.discs_by_ring(viewer.agent, &me, others, grid.scene());
                        self.keep(grid);
                    }
                    None => {
                        for slot in 0..others.len() {
                            self.draw_disc(viewer.agent, &me, others, slot, f64::NEG_INFINITY);
                        }
                    }
                }
                self.finish_ring(&me, others);
            }
        }
    }

    /// The STMD's winner for `viewer` ([`stmd`] of what [`Self::render_in`] would sample).
    ///
    /// The disc model renders the whole ring. The point model with a grid looks only as far as
    /// a neighbour could still beat the best flow found so far (|Q̇| ≤ |θ̇_a| + (|v_a| + |v_b|
    /// [+ |θ̇_b| for the printed form]) / range) and leaves [`Self::samples`] empty: a
    /// controller then takes its tracked target from the pose, which for points is the same
    /// sample bit for bit.
    pub fn peak_in(&mut self, viewer: &Pose, others: &[Pose], scene: Option<&Scene>) -> Option<Sample> {
        if self.model == RenderModel::Disc {
            self.render_in(viewer, others, scene);
            return stmd(&self.samples).copied();
        }
        let me = Body::from(viewer);
        self.background = -me.omega;
        self.samples.clear();
        self.stats = RenderStats::default();
        match self.grid(viewer, others, scene) {
            Some(grid) => {
                let (best, sampled) = self.point_peak(viewer.agent, &me, others, grid.scene());
                self.keep(grid);
                // At most MAX_AGENTS poses.
                #[allow(clippy::cast_possible_truncation)]
                let n = others.len() as u32;
                self.stats = RenderStats { grid_poses: n, discs_drawn: 0, points_sampled: sampled };
                best
            }
            None => {
                self.render_points(viewer.agent, &me, others);
                stmd(&self.samples).copied()
            }
        }
    }

    /// The grid to render with: the caller's when it is of this frame, else our own rebuilt,
    /// none below [`GRID_MIN_POSES`] or with a non-finite value in the frame.
    fn grid<'a>(&mut self, viewer: &Pose, others: &[Pose], scene: Option<&'a Scene>) -> Option<Grid<'a>> {
        let finite = |b: &Body| {
            b.x.is_finite() && b.y.is_finite() && b.theta.is_finite() && b.v.is_finite() && b.omega.is_finite()
        };
        if others.len() < GRID_MIN_POSES || !finite(&Body::from(viewer)) {
            return None;
        }
        if let Some(s) = scene.filter(|s| s.usable_for(others)) {
            return Some(Grid::Shared(s));
        }
        // Taken out while it is drawn with, and put back by `keep` (always there between
        // renders).
        let mut own = self.own.take()?;
        own.rebuild(others);
        if own.usable_for(others) {
            Some(Grid::Own(own))
        } else {
            self.own = Some(own);
            None
        }
    }

    /// Put our own grid back for the next frame.
    fn keep(&mut self, grid: Grid<'_>) {
        if let Grid::Own(s) = grid {
            self.own = Some(s);
        }
    }

    fn render_points(&mut self, id: AgentId, me: &Body, others: &[Pose]) {
        let va = me.velocity();
        for p in others.iter().filter(|p| p.agent != id) {
            if let Some(s) = self.point_sample(me, va, p) {
                self.samples.push(s);
            }
        }
    }

    /// The sample of neighbour `p` seen by `me` (whose world velocity is `va`).
    fn point_sample(&self, me: &Body, va: (f64, f64), p: &Pose) -> Option<Sample> {
        let (dx, dy) = (p.x - me.x, p.y - me.y);
        let range = dx.hypot(dy);
        if range.is_nan() || range < MIN_RANGE {
            return None;
        }
        let target = Body::from(p);
        Some(Sample {
            gamma: wrap_angle(dy.atan2(dx) - me.theta),
            flow: flow_with(self.form, me, va, &target, target.velocity(), p.x, p.y),
            neighbour: p.agent,
            range,
            qx: p.x,
            qy: p.y,
        })
    }

    fn point_peak(&self, id: AgentId, me: &Body, others: &[Pose], scene: &Scene) -> (Option<Sample>, u32) {
        let mut sampled = 0;
        let (speed, spin) = scene.extremes();
        let spun = |w: f64| if self.form == FlowForm::Printed { w } else { 0.0 };
        // Nothing at range ≥ `near` with speed ≤ `v` and spin ≤ `w` can have |Q̇| above this.
        let bound = |near: f64, v: f64, w: f64| me.omega.abs() + (me.v.abs() + v + spun(w)) / near;
        let beaten =
            |b: f64, best: &Option<(Sample, u32)>| best.is_some_and(|(s, _)| b * (1.0 + SLACK) + SLACK < s.flow.abs());
        let home = scene.home(me.x, me.y);
        let va = me.velocity();
        let mut best: Option<(Sample, u32)> = None;
        for ring in scene.rings(home) {
            if ring.nearest > 0.0 && beaten(bound(ring.nearest, speed, spin), &best) {
                break;
            }
            scene.for_cells(home, ring.radius, |_, slots, _, v, w| {
                if ring.nearest > 0.0 && beaten(bound(ring.nearest, v, w), &best) {
                    return;
                }
                for &slot in slots {
                    let p = &others[slot as usize];
                    if p.agent == id {
                        continue;
                    }
                    sampled += 1;
                    let Some(s) = self.point_sample(me, va, p) else { continue };
                    // [`stmd`] keeps the earliest of samples neither of which is better.
                    let take = match &best {
                        None => true,
                        Some((b, bslot)) => better(&s, b) || (!better(b, &s) && slot < *bslot),
                    };
                    if take {
                        best = Some((s, slot));
                    }
                }
            });
        }
        (best.map(|(s, _)| s), sampled)
    }

    fn clear_ring(&mut self) {
        self.stats = RenderStats::default();
        self.depth.fill(f64::INFINITY);
        self.owner.fill(NONE);
    }

    /// What the last render did.
    #[must_use]
    pub fn stats(&self) -> RenderStats {
        self.stats
    }

    fn discs_by_ring(&mut self, id: AgentId, me: &Body, others: &[Pose], scene: &Scene) {
        // At most MAX_AGENTS poses.
        #[allow(clippy::cast_possible_truncation)]
        let n = others.len() as u32;
        self.stats.grid_poses = n;
        let rho = self.radius;
        let home = scene.home(me.x, me.y);
        self.drawn.clear();
        self.drawn.resize(others.len().div_ceil(64), 0);
        let seen = std::mem::take(&mut self.seen);
        for &slot in seen.iter().filter(|&&s| (s as usize) < others.len()) {
            let slot = slot as usize;
            let b = &others[slot];
            let d = (b.x - me.x).hypot(b.y - me.y);
            self.draw_disc(id, me, others, slot, self.nearest_range(d));
            self.drawn[slot / 64] |= 1 << (slot % 64);
        }
        self.seen = seen;
        self.dirty = true;
        let mut farthest = f64::INFINITY;
        for ring in scene.rings(home) {
            // Depths only fall while we draw, so the blocks' maxima stay upper bounds
            // through the ring.
            if self.dirty {
                farthest = self.refresh_blocks();
                self.dirty = false;
            }
            if self.nearest_range(ring.nearest) > farthest {
                break;
            }
            scene.for_cells(home, ring.radius, |cell, slots, (xs, ys), _, _| {
                if ring.radius >= 2 {
                    let (x, y, r) = scene.cell_circle(cell);
                    let (cx, cy) = (x - me.x, y - me.y);
                    let d = (cx * cx + cy * cy).sqrt();
                    let near = self.nearest_range(d - r);
                    if near > 0.0 && self.window_hidden(cx, cy, (r + rho) / d, near, me.theta, true) {
                        return;
                    }
                }
                for ((&slot, &x), &y) in slots.iter().zip(xs).zip(ys) {
                    let slot = slot as usize;
                    if self.drawn[slot / 64] & (1 << (slot % 64)) != 0 {
                        continue;
                    }
                    let (cx, cy) = (x - me.x, y - me.y);
                    let d = (cx * cx + cy * cy).sqrt();
                    let near = self.nearest_range(d);
                    if near > 0.0 && rho < d && self.window_hidden(cx, cy, rho / d, near, me.theta, false) {
                        continue;
                    }
                    self.draw_disc(id, me, others, slot, near);
                }
            });
        }
        self.seen.clear();
        self.listed.clear();
        self.listed.resize(others.len().div_ceil(64), 0);
        for &o in &self.owner {
            let i = o as usize;
            if o != NONE && self.listed[i / 64] & (1 << (i % 64)) == 0 {
                self.listed[i / 64] |= 1 << (i % 64);
                self.seen.push(o);
            }
        }
    }

    /// Recompute every block's largest depth; returns the largest of all (∞ while a pixel sees
    /// nothing).
    fn refresh_blocks(&mut self) -> f64 {
        let mut farthest: f64 = 0.0;
        for (m, chunk) in self.block.iter_mut().zip(self.depth.chunks(BLOCK)) {
            *m = chunk.iter().fold(0.0, |a: f64, &z| a.max(z));
            farthest = farthest.max(*m);
        }
        farthest
    }

    /// A lower bound on the range any pixel can get from a disc whose centre is `d` away,
    /// below d − ρ by far more than the rounding of the ranges [`Self::draw_disc`] computes.
    fn nearest_range(&self, d: f64) -> f64 {
        d - self.radius - SLACK * (1.0 + d)
    }

    /// Whether every pixel that something within the angle asin(`sine`) of direction (cx, cy)
    /// could touch already holds something nearer than `near`: pixel by pixel, or by the
    /// blocks' maxima. Uses a rough bearing and tan(asin s) ≥ asin s, widened to cover both.
    fn window_hidden(&self, cx: f64, cy: f64, sine: f64, near: f64, theta: f64, blocks: bool) -> bool {
        if sine >= 1.0 || sine.is_nan() {
            return false;
        }
        let p = self.gamma.len();
        let dgamma = TAU / p as f64;
        // asin s ≤ tan(asin s) = s / √(1 − s²) ≤ s·(1 + s²) for s² ≤ ½.
        let s2 = sine * sine;
        let alpha = if s2 <= 0.5 { sine * (1.0 + s2) } else { sine / (1.0 - s2).sqrt() };
        let reach = alpha + 0.5 * dgamma + ROUGH_ATAN2_ERROR;
        if 2.0 * reach >= TAU - 4.0 * dgamma || reach.is_nan() {
            return false;
        }
        // u + 3P > 0 and reach / Δ < P: the truncating casts are floors and exact.
        let u = (rough_atan2(cy, cx) - theta + PI) * self.per_radian + 3.0 * p as f64;
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let (centre, half) = (u as usize, (reach * self.per_radian) as usize + 2);
        let mut k = (centre + p - half) % p;
        let mut left = 2 * half + 1;
        while left > 0 {
            if blocks {
                let m = self.block[k / BLOCK];
                if m >= near || m.is_nan() {
                    return false;
                }
                let step = (BLOCK - k % BLOCK).min(p - k);
                left = left.saturating_sub(step);
                k += step;
            } else {
                let z = self.depth[k];
                if z >= near || z.is_nan() {
                    return false;
                }
                left -= 1;
                k += 1;
            }
            if k == p {
                k = 0;
            }
        }
        true
    }

    /// Draw disc `slot` of `others` on the ring: every pixel whose interval overlaps its image
    /// takes it if it is nearer than what the pixel holds (equal: if it comes earlier in
    /// `others`). Pixels already holding something nearer than `near` are not computed.
    fn draw_disc(&mut self, id: AgentId, me: &Body, others: &[Pose], slot: usize, near: f64) {
        let b = &others[slot];
        if b.agent == id {
            return;
        }
        let p = self.gamma.len();
        let dgamma = TAU / p as f64;
        let rho = self.radius;
        let (cx, cy) = (b.x - me.x, b.y - me.y);
        let d = cx.hypot(cy);
        if d.is_nan() || d < MIN_RANGE {
            return;
        }
        self.stats.discs_drawn += 1;
        let psi = wrap_angle(cy.atan2(cx) - me.theta);
        let inside = d <= rho;
        let alpha = if inside { PI } else { (rho / d).asin() };
        let reach = alpha + 0.5 * dgamma;
        // Pixels whose interval [γ_k ± Δ/2] overlaps the disc's image [ψ ± α]: a disc is
        // never lost between pixel centres, however small.
        let half = ceil_count(reach / dgamma) + 1;
        let centre = pixel_of(psi, p);
        let count = (2 * half + 1).min(p);
        let first = if count == p { 0 } else { centre + p - half };
        // `others` is a frame of at most MAX_AGENTS entries, so the slot fits in u32.
        #[allow(clippy::cast_possible_truncation)]
        let s = slot as u32;
        let mut k = first % p;
        for _ in 0..count {
            let this = k;
            k = if k + 1 == p { 0 } else { k + 1 };
            let k = this;
            let off = wrap_angle(self.gamma[k] - psi);
            if off.abs() > reach || self.depth[k] < near {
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
            if range < self.depth[k] || (range == self.depth[k] && s < self.owner[k]) {
                self.dirty = true;
                self.depth[k] = range;
                self.owner[k] = s;
                self.qx[k] = qx;
                self.qy[k] = qy;
            }
        }
    }

    fn finish_ring(&mut self, me: &Body, others: &[Pose]) {
        let p = self.gamma.len();
        let va = me.velocity();
        // The owner of the previous pixel, its body and velocity (neighbouring pixels mostly
        // see the same disc).
        let mut last: Option<(u32, Body, (f64, f64))> = None;
        for k in 0..p {
            let o = self.owner[k];
            if o == NONE {
                self.flow[k] = self.background;
                continue;
            }
            let b = &others[o as usize];
            let (body, vb) = match last {
                Some((lo, body, vb)) if lo == o => (body, vb),
                _ => {
                    let body = Body::from(b);
                    let vb = body.velocity();
                    last = Some((o, body, vb));
                    (body, vb)
                }
            };
            let f = if self.depth[k] >= MIN_RANGE {
                flow_with(self.form, me, va, &body, vb, self.qx[k], self.qy[k])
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

    /// Put measured flow (rad/s, one per pixel; `NaN` where not measured) in place of the
    /// analytic flow of the last render: the ring takes it (0 where not measured), each sample
    /// takes its pixel's, and a sample whose pixel was not measured is dropped (all of them when
    /// `flow` is empty, before a camera's second frame). `background` is the flow a wall pixel
    /// has.
    pub fn measured(&mut self, flow: &[f64], background: f64) {
        let p = self.gamma.len();
        self.background = background;
        if flow.len() != p {
            self.samples.clear();
            self.flow.fill(0.0);
            return;
        }
        for (ring, &f) in self.flow.iter_mut().zip(flow) {
            *ring = if f.is_finite() { f } else { 0.0 };
        }
        self.samples.retain_mut(|s| {
            let f = flow[pixel_of(s.gamma, p)];
            s.flow = f;
            f.is_finite()
        });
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

/// The grid a render uses: the caller's, or the panorama's own, taken out while it draws.
enum Grid<'a> {
    Shared(&'a Scene),
    Own(Box<Scene>),
}

impl Grid<'_> {
    fn scene(&self) -> &Scene {
        match self {
            Grid::Shared(s) => s,
            Grid::Own(s) => s,
        }
    }
}

/// Largest error of [`rough_atan2`] (rad), with margin: its polynomial is within 0.0015.
const ROUGH_ATAN2_ERROR: f64 = 0.005;

/// atan2 to within [`ROUGH_ATAN2_ERROR`], without a libm call: only to bound which pixels a
/// disc can reach.
fn rough_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (a, steep) = if ay > ax { (ax / ay, true) } else { (ay / ax, false) };
    let mut r = FRAC_PI_4 * a - a * (a - 1.0) * (0.2447 + 0.0663 * a);
    if steep {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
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

#[cfg(test)]
mod tests {
    use super::{ROUGH_ATAN2_ERROR, ceil_count, rough_atan2};

    #[test]
    fn the_rough_bearing_is_within_its_stated_error_everywhere() {
        let mut worst: f64 = 0.0;
        for i in 0..200_000 {
            let a = f64::from(i) / 200_000.0 * std::f64::consts::TAU;
            for r in [1e-6, 0.3, 7.0, 1e4] {
                let (x, y) = (r * a.cos(), r * a.sin());
                let e = stmr_proto::wrap_angle(rough_atan2(y, x) - y.atan2(x)).abs();
                worst = worst.max(e);
            }
        }
        // The polynomial's own error is 0.0015 rad; the margin used is over three times that.
        assert!(worst < 0.0016, "worst error {worst}");
        const { assert!(0.0016 < ROUGH_ATAN2_ERROR / 3.0) };
    }

    #[test]
    fn ceil_count_is_ceil() {
        for q in [1e-9_f64, 0.5, 1.0, 1.0 + 1e-15, 2.999_999, 3.0, 1e6 + 0.5] {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let want = q.ceil() as usize;
            assert_eq!(ceil_count(q), want, "{q}");
        }
    }
}
