//! `metrics.csv` of a run directory: one row per tick. Floats use Rust's shortest round-trip
//! form, so the file is exact and byte-identical for identical runs.

use std::io::{self, Write};

use stmr_metrics::MetricsRow;

/// Header line of `metrics.csv`.
pub const METRICS_HEADER: &str =
    "tick,t,lambda2,lambda2_union,attentional_work,polarisation,mean_heading,heading_variance,circular_variance";

/// Streams `metrics.csv`.
#[derive(Debug)]
pub struct MetricsWriter<W: Write> {
    out: W,
}

impl<W: Write> MetricsWriter<W> {
    /// Start the file (writes the header).
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{METRICS_HEADER}")?;
        Ok(Self { out })
    }

    /// One row.
    pub fn write_row(&mut self, r: &MetricsRow) -> io::Result<()> {
        writeln!(
            self.out,
            "{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
            r.tick,
            r.t,
            r.lambda2,
            r.lambda2_union,
            r.attentional_work,
            r.polarisation,
            r.mean_heading,
            r.heading_variance,
            r.circular_variance
        )
    }

    /// Flush and return the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}
