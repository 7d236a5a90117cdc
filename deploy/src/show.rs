//! What the commands print: progress bars and a run's summary table.

use std::io::{IsTerminal, Write as _};
use std::sync::{Mutex, PoisonError};

use indicatif::{ProgressBar, ProgressStyle};
use stmr_rundir::Summary;

use crate::out;

/// The time left at the mean rate so far, once there is a rate to speak of (half a second and
/// 1 % in): before that, a guess from the first ticks (which include the start-up) would say
/// minutes for a run of seconds.
fn remaining(state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write) {
    let (pos, elapsed) = (state.pos(), state.elapsed().as_secs_f64());
    let len = state.len().unwrap_or(0);
    if pos == 0 || elapsed < 0.5 || pos * 100 < len {
        let _ = w.write_str("eta …");
        return;
    }
    let left = elapsed * (len.saturating_sub(pos)) as f64 / pos as f64;
    let _ = if left < 60.0 {
        write!(w, "eta {left:.0}s")
    } else {
        write!(w, "eta {}m{:02}s", (left / 60.0).floor(), (left % 60.0).floor())
    };
}

pub fn progress_bar(len: u64, message: String) -> ProgressBar {
    bar_of(len, message, "tick {pos}/{len}", "ticks")
}

/// A progress bar over `len` runs of a sweep.
pub fn runs_bar(len: u64, message: String) -> ProgressBar {
    bar_of(len, message, "{pos}/{len} runs", "runs")
}

fn bar_of(len: u64, message: String, count: &str, unit: &'static str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!("{{spinner}} {{msg}} [{{bar:40}}] {count} ({{rate}}, {{remaining}})"))
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .with_key("remaining", remaining)
            .with_key("rate", move |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let rate = state.per_sec();
                let _ = if rate >= 100.0 { write!(w, "{rate:.0} {unit}/s") } else { write!(w, "{rate:.1} {unit}/s") };
            })
            .progress_chars("=> "),
    );
    bar.set_message(message);
    *ACTIVE.lock().unwrap_or_else(PoisonError::into_inner) = Some(bar.clone());
    bar
}

/// The progress bar on the terminal, if any: log lines are printed above it, not through it.
static ACTIVE: Mutex<Option<ProgressBar>> = Mutex::new(None);
/// Log lines held back while a dashboard owns the terminal.
static HELD: Mutex<Option<Vec<u8>>> = Mutex::new(None);

/// Hold every log line back until [`release_logs`] (a dashboard owns the terminal meanwhile).
pub fn hold_logs() {
    *HELD.lock().unwrap_or_else(PoisonError::into_inner) = Some(Vec::new());
}

/// Print the log lines held back, and print them as they come again.
pub fn release_logs() {
    if let Some(held) = HELD.lock().unwrap_or_else(PoisonError::into_inner).take() {
        let _ = std::io::stderr().write_all(&held);
    }
}

/// Where `stmr`'s log lines go: stderr, above the progress bar when one is drawn (it is
/// redrawn below them), or held back while a dashboard owns the terminal.
#[derive(Debug, Clone, Copy, Default)]
pub struct LogWriter;

impl std::io::Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if let Some(held) = HELD.lock().unwrap_or_else(PoisonError::into_inner).as_mut() {
            held.extend_from_slice(buf);
            return Ok(buf.len());
        }
        let bar = ACTIVE.lock().unwrap_or_else(PoisonError::into_inner).clone();
        match bar.filter(|b| !b.is_finished() && !b.is_hidden()) {
            Some(b) => b.suspend(|| std::io::stderr().write_all(buf))?,
            None => std::io::stderr().write_all(buf)?,
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

/// A speed-up as people read it: `340×`, `2.4×`, `0.31×`.
fn speed_up(x: f64) -> String {
    if x >= 10.0 {
        format!("{x:.0}×")
    } else if x >= 1.0 {
        format!("{x:.1}×")
    } else {
        format!("{x:.2}×")
    }
}

/// How a value is spelled in JSON (a kebab-case enum: its name, unquoted).
fn json_name<T: serde::Serialize>(value: &T) -> String {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(name)) => name,
        Ok(other) => other.to_string(),
        Err(_) => "?".to_owned(),
    }
}

pub fn print_table(s: &Summary, dir: &std::path::Path) {
    let sc = &s.scenario;
    let (ticks, dt) = (s.ticks, s.dt);
    // Rounded to the nanosecond: 3 ticks of 0.3 s are 0.9 s, not 0.8999999999999999 s.
    let sim_seconds = (ticks as f64 * dt * 1e9).round() / 1e9;
    let wall = s.wall_seconds;
    let min_dwell = s.agents.iter().filter_map(|a| a.average_dwell_time).fold(f64::INFINITY, f64::min);
    let max_switches = s.agents.iter().map(|a| a.switches).max().unwrap_or(0);
    let mode = s.runtime.as_ref().map_or("in-process".to_owned(), |rt| json_name(&rt.mode));
    out!("run        {} (seed {}), {} agents, ticks 0–{ticks} of {dt} s, {mode}", sc.name, s.seed, s.n);
    let gain = json_name(&sc.controller.gain);
    let flow = match sc.render.flow {
        stmr_config::scenario::FlowForm::Image => {
            let c = &sc.camera;
            format!("flow measured on images ({}, {} px, {} Hz)", json_name(&c.algorithm), c.pixels, c.rate)
        }
        form => format!("{} flow", json_name(&form)),
    };
    out!("controller {} (gain {gain}), render {}, {flow}", json_name(&sc.controller.kind), json_name(&sc.render.model));
    out!("wall       {wall:.3} s for {sim_seconds} s simulated ({} real time)", speed_up(sim_seconds / wall.max(1e-9)));
    out!();
    out!("{:<28} {:>12}", "final metric", "value");
    let m = s.final_metrics;
    let metric = |f: fn(&stmr_metrics::MetricsRow) -> f64| m.as_ref().map_or(f64::NAN, f);
    for (label, value) in [
        ("lambda2(G)", metric(|m| m.lambda2)),
        ("lambda2(G union)", metric(|m| m.lambda2_union)),
        ("attentional work", metric(|m| m.attentional_work)),
        ("polarisation", metric(|m| m.polarisation)),
        ("mean heading (rad)", metric(|m| m.mean_heading)),
        ("heading variance (rad^2)", metric(|m| m.heading_variance)),
        ("circular variance", metric(|m| m.circular_variance)),
    ] {
        out!("{label:<28} {value:>12.6}");
    }
    out!("{:<28} {:>12}", "switches (total / max)", format!("{} / {max_switches}", s.total_switches));
    if sc.dwell.enabled {
        out!("{:<28} {:>12.3}", "dwell bound Na (s)", s.average_dwell_time_bound);
    } else {
        out!("{:<28} {:>12}", "dwell bound Na (s)", "off");
    }
    if min_dwell.is_finite() {
        out!("{:<28} {:>12.3}", "min average dwell (s)", min_dwell);
    }
    if let Some(rt) = &s.runtime {
        let count = |kind: &str| rt.events.iter().filter(|e| e.kind == kind).count();
        out!("{:<28} {:>12}", "agents lost / rejoined", format!("{} / {}", count("lost"), count("rejoined")));
        out!("{:<28} {:>12}", "dropped inbound samples", rt.dropped_total);
        if let Some(l) = &rt.latency {
            out!("{:<28} {:>12.3}", "pose-to-command p50 (ms)", l.p50_ms);
            out!("{:<28} {:>12.3}", "pose-to-command p99 (ms)", l.p99_ms);
            out!("{:<28} {:>12}", "missed agent-ticks", l.missed_ticks);
        }
    }
    out!();
    out!("wrote {}/{{trajectories.csv,metrics.csv,summary.json}}", dir.display());
}
