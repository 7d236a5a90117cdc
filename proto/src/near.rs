//! Neighbourhoods within a vision range: which poses of a frame an agent can see, found through
//! a grid of cells a little wider than the range. The answer is [`within`]'s, pose for pose; the
//! grid only saves the pairs that cannot be near.

use crate::msg::{AgentId, Pose, PoseFrame};

/// `frame` as agent `id` sees it with a vision range: itself and the poses whose centre is within
/// `range` of its own, in the frame's order. Without a pose of `id`, the frame as it is.
#[must_use]
pub fn within(frame: &PoseFrame, id: AgentId, range: f64) -> PoseFrame {
    let Some(me) = frame.get(id) else { return frame.clone() };
    let poses = frame.poses.iter().filter(|p| near(p, me, id, range)).copied().collect();
    PoseFrame { tick: frame.tick, stamp: frame.stamp, poses }
}

/// The one test every path uses, so that the grid and the plain filter agree bit for bit.
fn near(p: &Pose, me: &Pose, id: AgentId, range: f64) -> bool {
    p.agent == id || (p.x - me.x).hypot(p.y - me.y) <= range
}

/// Cells this many times the range wide: a pair within the range is then in the same or an
/// adjacent cell, with a margin far above the rounding of `x / cell`.
const CELL_OF_RANGE: f64 = 1.0 + 1e-6;

/// Cell indices beyond this (positions some 10⁹ ranges out, or not finite) are not trusted to that
/// margin: such a frame is filtered pair by pair.
const CELL_LIMIT: f64 = 1e9;

/// Every agent's neighbourhood in one frame: build once per tick, then ask for each agent.
#[derive(Debug, Clone)]
pub struct Neighbourhoods {
    range: f64,
    cell: f64,
    /// (row, column, index in the frame), sorted: a row's cells are contiguous. Empty when the
    /// frame is filtered pair by pair.
    cells: Vec<(i64, i64, u32)>,
    grid: bool,
}

impl Neighbourhoods {
    /// The grid of `frame` for `range` (finite, > 0).
    #[must_use]
    pub fn new(frame: &PoseFrame, range: f64) -> Self {
        let cell = range * CELL_OF_RANGE;
        let mut cells = Vec::with_capacity(frame.poses.len());
        let mut grid = range.is_finite() && range > 0.0 && u32::try_from(frame.poses.len()).is_ok();
        for (i, p) in frame.poses.iter().enumerate() {
            let (cx, cy) = (p.x / cell, p.y / cell);
            if !(cx.abs() < CELL_LIMIT && cy.abs() < CELL_LIMIT) {
                grid = false;
                break;
            }
            // |cx|, |cy| < 10⁹ and i < 2³² (checked above): the casts are exact.
            #[allow(clippy::cast_possible_truncation)]
            cells.push((cy.floor() as i64, cx.floor() as i64, i as u32));
        }
        if grid {
            cells.sort_unstable();
        } else {
            cells.clear();
        }
        Self { range, cell, cells, grid }
    }

    /// The indices (into the frame) of agent `id`'s neighbourhood, itself included, in frame
    /// order, into `out` (cleared first). Nothing when the frame has no pose of `id`.
    pub fn indices(&self, frame: &PoseFrame, id: AgentId, out: &mut Vec<usize>) {
        out.clear();
        let Ok(me) = frame.poses.binary_search_by_key(&id, |p| p.agent) else { return };
        let me = &frame.poses[me];
        if !self.grid {
            out.extend((0..frame.poses.len()).filter(|&i| near(&frame.poses[i], me, id, self.range)));
            return;
        }
        // As in `new`: |x / cell| < 10⁹ there.
        #[allow(clippy::cast_possible_truncation)]
        let (cx, cy) = ((me.x / self.cell).floor() as i64, (me.y / self.cell).floor() as i64);
        for row in cy - 1..=cy + 1 {
            let from = self.cells.partition_point(|&c| c < (row, cx - 1, 0));
            let to = self.cells.partition_point(|&c| c <= (row, cx + 1, u32::MAX));
            for &(_, _, i) in &self.cells[from..to] {
                let i = i as usize;
                if near(&frame.poses[i], me, id, self.range) {
                    out.push(i);
                }
            }
        }
        out.sort_unstable();
    }

    /// Agent `id`'s neighbourhood as a frame: [`within`]`(frame, id, range)`, bit for bit.
    #[must_use]
    pub fn frame_of(&self, frame: &PoseFrame, id: AgentId) -> PoseFrame {
        if frame.get(id).is_none() {
            return frame.clone();
        }
        let mut idx = Vec::new();
        self.indices(frame, id, &mut idx);
        PoseFrame { tick: frame.tick, stamp: frame.stamp, poses: idx.into_iter().map(|i| frame.poses[i]).collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn frame(points: &[(f64, f64)]) -> PoseFrame {
        let poses = points
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| Pose {
                agent: i as AgentId * 2,
                tick: 3,
                stamp: 0.15,
                x,
                y,
                theta: 0.0,
                v: 0.1,
                omega: 0.0,
            })
            .collect();
        PoseFrame { tick: 3, stamp: 0.15, poses }
    }

    proptest! {
        #[test]
        fn the_grid_finds_what_every_pair_finds(
            points in prop::collection::vec((-30.0..30.0f64, -30.0..30.0f64), 1..120),
            range in 0.01..20.0f64,
        ) {
            let f = frame(&points);
            let n = Neighbourhoods::new(&f, range);
            prop_assert!(n.grid);
            for p in &f.poses {
                prop_assert_eq!(n.frame_of(&f, p.agent), within(&f, p.agent, range));
            }
        }
    }

    #[test]
    fn pairs_exactly_at_the_range_and_on_cell_edges_are_kept() {
        // Distances of exactly the range, along the axes and across cell boundaries.
        let r = 1.5;
        let f =
            frame(&[(0.0, 0.0), (1.5, 0.0), (0.0, -1.5), (-1.5, 0.0), (3.0, 0.0), (1.5 + 1e-12, 1e-9), (-0.9, 1.2)]);
        let n = Neighbourhoods::new(&f, r);
        let ids = |fr: PoseFrame| fr.poses.iter().map(|p| p.agent).collect::<Vec<_>>();
        let mine = ids(n.frame_of(&f, 0));
        assert!(mine.starts_with(&[0, 2, 4, 6]) && !mine.contains(&8) && !mine.contains(&10), "{mine:?}");
        for p in &f.poses {
            assert_eq!(n.frame_of(&f, p.agent), within(&f, p.agent, r));
        }
    }

    #[test]
    fn frames_far_out_or_not_finite_are_filtered_pair_by_pair() {
        for odd in [f64::NAN, f64::INFINITY, 1e12] {
            let f = frame(&[(0.0, 0.0), (0.5, 0.0), (odd, 0.0), (5.0, 5.0)]);
            let n = Neighbourhoods::new(&f, 1.0);
            assert!(!n.grid, "{odd}");
            // Compared by ids: NaN is equal to nothing, itself included.
            let ids = |fr: PoseFrame| fr.poses.iter().map(|p| p.agent).collect::<Vec<_>>();
            for p in &f.poses {
                assert_eq!(ids(n.frame_of(&f, p.agent)), ids(within(&f, p.agent, 1.0)), "{odd}");
            }
        }
        let f = frame(&[(0.0, 0.0)]);
        assert_eq!(Neighbourhoods::new(&f, 1.0).frame_of(&f, 7), f, "no pose of 7: the frame as it is");
    }
}
