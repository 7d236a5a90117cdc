//! Runs and live swarms in Foxglove: every tick as a 3D scene (each agent an arrow along its
//! heading with its id, each attention edge a line from the agent to the neighbour it attends
//! to, in the `arena` frame), the swarm metrics as one plottable message per tick, and the run's
//! events as log messages, all with Foxglove's well-known schemas (protobuf) where one exists.
//!
//! The same [`Channels`] feed an MCAP file (`stmr-monitor export RUN_DIR --mcap FILE`) and
//! Foxglove's live WebSocket protocol (`stmr-monitor --foxglove PORT`).

use std::sync::Arc;

use foxglove::messages::{
    ArrowPrimitive, Color, LinePrimitive, Log, Point3, Pose as FoxPose, Quaternion, SceneEntity, SceneUpdate,
    TextPrimitive, Timestamp, Vector3, line_primitive, log,
};
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata};
use stmr_metrics::MetricsRow;
use stmr_proto::{AttentionReport, PoseFrame};

/// The frame every entity is drawn in (the arena's, z up).
pub const FRAME_ID: &str = "arena";
/// Topics.
pub const SCENE: &str = "/stmr/scene";
pub const METRICS: &str = "/stmr/metrics";
pub const EVENTS: &str = "/stmr/events";

/// One tick's swarm metrics (Foxglove's Plot panel takes any of its fields, e.g.
/// `/stmr/metrics.lambda2_union`).
#[derive(Debug, Clone, Copy, foxglove::Encode)]
pub struct Metrics {
    pub tick: u64,
    /// Simulated time (s).
    pub t: f64,
    pub lambda2: f64,
    pub lambda2_union: f64,
    pub attentional_work: f64,
    pub polarisation: f64,
    pub mean_heading: f64,
    pub heading_variance: f64,
    /// Agents that switched their tracked target at this tick.
    pub switches: u64,
}

impl Metrics {
    #[must_use]
    pub fn of(row: &MetricsRow, switches: u64) -> Self {
        Self {
            tick: row.tick,
            t: row.t,
            lambda2: row.lambda2,
            lambda2_union: row.lambda2_union,
            attentional_work: row.attentional_work,
            polarisation: row.polarisation,
            mean_heading: row.mean_heading,
            heading_variance: row.heading_variance,
            switches,
        }
    }
}

/// The three channels of a run, on `ctx` (each MCAP file or server has its own context, so an
/// export and a live server never mix).
pub struct Channels {
    scene: Channel<SceneUpdate>,
    metrics: Channel<Metrics>,
    events: Channel<Log>,
}

impl std::fmt::Debug for Channels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Channels")
    }
}

/// Nanoseconds of `t` seconds (negative or non-finite: 0; past 2¹⁶⁴ ns: saturated).
#[must_use]
pub fn nanos(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        // Rounded and clamped to u64's range: the cast is exact.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let ns = (t * 1e9).round().min(u64::MAX as f64) as u64;
        ns
    } else {
        0
    }
}

fn stamp(t: f64) -> Timestamp {
    let ns = nanos(t);
    Timestamp::new(u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX), (ns % 1_000_000_000) as u32)
}

/// A distinct, stable colour per agent (hues spread by the golden angle).
fn colour(agent: u32, alpha: f64) -> Color {
    let h = (f64::from(agent) * 0.618_033_988_749_895).fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h {
        h if h < 1.0 => (1.0, x, 0.0),
        h if h < 2.0 => (x, 1.0, 0.0),
        h if h < 3.0 => (0.0, 1.0, x),
        h if h < 4.0 => (0.0, x, 1.0),
        h if h < 5.0 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    // Pastel: halfway to white, so the ids stay legible on the dark default background.
    Color { r: 0.35 + 0.65 * r, g: 0.35 + 0.65 * g, b: 0.35 + 0.65 * b, a: alpha }
}

fn planar(x: f64, y: f64, theta: f64) -> FoxPose {
    let (s, c) = (theta / 2.0).sin_cos();
    FoxPose { position: Some(Vector3 { x, y, z: 0.0 }), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: s, w: c }) }
}

/// The scene of one tick: an arrow and a label per agent, a line per attention edge.
#[must_use]
pub fn scene(frame: &PoseFrame, reports: &[AttentionReport], t: f64) -> SceneUpdate {
    let arrows = frame
        .poses
        .iter()
        .map(|p| ArrowPrimitive {
            pose: Some(planar(p.x, p.y, p.theta)),
            shaft_length: 0.10,
            shaft_diameter: 0.025,
            head_length: 0.05,
            head_diameter: 0.06,
            color: Some(colour(p.agent, 1.0)),
        })
        .collect();
    let texts = frame
        .poses
        .iter()
        .map(|p| TextPrimitive {
            pose: Some(planar(p.x, p.y + 0.08, 0.0)),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: Some(colour(p.agent, 1.0)),
            text: p.agent.to_string(),
        })
        .collect();
    // Frames are sorted by id: each edge's ends by binary search.
    let at = |id: u32| frame.poses.binary_search_by_key(&id, |p| p.agent).ok().map(|i| &frame.poses[i]);
    let (mut points, mut colors) = (Vec::new(), Vec::new());
    for r in reports {
        let Some(from) = at(r.agent) else { continue };
        for e in &r.edges {
            let Some(to) = at(e.neighbour) else { continue };
            points.push(Point3 { x: from.x, y: from.y, z: 0.0 });
            points.push(Point3 { x: to.x, y: to.y, z: 0.0 });
            colors.extend([colour(r.agent, 0.9), colour(r.agent, 0.2)]);
        }
    }
    let lines = vec![LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: Some(planar(0.0, 0.0, 0.0)),
        thickness: 2.0,
        scale_invariant: true,
        points,
        color: None,
        colors,
        indices: Vec::new(),
    }];
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(stamp(t)),
            frame_id: FRAME_ID.to_owned(),
            id: "swarm".to_owned(),
            lifetime: None,
            frame_locked: false,
            metadata: Vec::new(),
            arrows,
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines,
            triangles: Vec::new(),
            texts,
            models: Vec::new(),
        }],
    }
}

impl Channels {
    /// Declare the channels on `ctx`.
    #[must_use]
    pub fn new(ctx: &Arc<Context>) -> Self {
        Self {
            scene: ChannelBuilder::new(SCENE).context(ctx).build(),
            metrics: ChannelBuilder::new(METRICS).context(ctx).build(),
            events: ChannelBuilder::new(EVENTS).context(ctx).build(),
        }
    }

    /// One tick: its scene and its metrics, both at the tick's simulated time `t`.
    pub fn tick(&self, frame: &PoseFrame, reports: &[AttentionReport], row: &MetricsRow, switches: u64) {
        let meta = || PartialMetadata::with_log_time(nanos(row.t));
        self.scene.log_with_meta(&scene(frame, reports, row.t), meta());
        self.metrics.log_with_meta(&Metrics::of(row, switches), meta());
    }

    /// One event of the run (`lost`, `joined`, `watchdog`, …) at time `t`.
    pub fn event(&self, t: f64, agent: u32, kind: &str, detail: &str) {
        let level = match kind {
            "lost" | "watchdog" | "odometry-lost" => log::Level::Warning,
            _ => log::Level::Info,
        };
        let msg = Log {
            timestamp: Some(stamp(t)),
            level: level as i32,
            message: format!("{kind}: {detail}"),
            name: format!("agent {agent}"),
            file: String::new(),
            line: 0,
        };
        self.events.log_with_meta(&msg, PartialMetadata::with_log_time(nanos(t)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use stmr_proto::{AttentionEdge, Pose};

    fn pose(agent: u32, x: f64, y: f64, theta: f64) -> Pose {
        Pose { agent, tick: 3, stamp: 0.15, x, y, theta, v: 0.1, omega: 0.0 }
    }

    #[test]
    fn the_scene_puts_each_agent_at_its_pose_and_each_edge_between_its_two_agents() {
        let frame = PoseFrame {
            tick: 3,
            stamp: 0.15,
            poses: vec![
                pose(0, 1.0, 2.0, std::f64::consts::FRAC_PI_2),
                pose(1, -1.0, 0.5, 0.0),
                pose(4, 0.0, 0.0, 3.0),
            ],
        };
        let reports = vec![
            AttentionReport {
                agent: 0,
                tick: 3,
                edges: vec![AttentionEdge { neighbour: 4, weight: 1.0, feedback: 1.0 }],
                stmd: None,
            },
            // An edge to an agent not in the frame is not drawn.
            AttentionReport {
                agent: 1,
                tick: 3,
                edges: vec![AttentionEdge { neighbour: 2, weight: 1.0, feedback: 1.0 }],
                stmd: None,
            },
        ];
        let s = scene(&frame, &reports, 0.15);
        let e = &s.entities[0];
        assert_eq!((e.frame_id.as_str(), e.arrows.len(), e.texts.len()), (FRAME_ID, 3, 3));
        let a = e.arrows[0].pose.unwrap();
        let (p, q) = (a.position.unwrap(), a.orientation.unwrap());
        assert_eq!((p.x, p.y), (1.0, 2.0));
        // A quarter turn about z: the arrow (+x at identity) points along +y.
        let yaw = 2.0 * q.z.atan2(q.w);
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && q.x == 0.0 && q.y == 0.0);
        assert!((q.z * q.z + q.w * q.w - 1.0).abs() < 1e-12);
        let l = &e.lines[0];
        assert_eq!(l.points.len(), 2);
        assert_eq!((l.points[0].x, l.points[0].y, l.points[1].x, l.points[1].y), (1.0, 2.0, 0.0, 0.0));
        assert_eq!(l.colors.len(), l.points.len());
        assert_eq!(e.texts[2].text, "4");
        assert_eq!(e.timestamp.unwrap().total_nanos(), 150_000_000);
    }

    #[test]
    fn times_become_nanoseconds_and_nonsense_becomes_zero() {
        assert_eq!(nanos(1.5), 1_500_000_000);
        assert_eq!(nanos(0.05 * 3.0), 150_000_000);
        assert_eq!((nanos(-1.0), nanos(f64::NAN)), (0, 0));
        assert_eq!(nanos(f64::INFINITY), 0);
        assert_eq!(nanos(1e30), u64::MAX);
    }
}
