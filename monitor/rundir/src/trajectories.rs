//! `trajectories.csv` of a run directory: one row per agent per tick,
//! `tick,t,agent,x,y,theta,v,omega,target`. Floats use Rust's shortest round-trip form, so the
//! file is exact and byte-identical for identical runs.

use std::io::{self, Write};

use stmr_proto::{AgentId, PoseFrame};

/// Header line of `trajectories.csv`.
pub const TRAJECTORIES_HEADER: &str = "tick,t,agent,x,y,theta,v,omega,target";

/// Streams `trajectories.csv`.
#[derive(Debug)]
pub struct TrajectoryWriter<W: Write> {
    out: W,
}

impl<W: Write> TrajectoryWriter<W> {
    /// Start the file (writes the header).
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{TRAJECTORIES_HEADER}")?;
        Ok(Self { out })
    }

    /// The rows of one tick: every pose of `frame` (time `t`) with the target its agent tracked
    /// in the decision taken from that frame (`target(agent)`, empty when none).
    pub fn write_tick(
        &mut self,
        frame: &PoseFrame,
        t: f64,
        target: impl Fn(AgentId) -> Option<AgentId>,
    ) -> io::Result<()> {
        for p in &frame.poses {
            write!(
                self.out,
                "{},{t:?},{},{:?},{:?},{:?},{:?},{:?},",
                frame.tick, p.agent, p.x, p.y, p.theta, p.v, p.omega
            )?;
            match target(p.agent) {
                Some(tg) => writeln!(self.out, "{tg}")?,
                None => writeln!(self.out)?,
            }
        }
        Ok(())
    }

    /// Flush and return the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}
