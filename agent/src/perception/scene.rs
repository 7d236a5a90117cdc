//! A uniform grid over one frame's positions, so that a viewer can visit its neighbours nearest
//! ring first and stop once nothing farther can change what it sees.
//!
//! The grid only orders and bounds the work; every value a viewer computes from a pose it
//! visits is computed exactly as the plain renderer computes it, and what it skips is skipped on
//! a bound that holds for every pose it skips (see [`super::Panorama`]).

use stmr_config::scenario::RenderModel;
use stmr_proto::Pose;

/// Below this many poses a viewer renders them all in input order: the grid costs more than
/// it saves.
pub const GRID_MIN_POSES: usize = 64;

/// Relative slack on every bound the grid is used for, far above the rounding of the
/// quantities it bounds (a few ulps).
pub(crate) const SLACK: f64 = 1e-9;

/// The poses of one frame binned into square cells of side `h`.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// The slice it was built from: where it was and how many poses it held.
    origin: usize,
    len: usize,
    /// Every pose's x, y, v and ω are finite (otherwise viewers render plainly).
    finite: bool,
    x0: f64,
    y0: f64,
    h: f64,
    nx: usize,
    ny: usize,
    /// Cell c holds `slots[start[c]..start[c + 1]]`, in input order.
    start: Vec<u32>,
    slots: Vec<u32>,
    /// The positions of `slots`, in the same order (read in cell order, not slot order).
    xs: Vec<f64>,
    ys: Vec<f64>,
    fill: Vec<u32>,
    /// Largest |v| and |ω| of the poses of each cell, and of all of them.
    cell_speed: Vec<f64>,
    cell_spin: Vec<f64>,
    speed: f64,
    spin: f64,
    /// Poses per cell aimed at (0: [`Self::DISC_OCCUPANCY`]).
    occupancy: f64,
}

/// The cells of one Chebyshev ring around a viewer's cell, and how near any point of them is.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ring {
    pub radius: usize,
    /// No point of a cell of this ring is nearer than this to the viewer (m).
    pub nearest: f64,
}

impl Scene {
    /// Poses per cell for discs: larger cells are tested for occlusion less often.
    pub const DISC_OCCUPANCY: f64 = 6.0;
    /// Poses per cell for points: the bounded search stops sooner in smaller cells.
    pub const POINT_OCCUPANCY: f64 = 1.5;

    /// The grid of `poses`, with cells sized for discs. Viewers use it only with this very
    /// slice ([`Self::usable_for`]), which must not change while the scene is in use.
    #[must_use]
    pub fn new(poses: &[Pose]) -> Self {
        let mut scene = Self::default();
        scene.rebuild(poses);
        scene
    }

    /// An empty grid whose cells will be sized for rendering `model`; fill it with
    /// [`Self::rebuild`].
    #[must_use]
    pub fn for_model(model: RenderModel) -> Self {
        let occupancy = match model {
            RenderModel::Disc => Self::DISC_OCCUPANCY,
            RenderModel::Point => Self::POINT_OCCUPANCY,
        };
        Self { occupancy, ..Self::default() }
    }

    /// Rebuild in place for another frame, reusing the buffers.
    pub fn rebuild(&mut self, poses: &[Pose]) {
        self.origin = poses.as_ptr() as usize;
        self.len = poses.len();
        self.finite =
            poses.iter().all(|p| p.x.is_finite() && p.y.is_finite() && p.v.is_finite() && p.omega.is_finite());
        self.start.clear();
        self.slots.clear();
        self.cell_speed.clear();
        self.cell_spin.clear();
        if !self.finite || poses.is_empty() {
            return;
        }
        let (mut xmin, mut xmax, mut ymin, mut ymax) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for p in poses {
            xmin = xmin.min(p.x);
            xmax = xmax.max(p.x);
            ymin = ymin.min(p.y);
            ymax = ymax.max(p.y);
        }
        let (w, hgt) = (xmax - xmin, ymax - ymin);
        let n = poses.len() as f64;
        let k = if self.occupancy > 0.0 { self.occupancy } else { Self::DISC_OCCUPANCY };
        // About k poses per cell over the bounding box, and at least a cell's side of 2/N of
        // the box's longer side (a swarm strung along a line), so that there are at most
        // N/k + N + 1 cells.
        let h = (k * w * hgt / n).sqrt().max(2.0 * w.max(hgt) / n).max(1e-6);
        // w/h ≤ N/2, so the casts are exact and small.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let (nx, ny) = ((w / h).floor() as usize + 1, (hgt / h).floor() as usize + 1);
        (self.x0, self.y0, self.h, self.nx, self.ny) = (xmin, ymin, h, nx, ny);
        let cells = nx * ny;
        self.start.resize(cells + 1, 0);
        self.cell_speed.resize(cells, 0.0);
        self.cell_spin.resize(cells, 0.0);
        self.speed = 0.0;
        self.spin = 0.0;
        for p in poses {
            let c = self.cell_of(p.x, p.y);
            self.start[c + 1] += 1;
            self.cell_speed[c] = self.cell_speed[c].max(p.v.abs());
            self.cell_spin[c] = self.cell_spin[c].max(p.omega.abs());
            self.speed = self.speed.max(p.v.abs());
            self.spin = self.spin.max(p.omega.abs());
        }
        for c in 0..cells {
            self.start[c + 1] += self.start[c];
        }
        self.slots.resize(poses.len(), 0);
        self.xs.resize(poses.len(), 0.0);
        self.ys.resize(poses.len(), 0.0);
        self.fill.clear();
        self.fill.extend_from_slice(&self.start[..cells]);
        for (slot, p) in poses.iter().enumerate() {
            let c = self.cell_of(p.x, p.y);
            // A frame holds at most MAX_AGENTS poses: the slot fits in u32.
            #[allow(clippy::cast_possible_truncation)]
            let s = slot as u32;
            let at = self.fill[c] as usize;
            self.slots[at] = s;
            (self.xs[at], self.ys[at]) = (p.x, p.y);
            self.fill[c] += 1;
        }
    }

    /// Whether this grid was built from `poses` (the same slice) and viewers may use it.
    #[must_use]
    pub fn usable_for(&self, poses: &[Pose]) -> bool {
        self.finite && self.origin == poses.as_ptr() as usize && self.len == poses.len() && self.len >= GRID_MIN_POSES
    }

    /// Largest |v| and |ω| over the frame.
    pub(crate) fn extremes(&self) -> (f64, f64) {
        (self.speed, self.spin)
    }

    fn axis(v: f64, origin: f64, h: f64, n: usize) -> usize {
        // Finite positions inside the bounding box: 0 ≤ u ≤ N/2; the clamp folds rounding.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let i = ((v - origin) / h).floor().max(0.0) as usize;
        i.min(n - 1)
    }

    fn cell_of(&self, x: f64, y: f64) -> usize {
        Self::axis(y, self.y0, self.h, self.ny) * self.nx + Self::axis(x, self.x0, self.h, self.nx)
    }

    /// The viewer's cell (column, row). A viewer outside the box gets the cell of its nearest
    /// point p of the box; ring distances stay lower bounds, since every point of the box is at
    /// least as far from the viewer as from p (projection onto a convex set).
    pub(crate) fn home(&self, x: f64, y: f64) -> (usize, usize) {
        (Self::axis(x, self.x0, self.h, self.nx), Self::axis(y, self.y0, self.h, self.ny))
    }

    /// The rings around `home`, innermost first.
    pub(crate) fn rings(&self, home: (usize, usize)) -> impl Iterator<Item = Ring> + use<> {
        let (cx, cy) = home;
        let last = cx.max(self.nx - 1 - cx).max(cy).max(self.ny - 1 - cy);
        let h = self.h;
        (0..=last).map(move |radius| Ring {
            radius,
            // The viewer is inside its own cell, so a cell r rings out is at least r − 1
            // whole cells away along one axis.
            nearest: radius.saturating_sub(1) as f64 * h * (1.0 - SLACK),
        })
    }

    /// The centre of cell `c`, and the radius of the circle around it that holds the cell.
    pub(crate) fn cell_circle(&self, c: usize) -> (f64, f64, f64) {
        let (i, j) = (c % self.nx, c / self.nx);
        let x = self.x0 + (i as f64 + 0.5) * self.h;
        let y = self.y0 + (j as f64 + 0.5) * self.h;
        (x, y, self.h * std::f64::consts::FRAC_1_SQRT_2 * (1.0 + SLACK))
    }

    /// Visit the non-empty cells of `ring` around `home`:
    /// `visit(cell, slots, their positions, cell speed, cell spin)`.
    pub(crate) fn for_cells(
        &self,
        home: (usize, usize),
        ring: usize,
        mut visit: impl FnMut(usize, &[u32], (&[f64], &[f64]), f64, f64),
    ) {
        let (cx, cy) = (home.0.cast_signed(), home.1.cast_signed());
        let r = ring.cast_signed();
        let (nx, ny) = (self.nx.cast_signed(), self.ny.cast_signed());
        let mut cell = |i: isize, j: isize| {
            if i < 0 || j < 0 || i >= nx || j >= ny {
                return;
            }
            let c = j.cast_unsigned() * self.nx + i.cast_unsigned();
            let (a, b) = (self.start[c] as usize, self.start[c + 1] as usize);
            if a < b {
                visit(c, &self.slots[a..b], (&self.xs[a..b], &self.ys[a..b]), self.cell_speed[c], self.cell_spin[c]);
            }
        };
        if r == 0 {
            cell(cx, cy);
            return;
        }
        for j in (cy - r)..=(cy + r) {
            if j == cy - r || j == cy + r {
                for i in (cx - r)..=(cx + r) {
                    cell(i, j);
                }
            } else {
                cell(cx - r, j);
                cell(cx + r, j);
            }
        }
    }
}
