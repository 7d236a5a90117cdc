//! The terminal dashboard (ratatui, crossterm backend): [`render`] draws a [`View`] into a
//! buffer and nothing else, so it is tested with ratatui's `TestBackend`; [`Dashboard`] owns the
//! terminal (raw mode, alternate screen, restored on drop and by ratatui's panic hook) and a
//! thread that turns key presses into [`Quit`].

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use ratatui::DefaultTerminal;
use ratatui::buffer::Buffer;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph, Sparkline, Widget, Wrap};
use stmr_proto::ClockMode;

use super::view::View;

/// Log lines kept for the dashboard (and printed to stderr when it closes).
#[derive(Debug, Clone, Default)]
pub struct LogBuffer(Arc<Mutex<VecDeque<String>>>);

const LOG_LINES: usize = 200;

impl LogBuffer {
    fn push(&self, text: &str) {
        let mut lines = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        for l in text.lines().filter(|l| !l.trim().is_empty()) {
            if lines.len() == LOG_LINES {
                lines.pop_front();
            }
            lines.push_back(l.to_owned());
        }
    }

    /// The last `n` lines, oldest first.
    #[must_use]
    pub fn last(&self, n: usize) -> Vec<String> {
        let lines = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        lines.iter().skip(lines.len().saturating_sub(n)).cloned().collect()
    }

    /// A writer for one log event (the subscriber makes one per event).
    #[must_use]
    pub fn writer(&self) -> LogWriter {
        LogWriter { to: self.clone(), text: Vec::new() }
    }
}

/// Collects one log event and hands it to its [`LogBuffer`] when dropped.
#[derive(Debug)]
pub struct LogWriter {
    to: LogBuffer,
    text: Vec<u8>,
}

impl std::io::Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.text.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        self.to.push(&String::from_utf8_lossy(&self.text));
    }
}

fn label(text: &str) -> Span<'_> {
    Span::styled(format!("{text:<20}"), Style::new().fg(Color::Cyan))
}

fn value(text: String) -> Span<'static> {
    Span::styled(text, Style::new().add_modifier(Modifier::BOLD))
}

fn or_dash(x: Option<f64>, f: impl Fn(f64) -> String) -> String {
    x.map_or_else(|| "–".to_owned(), f)
}

/// Draw the dashboard of `view` into `area` of `buf`; `logs` are the last log lines to show.
pub fn render(view: &View, logs: &[String], area: Rect, buf: &mut Buffer) {
    let [head, numbers, spark_l2, spark_p, bottom] = Layout::vertical([
        Constraint::Length(4),
        Constraint::Length(6),
        Constraint::Length(5),
        Constraint::Length(5),
        Constraint::Min(3),
    ])
    .areas(area);
    let r = view.row.as_ref();

    // Header: who, presence, time.
    let mode = match view.mode {
        Some(ClockMode::Lockstep) => "lockstep",
        Some(ClockMode::Realtime) => "real time",
        Some(ClockMode::Relay) => "relay",
        None => "–",
    };
    let tick = match (r, view.ticks) {
        (Some(r), Some(n)) => format!("{}/{n}", r.tick),
        (Some(r), None) => r.tick.to_string(),
        (None, _) => "waiting for the first tick".to_owned(),
    };
    let state = if view.finished { "  (run finished)" } else { "" };
    Paragraph::new(vec![
        Line::from(vec![
            label("live agents"),
            value(format!("{}/{}", view.live, view.agents)),
            Span::raw("    "),
            label("mode"),
            value(mode.to_owned()),
            Span::raw(state),
        ]),
        Line::from(vec![
            label("tick"),
            value(tick),
            Span::raw("    "),
            label("simulated time"),
            value(or_dash(r.map(|r| r.t), |t| format!("{t:.2} s"))),
        ]),
    ])
    .block(Block::bordered().title(format!(" STMR monitor · swarm {} · scenario {} ", view.swarm, view.scenario)))
    .render(head, buf);

    // The numbers: connectivity on the left, headings on the right.
    let [left, right] = Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(numbers);
    Paragraph::new(vec![
        Line::from(vec![label("λ₂(G)"), value(or_dash(r.map(|r| r.lambda2), |x| format!("{x:.4}")))]),
        Line::from(vec![label("λ₂(G∪)"), value(or_dash(r.map(|r| r.lambda2_union), |x| format!("{x:.4}")))]),
        Line::from(vec![
            label("attentional work"),
            value(or_dash(r.map(|r| r.attentional_work), |x| format!("{x:.3} s"))),
        ]),
        Line::from(vec![label("switches per second"), value(format!("{:.1}", view.switches_per_second))]),
    ])
    .block(Block::bordered().title(format!(" connectivity · {} weights ", view.weights)))
    .render(left, buf);
    Paragraph::new(vec![
        Line::from(vec![label("polarisation"), value(or_dash(r.map(|r| r.polarisation), |x| format!("{x:.3}")))]),
        Line::from(vec![
            label("mean heading"),
            value(or_dash(r.map(|r| r.mean_heading), |x| format!("{:.1}° ({x:.3} rad)", x.to_degrees()))),
        ]),
        Line::from(vec![
            label("heading variance"),
            value(or_dash(r.map(|r| r.heading_variance), |x| format!("{x:.4} rad²"))),
        ]),
        Line::from(vec![
            label("circular variance"),
            value(or_dash(r.map(|r| r.circular_variance), |x| format!("{x:.3}"))),
        ]),
    ])
    .block(Block::bordered().title(" headings "))
    .render(right, buf);

    // Sparklines of the last ticks that fit: one bar per tick, newest on the right.
    let width = usize::from(spark_l2.width.saturating_sub(2));
    let points: Vec<(f64, f64)> = view.history.last(width).collect();
    let l2_max = points.iter().map(|p| p.0).fold(0.0, f64::max);
    // Bars are integers: thousandths of the value (λ₂ and P are finite by construction).
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let milli = |x: f64| (x.max(0.0) * 1000.0).round() as u64;
    Sparkline::default()
        .block(Block::bordered().title(format!(" λ₂(G∪), last {} ticks (top = {l2_max:.3}) ", points.len())))
        .data(points.iter().map(|p| milli(p.0)).collect::<Vec<u64>>())
        .max(milli(l2_max).max(1))
        .style(Style::new().fg(Color::Green))
        .render(spark_l2, buf);
    Sparkline::default()
        .block(Block::bordered().title(format!(" polarisation, last {} ticks (top = 1) ", points.len())))
        .data(points.iter().map(|p| milli(p.1)).collect::<Vec<u64>>())
        .max(1000)
        .style(Style::new().fg(Color::Yellow))
        .render(spark_p, buf);

    // Drops by process and reason, then the latest log lines, then the keys.
    let [drops, log] = Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(bottom);
    let mut lines: Vec<Line> = Vec::new();
    for (process, counts) in &view.drops {
        for (reason, n) in counts.iter().filter(|(_, n)| **n > 0) {
            lines.push(Line::from(vec![Span::raw(format!("{process:<10} {reason:<28} ")), value(n.to_string())]));
        }
    }
    if lines.is_empty() {
        lines.push(Line::from("none"));
    }
    Paragraph::new(lines)
        .block(Block::bordered().title(format!(" messages dropped: {} ", view.dropped_total())))
        .render(drops, buf);
    let shown = usize::from(log.height.saturating_sub(2));
    let start = logs.len().saturating_sub(shown);
    Paragraph::new(logs[start..].iter().map(|l| Line::from(l.as_str())).collect::<Vec<_>>())
        .wrap(Wrap { trim: false })
        .block(Block::bordered().title(" log ").title_bottom(" q, Esc or Ctrl-C: quit "))
        .render(log, buf);
}

/// Whether a terminal event asks to quit (`q`, Esc, Ctrl-C: raw mode turns Ctrl-C into a key).
fn is_quit(e: &Event) -> bool {
    match e {
        Event::Key(k) if k.kind == KeyEventKind::Press => {
            matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
                || (k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL))
        }
        _ => false,
    }
}

/// The user asked to quit.
#[derive(Debug)]
pub struct Quit;

/// The terminal while the dashboard is up. Dropping it restores the terminal.
pub struct Dashboard {
    terminal: DefaultTerminal,
    logs: LogBuffer,
    stop: Arc<AtomicBool>,
}

impl std::fmt::Debug for Dashboard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dashboard").finish_non_exhaustive()
    }
}

/// Why the dashboard could not start or draw.
#[derive(Debug, thiserror::Error)]
pub enum DashboardError {
    #[error("starting the terminal dashboard: {0}")]
    Start(std::io::Error),
    #[error("starting the key thread: {0}")]
    Keys(std::io::Error),
    #[error("drawing the dashboard: {0}")]
    Draw(std::io::Error),
}

impl Dashboard {
    /// Enter raw mode and the alternate screen (ratatui also installs a panic hook that restores
    /// the terminal), and start the key thread, which sends on `quit` when a quit key is pressed.
    pub fn start(logs: LogBuffer, quit: tokio::sync::mpsc::UnboundedSender<Quit>) -> Result<Self, DashboardError> {
        let terminal = match ratatui::try_init() {
            Ok(t) => t,
            Err(e) => {
                ratatui::restore();
                return Err(DashboardError::Start(e));
            }
        };
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let keys = std::thread::Builder::new().name("dashboard-keys".into()).spawn(move || {
            while !s.load(Ordering::Relaxed) {
                match event::poll(Duration::from_millis(100)) {
                    Ok(false) => {}
                    Ok(true) => match event::read() {
                        Ok(e) if is_quit(&e) => {
                            let _ = quit.send(Quit);
                        }
                        Ok(_) => {}
                        Err(_) => break,
                    },
                    Err(_) => break,
                }
            }
        });
        let dashboard = Self { terminal, logs, stop };
        // On failure `dashboard` is dropped here, which restores the terminal.
        keys.map_err(DashboardError::Keys)?;
        Ok(dashboard)
    }

    /// Redraw.
    pub fn draw(&mut self, view: &View) -> Result<(), DashboardError> {
        let logs = self.logs.last(LOG_LINES);
        self.terminal
            .draw(|f| {
                let area = f.area();
                render(view, &logs, area, f.buffer_mut());
            })
            .map_err(DashboardError::Draw)?;
        Ok(())
    }
}

impl Drop for Dashboard {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        ratatui::restore();
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::live::view::tests::{row, scenario};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use ratatui::crossterm::event::KeyEvent;

    fn text(buf: &Buffer) -> Vec<String> {
        let a = buf.area;
        (a.top()..a.bottom())
            .map(|y| (a.left()..a.right()).map(|x| buf.cell((x, y)).map_or(" ", |c| c.symbol())).collect())
            .collect()
    }

    fn view() -> View {
        let mut v = View::new("blue", &scenario(5));
        v.live = 4;
        v.mode = Some(ClockMode::Lockstep);
        v.ticks = Some(240);
        for k in 0..30 {
            let r = row(k, 0.05 * k as f64, 0.5 + 0.01 * k as f64);
            v.history.push(&r);
            v.row = Some(r);
        }
        v.row = Some(stmr_metrics::MetricsRow { lambda2: 0.2718, lambda2_union: 1.2345, ..row(29, 1.45, 0.79) });
        v.switches_per_second = 3.0;
        v.drops.entry("agent/3".into()).or_default().insert("frame/decode".into(), 17);
        v
    }

    #[test]
    fn the_dashboard_shows_every_number() {
        let mut terminal = Terminal::new(TestBackend::new(110, 32)).unwrap();
        let logs = vec!["WARN dropped a sample".to_owned()];
        terminal.draw(|f| render(&view(), &logs, f.area(), f.buffer_mut())).unwrap();
        let lines = text(terminal.backend().buffer());
        let all = lines.join("\n");
        for needle in [
            "swarm blue",
            "scenario x",
            "4/5",
            "lockstep",
            "29/240",
            "1.45 s",
            "0.2718",
            "1.2345",
            "1.500 s",
            "3.0",
            "0.790",
            "90.0° (1.571 rad)",
            "0.1250 rad²",
            "0.210",
            "messages dropped: 17",
            "agent/3",
            "frame/decode",
            "WARN dropped a sample",
            "q, Esc or Ctrl-C: quit",
            "connectivity · coupling weights",
        ] {
            assert!(all.contains(needle), "{needle:?} not on the dashboard:\n{all}");
        }
        // The sparklines drew 30 bars: the rows below their titles are not blank.
        let bars = |title: &str| {
            let at = lines.iter().position(|l| l.contains(title)).unwrap();
            lines[at + 1..at + 4].iter().map(|l| l.chars().filter(|c| "▁▂▃▄▅▆▇█".contains(*c)).count()).sum::<usize>()
        };
        assert!(bars("λ₂(G∪), last 30 ticks") >= 29, "{all}"); // the first is 0
        assert!(bars("polarisation, last 30 ticks") >= 30, "{all}");
    }

    #[test]
    fn an_empty_view_renders_in_a_small_terminal() {
        let v = View::new("default", &scenario(3));
        let mut terminal = Terminal::new(TestBackend::new(40, 12)).unwrap();
        terminal.draw(|f| render(&v, &[], f.area(), f.buffer_mut())).unwrap();
        let mut terminal = Terminal::new(TestBackend::new(100, 30)).unwrap();
        terminal.draw(|f| render(&v, &[], f.area(), f.buffer_mut())).unwrap();
        let all = text(terminal.backend().buffer()).join("\n");
        assert!(all.contains("waiting for the first tick") && all.contains("0/3"), "{all}");
        assert!(all.contains("messages dropped: 0"), "{all}");
    }

    #[test]
    fn quit_keys() {
        let key = |code, modifiers| Event::Key(KeyEvent::new(code, modifiers));
        assert!(is_quit(&key(KeyCode::Char('q'), KeyModifiers::NONE)));
        assert!(is_quit(&key(KeyCode::Esc, KeyModifiers::NONE)));
        assert!(is_quit(&key(KeyCode::Char('c'), KeyModifiers::CONTROL)));
        assert!(!is_quit(&key(KeyCode::Char('c'), KeyModifiers::NONE)));
        assert!(!is_quit(&key(KeyCode::Char('x'), KeyModifiers::NONE)));
    }

    #[test]
    fn log_buffer_keeps_whole_lines() {
        let logs = LogBuffer::default();
        {
            use std::io::Write;
            let mut w = logs.writer();
            w.write_all(b"first ").unwrap();
            w.write_all(b"part\nsecond\n").unwrap();
        }
        assert_eq!(logs.last(5), ["first part", "second"]);
        assert_eq!(logs.last(1), ["second"]);
    }
}
