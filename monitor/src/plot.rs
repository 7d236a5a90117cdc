//! Small, reusable PNG + SVG plotting on top of `plotters` (no system fonts).
//!
//! Every figure is drawn by one generic routine over [`DrawingBackend`], once into a
//! [`BitMapBackend`] (PNG) and once into an [`SVGBackend`], so both files show the same
//! picture. Text uses DejaVu Sans, embedded in the binary and registered on first use.
//!
//! Robustness: non-finite points are skipped (a line series is broken into segments at
//! them), empty plots get a unit range, constant data gets a non-zero range, and ranges
//! are padded a little so markers and lines are not clipped at the frame.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// Width and height of every figure, in pixels (the SVG uses the same user units).
pub const FIGURE_SIZE: (u32, u32) = (1000, 600);

/// Legends are drawn only for 2..=`MAX_LEGEND_ENTRIES` series.
pub const MAX_LEGEND_ENTRIES: usize = 12;

const FONT_FAMILY: &str = "sans-serif";
static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static FONT_REGISTERED: OnceLock<bool> = OnceLock::new();

/// Fixed palette (Tableau 10 plus two), cycled by series index.
const PALETTE: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 128),
    RGBColor(128, 128, 0),
];

/// Errors from rendering a plot.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The embedded font could not be parsed/registered.
    #[error("embedded font could not be registered")]
    Font,
    /// Creating the output directory failed.
    #[error("creating output directory for {path}: {source}")]
    Io {
        /// The output file whose parent could not be created.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The drawing backend failed (includes failing to write/encode the file).
    #[error("drawing {path}: {message}")]
    Draw {
        /// The output file being drawn.
        path: String,
        /// The backend's error message.
        message: String,
    },
}

/// One named series of (x, y) points, drawn in the given order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// The points; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
}

/// A 2-D plot of one or more series; the axis labels (with units) are the caller's.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinePlot {
    /// Figure title.
    pub title: String,
    /// X-axis description, e.g. `"t (s)"`.
    pub x_label: String,
    /// Y-axis description, e.g. `"λ₂(G)"`.
    pub y_label: String,
    /// The series, coloured by index from a fixed palette.
    pub series: Vec<Series>,
}

/// A measure over one swept parameter: its mean at each grid value, points marked, with its
/// interval shaded grey and clipped to the values the measure can take; x on a log scale for a
/// log-spaced grid.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IntervalPlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// (x, mean, low, high) at each grid value.
    pub points: Vec<(f64, f64, f64, f64)>,
    /// The values the measure can take (e.g. (0, 1) for polarisation, (1, ∞) for groups).
    pub range: (f64, f64),
    pub log_x: bool,
}

/// Whether the positive grid `xs` is closer to log spacing (1, 3, 10, 30) than to linear.
#[must_use]
pub fn log_spaced(xs: &[f64]) -> bool {
    if xs.len() < 3 || xs.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return false;
    }
    let spread = |v: Vec<f64>| {
        let d: Vec<f64> = v.windows(2).map(|w| w[1] - w[0]).collect();
        let m = d.iter().sum::<f64>() / d.len() as f64;
        let var = d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / d.len() as f64;
        if m.abs() > 0.0 { var.sqrt() / m.abs() } else { f64::INFINITY }
    };
    let (lo, hi) = xs.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    hi / lo >= 10.0 && spread(xs.iter().map(|x| x.log10()).collect()) < spread(xs.to_vec())
}

/// An [`IntervalPlot`] as PNG and SVG.
pub fn interval_plot(plot: &IntervalPlot, png: &Path, svg: &Path) -> Result<(), PlotError> {
    let x = |v: f64| if plot.log_x { v.log10() } else { v };
    let (lo, hi) = plot.range;
    let clip = |v: f64| v.clamp(lo, hi);
    let mean: Vec<(f64, f64)> = plot.points.iter().map(|p| (x(p.0), p.1)).collect();
    let mut series = PreparedSeries::new("mean", &mean, Kind::Line);
    for w in plot.points.windows(2) {
        let (a, b) = (w[0], w[1]);
        if [a.2, a.3, b.2, b.3].iter().all(|v| v.is_finite()) {
            series.band.push([(x(a.0), clip(a.2)), (x(b.0), clip(b.2)), (x(b.0), clip(b.3)), (x(a.0), clip(a.3))]);
        }
    }
    let fig = Figure {
        title: &plot.title,
        x_label: &plot.x_label,
        y_label: &plot.y_label,
        series: vec![series],
        kind: Kind::Line,
        walls: None,
        markers: true,
        log_x: plot.log_x,
    };
    render_one(&fig, png, svg)
}

/// One agent's x–y path in metres.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Legend label.
    pub label: String,
    /// Positions in order; the first finite one is marked hollow, the last filled.
    pub points: Vec<(f64, f64)>,
    /// Optional spread (m) around each point, drawn as a grey band of that half-width (e.g. the
    /// RMS deviation of repeated trials from their mean path); empty for none.
    pub band: Vec<f64>,
}

/// One panel of a [`grid_plot`].
#[derive(Debug, Clone, PartialEq)]
pub enum Panel {
    /// Time series as lines.
    Line(LinePlot),
    /// A piecewise-constant signal (see [`step_plot`]).
    Step(LinePlot),
    /// x–y trajectories in metres with equal aspect (see [`trajectory_plot`]); `walls`, the
    /// lower-left and upper-right corners of an arena drawn as a black outline.
    Trajectories { title: String, paths: Vec<Trajectory>, walls: Option<[(f64, f64); 2]> },
}

/// Time series (λ₂(G), λ₂(G∪), work, polarisation, headings, …) as lines.
pub fn line_plot(plot: &LinePlot, png: &Path, svg: &Path) -> Result<(), PlotError> {
    render_one(&Figure::from_line_plot(plot, Kind::Line), png, svg)
}

/// A piecewise-constant signal (e.g. the switching signal: target id over time): each
/// value holds until the next point's x, then jumps.
pub fn step_plot(plot: &LinePlot, png: &Path, svg: &Path) -> Result<(), PlotError> {
    render_one(&Figure::from_line_plot(plot, Kind::Step), png, svg)
}

/// x–y trajectories in metres with equal aspect; start marked with a hollow circle, final
/// position with a filled one.
pub fn trajectory_plot(title: &str, paths: &[Trajectory], png: &Path, svg: &Path) -> Result<(), PlotError> {
    render_one(&Figure::trajectories(title, paths, None), png, svg)
}

/// Several panels in one figure, `columns` per row, under a common `title`; each panel is
/// `PANEL_SIZE` pixels.
pub fn grid_plot(title: &str, panels: &[Panel], columns: usize, png: &Path, svg: &Path) -> Result<(), PlotError> {
    let columns = columns.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let figs: Vec<Figure<'_>> = panels
        .iter()
        .map(|p| match p {
            Panel::Line(plot) => Figure::from_line_plot(plot, Kind::Line),
            Panel::Step(plot) => Figure::from_line_plot(plot, Kind::Step),
            Panel::Trajectories { title, paths, walls } => Figure::trajectories(title, paths, *walls),
        })
        .collect();
    let (cols, rows_u32) = (u32::try_from(columns).unwrap_or(1), u32::try_from(rows).unwrap_or(1));
    // At least GRID_MIN_WIDTH wide, so the common title fits over one or two columns.
    let size = ((PANEL_SIZE.0 * cols).max(GRID_MIN_WIDTH), PANEL_SIZE.1 * rows_u32 + GRID_TITLE_HEIGHT);
    render_both(&Drawing::Grid { title, figures: &figs, rows, columns }, png, svg, size)
}

/// Size of one panel of a [`grid_plot`], in pixels.
pub const PANEL_SIZE: (u32, u32) = (640, 460);
const GRID_TITLE_HEIGHT: u32 = 50;
/// Smallest width of a [`grid_plot`], in pixels.
pub const GRID_MIN_WIDTH: u32 = 1280;

/// Font sizes: title, axis descriptions, tick labels and legend.
#[derive(Debug, Clone, Copy)]
struct TextSizes {
    title: u32,
    desc: u32,
    label: u32,
}

const FIGURE_TEXT: TextSizes = TextSizes { title: 26, desc: 20, label: 15 };
const GRID_TEXT: TextSizes = TextSizes { title: 20, desc: 16, label: 13 };

/// Registers the embedded font once; later calls return the first outcome.
fn ensure_font() -> Result<(), PlotError> {
    let ok = *FONT_REGISTERED.get_or_init(|| register_font(FONT_FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok());
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

/// The deterministic colour of series `index` out of `count`.
fn series_color(index: usize, count: usize) -> RGBColor {
    if count <= PALETTE.len() {
        PALETTE[index % PALETTE.len()]
    } else {
        // Many series: spread hues with the golden ratio so neighbours differ.
        let hue = (index as f64 * 0.618_033_988_749_895).fract();
        let lightness = if index.is_multiple_of(2) { 0.42 } else { 0.55 };
        let (r, g, b) = HSLColor(hue, 0.75, lightness).to_backend_color().rgb;
        RGBColor(r, g, b)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Line,
    Step,
    Trajectory,
}

/// A series with non-finite points removed, split into drawable polylines.
#[derive(Debug)]
struct PreparedSeries<'a> {
    label: &'a str,
    /// Polylines (already step-expanded for [`Kind::Step`]).
    segments: Vec<Vec<(f64, f64)>>,
    /// First and last finite point (trajectory markers).
    start: Option<(f64, f64)>,
    end: Option<(f64, f64)>,
    /// Band quadrilaterals around the path (trajectories with a band).
    band: Vec<[(f64, f64); 4]>,
}

impl<'a> PreparedSeries<'a> {
    fn new(label: &'a str, points: &[(f64, f64)], kind: Kind) -> Self {
        let finite = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
        let segments = match kind {
            Kind::Line | Kind::Trajectory => {
                let mut segs: Vec<Vec<(f64, f64)>> = Vec::new();
                let mut cur = Vec::new();
                for p in points {
                    if finite(p) {
                        cur.push(*p);
                    } else if !cur.is_empty() {
                        segs.push(std::mem::take(&mut cur));
                    }
                }
                if !cur.is_empty() {
                    segs.push(cur);
                }
                segs
            }
            Kind::Step => {
                let pts: Vec<(f64, f64)> = points.iter().filter(|p| finite(p)).copied().collect();
                let mut steps = Vec::with_capacity(pts.len() * 2);
                for (i, &(x, y)) in pts.iter().enumerate() {
                    if i > 0 {
                        let prev_y = pts[i - 1].1;
                        steps.push((x, prev_y));
                    }
                    steps.push((x, y));
                }
                if steps.is_empty() { Vec::new() } else { vec![steps] }
            }
        };
        let mut all = points.iter().filter(|p| finite(p));
        let start = all.next().copied();
        let end = points.iter().rev().find(|p| finite(p)).copied();
        PreparedSeries { label, segments, start, end, band: Vec::new() }
    }

    /// A trajectory with its band: one quadrilateral per step, ± the band's half-width along
    /// the path's normal at each end.
    fn with_band(mut self, points: &[(f64, f64)], band: &[f64]) -> Self {
        let ok = |i: usize| {
            let (x, y) = points[i];
            x.is_finite() && y.is_finite() && band.get(i).is_some_and(|r| r.is_finite() && *r >= 0.0)
        };
        let n = points.len().min(band.len());
        let normal = |i: usize| {
            let (a, b) = (points[i.saturating_sub(1)], points[(i + 1).min(n - 1)]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len = dx.hypot(dy);
            if len > 0.0 && len.is_finite() { (-dy / len, dx / len) } else { (0.0, 0.0) }
        };
        for i in 1..n {
            if !(ok(i - 1) && ok(i)) {
                continue;
            }
            let (n0, n1) = (normal(i - 1), normal(i));
            let (p0, p1, r0, r1) = (points[i - 1], points[i], band[i - 1], band[i]);
            self.band.push([
                (p0.0 + n0.0 * r0, p0.1 + n0.1 * r0),
                (p1.0 + n1.0 * r1, p1.1 + n1.1 * r1),
                (p1.0 - n1.0 * r1, p1.1 - n1.1 * r1),
                (p0.0 - n0.0 * r0, p0.1 - n0.1 * r0),
            ]);
        }
        self
    }

    fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.segments.iter().flatten().copied()
    }
}

#[derive(Debug)]
struct Figure<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    series: Vec<PreparedSeries<'a>>,
    kind: Kind,
    /// An arena's corners (trajectories).
    walls: Option<[(f64, f64); 2]>,
    /// Mark every point with a dot.
    markers: bool,
    /// x holds log₁₀ of the values: label the ticks with the values.
    log_x: bool,
}

impl<'a> Figure<'a> {
    fn trajectories(title: &'a str, paths: &'a [Trajectory], walls: Option<[(f64, f64); 2]>) -> Self {
        Figure {
            title,
            x_label: "x (m)",
            y_label: "y (m)",
            series: paths
                .iter()
                .map(|t| PreparedSeries::new(&t.label, &t.points, Kind::Trajectory).with_band(&t.points, &t.band))
                .collect(),
            kind: Kind::Trajectory,
            walls,
            markers: false,
            log_x: false,
        }
    }

    fn from_line_plot(plot: &'a LinePlot, kind: Kind) -> Self {
        Figure {
            title: &plot.title,
            x_label: &plot.x_label,
            y_label: &plot.y_label,
            series: plot.series.iter().map(|s| PreparedSeries::new(&s.label, &s.points, kind)).collect(),
            kind,
            walls: None,
            markers: false,
            log_x: false,
        }
    }

    fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let mut x = (f64::INFINITY, f64::NEG_INFINITY);
        let mut y = (f64::INFINITY, f64::NEG_INFINITY);
        let band = self.series.iter().flat_map(|s| s.band.iter().flatten().copied());
        let walls = self.walls.into_iter().flatten();
        for (px, py) in self.series.iter().flat_map(|s| s.points()).chain(band).chain(walls) {
            x = (x.0.min(px), x.1.max(px));
            y = (y.0.min(py), y.1.max(py));
        }
        (x, y)
    }

    /// True when every y value is an integer (step plots of ids get integer ticks).
    fn integer_y(&self) -> bool {
        self.series.iter().flat_map(|s| s.points()).all(|(_, y)| y.fract() == 0.0)
    }

    /// The plot corner whose neighbourhood holds the fewest data points (ties: the
    /// first of upper-right, upper-left, lower-right, lower-left).
    fn legend_corner(&self, xr: (f64, f64), yr: (f64, f64)) -> SeriesLabelPosition {
        let (w, h) = (xr.1 - xr.0, yr.1 - yr.0);
        // Roughly the legend's footprint: a third of the width, 5 % of height per entry.
        let fw = 0.35 * w;
        let fh = (0.06 * self.series.len() as f64 + 0.04) * h;
        let corners = [
            (SeriesLabelPosition::UpperRight, true, true),
            (SeriesLabelPosition::UpperLeft, false, true),
            (SeriesLabelPosition::LowerRight, true, false),
            (SeriesLabelPosition::LowerLeft, false, false),
        ];
        let count = |right: bool, upper: bool| {
            self.series
                .iter()
                .flat_map(|s| s.points())
                .filter(|&(x, y)| {
                    let in_x = if right { x >= xr.1 - fw } else { x <= xr.0 + fw };
                    let in_y = if upper { y >= yr.1 - fh } else { y <= yr.0 + fh };
                    in_x && in_y
                })
                .count()
        };
        let mut best = (SeriesLabelPosition::UpperRight, usize::MAX);
        for (pos, right, upper) in corners {
            let c = count(right, upper);
            if c < best.1 {
                best = (pos, c);
            }
        }
        best.0
    }

    fn legend(&self) -> bool {
        (2..=MAX_LEGEND_ENTRIES).contains(&self.series.len())
    }
}

/// Padded, non-degenerate axis range for data bounds `(lo, hi)` (may be empty: lo > hi).
fn padded(lo: f64, hi: f64, pad_frac: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) || lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= f64::EPSILON * lo.abs().max(hi.abs()).max(1.0) {
        let half = (lo.abs() * 0.05).max(0.5);
        return (lo - half, hi + half);
    }
    let pad = span * pad_frac;
    (lo - pad, hi + pad)
}

/// Widens the smaller range so one data unit spans the same pixels on both axes.
fn equal_aspect(x: (f64, f64), y: (f64, f64), w_px: u32, h_px: u32) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (f64::from(w_px.max(1)), f64::from(h_px.max(1)));
    let (xs, ys) = (x.1 - x.0, y.1 - y.0);
    let per_px = (xs / w).max(ys / h);
    let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
    let (hx, hy) = (per_px * w / 2.0, per_px * h / 2.0);
    ((cx - hx, cx + hx), (cy - hy, cy + hy))
}

fn render_one(fig: &Figure<'_>, png: &Path, svg: &Path) -> Result<(), PlotError> {
    render_both(&Drawing::One(fig), png, svg, FIGURE_SIZE)
}

/// What one output file shows.
enum Drawing<'a> {
    One(&'a Figure<'a>),
    Grid { title: &'a str, figures: &'a [Figure<'a>], rows: usize, columns: usize },
}

/// Draws `drawing` into a PNG and an SVG of `size` pixels.
fn render_both(drawing: &Drawing<'_>, png: &Path, svg: &Path, size: (u32, u32)) -> Result<(), PlotError> {
    prepare(png, svg)?;
    paint(drawing, BitMapBackend::new(png, size).into_drawing_area()).map_err(draw_error(png))?;
    paint(drawing, SVGBackend::new(svg, size).into_drawing_area()).map_err(draw_error(svg))?;
    Ok(())
}

/// The font registered and the output directories made, before drawing `png` and `svg`.
fn prepare(png: &Path, svg: &Path) -> Result<(), PlotError> {
    ensure_font()?;
    for path in [png, svg] {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|source| PlotError::Io { path: path.display().to_string(), source })?;
        }
    }
    Ok(())
}

/// A backend's error message as the [`PlotError`] of drawing `path`.
fn draw_error(path: &Path) -> impl FnOnce(String) -> PlotError {
    let path = path.display().to_string();
    move |message: String| PlotError::Draw { path, message }
}

/// The one painting routine shared by the PNG and SVG outputs.
fn paint<DB: DrawingBackend>(drawing: &Drawing<'_>, root: DrawingArea<DB, Shift>) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    match drawing {
        Drawing::One(fig) => draw_figure(fig, &root, FIGURE_TEXT)?,
        Drawing::Grid { title, figures, rows, columns } => {
            let area = root.margin(8, 0, 0, 0).titled(title, (FONT_FAMILY, 30).into_font()).map_err(e)?;
            for (fig, cell) in figures.iter().zip(area.split_evenly((*rows, *columns))) {
                draw_figure(fig, &cell, GRID_TEXT)?;
            }
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

/// One figure (title, axes, series, legend) in `root`.
fn draw_figure<DB: DrawingBackend>(
    fig: &Figure<'_>,
    root: &DrawingArea<DB, Shift>,
    text: TextSizes,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let area = root.margin(10, 0, 0, 0).titled(fig.title, (FONT_FAMILY, text.title).into_font()).map_err(e)?;
    let area = area.margin(6, 10, 10, 30);

    let ((x0, x1), (y0, y1)) = fig.bounds();
    let pad = if fig.kind == Kind::Trajectory { 0.06 } else { 0.04 };
    let mut xr = padded(x0, x1, pad);
    let yr = padded(y0, y1, if fig.kind == Kind::Line { 0.06 } else { 0.08 });
    let mut yr = yr;

    let builder = |xr: (f64, f64), yr: (f64, f64)| {
        ChartBuilder::on(&area).x_label_area_size(50).y_label_area_size(85).build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
    };
    if fig.kind == Kind::Trajectory {
        let probe = builder(xr, yr).map_err(e)?;
        let (w, h) = probe.plotting_area().dim_in_pixel();
        (xr, yr) = equal_aspect(xr, yr, w, h);
    }
    let mut chart = builder(xr, yr).map_err(e)?;

    let integer_y = fig.kind == Kind::Step && fig.integer_y();
    let y_fmt = |v: &f64| {
        if integer_y {
            if (v - v.round()).abs() < 1e-9 { format!("{}", v.round() as i64) } else { String::new() }
        } else {
            tick_label(on_axis(*v, yr))
        }
    };
    let x_fmt = |v: &f64| {
        if fig.log_x {
            // Only ticks at round values (1, 2, 3 or 5 times a power of ten) get a label.
            let value = 10f64.powf(*v);
            let round = significant(value, 1);
            let mantissa = round / 10f64.powf(round.abs().log10().floor());
            let nice = [1.0, 2.0, 3.0, 5.0].iter().any(|m| (mantissa - m).abs() < 1e-9);
            if nice && (value - round).abs() <= 0.01 * round.abs() { tick_label(round) } else { String::new() }
        } else {
            tick_label(on_axis(*v, xr))
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(fig.x_label)
        .y_desc(fig.y_label)
        .axis_desc_style((FONT_FAMILY, text.desc).into_font())
        .label_style((FONT_FAMILY, text.label).into_font())
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .bold_line_style(BLACK.mix(0.15))
        .light_line_style(BLACK.mix(0.05));
    if integer_y {
        let span = (yr.1 - yr.0).ceil();
        mesh.y_labels((span as usize + 1).clamp(2, 12));
    }
    mesh.draw().map_err(e)?;

    if let Some([(x0, y0), (x1, y1)]) = fig.walls {
        let outline = vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)];
        chart.draw_series(std::iter::once(PathElement::new(outline, BLACK.stroke_width(2)))).map_err(e)?;
    }
    let band_color = RGBColor(212, 212, 212);
    for s in &fig.series {
        chart.draw_series(s.band.iter().map(|q| Polygon::new(q.to_vec(), band_color.filled()))).map_err(e)?;
    }
    let n = fig.series.len();
    let legend = fig.legend();
    let width = 2;
    for (i, s) in fig.series.iter().enumerate() {
        let color = series_color(i, n);
        let style = color.stroke_width(width);
        for (k, seg) in s.segments.iter().enumerate() {
            let ann = chart.draw_series(LineSeries::new(seg.iter().copied(), style)).map_err(e)?;
            if legend && k == 0 {
                ann.label(s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(3)));
            }
        }
        if fig.kind == Kind::Trajectory {
            if let Some(p) = s.start {
                // Hollow ring: white disc plus two 1-px rings (plotters' thick circle
                // outlines render with artefacts).
                chart
                    .draw_series([
                        Circle::new(p, 5, WHITE.filled()),
                        Circle::new(p, 5, color.stroke_width(1)),
                        Circle::new(p, 4, color.stroke_width(1)),
                    ])
                    .map_err(e)?;
            }
            if let Some(p) = s.end {
                chart.draw_series(std::iter::once(Circle::new(p, 5, color.filled()))).map_err(e)?;
            }
        }
        // A single finite point has no line: mark it so it is visible.
        if fig.markers || (fig.kind != Kind::Trajectory && s.segments.iter().all(|seg| seg.len() == 1)) {
            chart.draw_series(s.points().map(|p| Circle::new(p, 3, color.filled()))).map_err(e)?;
        }
    }
    if legend {
        chart
            .configure_series_labels()
            .position(fig.legend_corner(xr, yr))
            .margin(10)
            .label_font((FONT_FAMILY, text.label).into_font())
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

/// A tick at `v` on an axis spanning `range`: zero when it is zero but for the rounding of the
/// tick grid (a tick at −2.2e−16 on a 0…1 axis).
fn on_axis(v: f64, range: (f64, f64)) -> f64 {
    if v.abs() <= 1e-9 * (range.1 - range.0).abs() { 0.0 } else { v }
}

/// `v` rounded to `digits` significant digits.
fn significant(v: f64, digits: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    // A decimal exponent of a finite f64 is within ±400.
    #[allow(clippy::cast_possible_truncation)]
    let magnitude = v.abs().log10().floor() as i32;
    let scale = 10f64.powi(digits - 1 - magnitude);
    (v * scale).round() / scale
}

/// Compact tick label: up to 4 significant decimals, no trailing zeros, no "-0".
fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e6).contains(&a) {
        return format!("{v:.2e}");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".to_string() } else { s.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_dims(path: &Path) -> (u32, u32) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.len() > 24, "PNG too short");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        assert_eq!(&bytes[12..16], b"IHDR", "first chunk is IHDR");
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        (w, h)
    }

    fn check(png: &Path, svg: &Path, texts: &[&str]) {
        assert_eq!(png_dims(png), FIGURE_SIZE);
        let s = std::fs::read_to_string(svg).unwrap();
        assert!(s.starts_with("<svg") || s.contains("<svg"), "not an SVG");
        for t in texts {
            assert!(s.contains(t), "SVG lacks {t:?}");
        }
    }

    fn sample_plot() -> LinePlot {
        LinePlot {
            title: "Fiedler value λ₂".into(),
            x_label: "t (s)".into(),
            y_label: "λ₂(G) (1)".into(),
            series: vec![
                Series {
                    label: "λ₂(G)".into(),
                    points: (0..100).map(|i| (i as f64 * 0.1, (i as f64 * 0.1).sin())).collect(),
                },
                Series {
                    label: "λ₂(G∪)".into(),
                    points: vec![(0.0, 0.5), (f64::NAN, 1.0), (5.0, f64::INFINITY), (9.9, 1.5)],
                },
            ],
        }
    }

    /// The text elements of an SVG (tick labels, titles).
    fn svg_texts(svg: &Path) -> Vec<String> {
        let s = std::fs::read_to_string(svg).unwrap();
        s.split("<text")
            .skip(1)
            .filter_map(|t| Some(t.split_once('>')?.1.split_once("</text>")?.0.trim().to_owned()))
            .collect()
    }

    #[test]
    fn log_spacing_is_told_from_linear() {
        assert!(log_spaced(&[0.01, 0.03, 0.1, 0.3, 1.0]));
        assert!(log_spaced(&[20.0, 100.0, 1000.0]));
        assert!(!log_spaced(&[0.5, 1.0, 1.5, 2.0]));
        assert!(!log_spaced(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]));
        assert!(!log_spaced(&[0.0, 1.0, 10.0]));
        assert!(!log_spaced(&[1.0, 10.0]));
    }

    #[test]
    fn an_interval_is_a_band_clipped_to_the_measures_range_on_a_log_axis() {
        let dir = tempfile::tempdir().unwrap();
        let (png, svg) = (dir.path().join("i.png"), dir.path().join("i.svg"));
        // Polarisation over a log grid of gains, intervals reaching below 0 and above 1.
        let plot = IntervalPlot {
            title: "polarisation over K".into(),
            x_label: "K (log scale)".into(),
            y_label: "polarisation".into(),
            points: vec![(0.01, 0.2, -0.3, 0.7), (0.1, 0.5, 0.1, 0.9), (1.0, 0.9, 0.6, 1.4)],
            range: (0.0, 1.0),
            log_x: true,
        };
        interval_plot(&plot, &png, &svg).unwrap();
        check(&png, &svg, &["polarisation over K", "K (log scale)"]);
        let texts = svg_texts(&svg);
        // No tick below 0 or above about 1 (the padding), and the x ticks read as values.
        let numbers: Vec<f64> = texts.iter().filter_map(|t| t.trim().parse::<f64>().ok()).collect();
        assert!(numbers.iter().all(|v| *v >= 0.0), "{texts:?}");
        assert!(texts.iter().any(|t| t == "0.1") && texts.iter().any(|t| t == "0.01"), "{texts:?}");
        assert!(!texts.iter().any(|t| t == "0.0158"), "log ticks at round values only: {texts:?}");
        // The mean's points are marked: one circle per point.
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(svg_text.matches("<circle").count() >= 3, "{svg_text}");
    }

    #[test]
    fn a_heat_map_has_a_colour_bar_with_its_ends() {
        let dir = tempfile::tempdir().unwrap();
        let (png, svg) = (dir.path().join("h.png"), dir.path().join("h.svg"));
        let map = HeatMap {
            title: "groups".into(),
            x_label: "K".into(),
            y_label: "N".into(),
            xs: vec!["0.1".into(), "1".into()],
            ys: vec!["20".into()],
            values: vec![vec![2.0, 7.0]],
            range: Some((0.0, 10.0)),
        };
        heat_map(&map, &png, &svg).unwrap();
        let texts = svg_texts(&svg);
        // Cells with three decimals; the bar's ticks span the range.
        assert!(texts.iter().any(|t| t == "2.000") && texts.iter().any(|t| t == "7.000"), "{texts:?}");
        assert!(texts.iter().any(|t| t == "0") && texts.iter().any(|t| t == "10"), "{texts:?}");
    }

    #[test]
    fn plot_line_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let (png, svg) = (dir.path().join("l.png"), dir.path().join("l.svg"));
        line_plot(&sample_plot(), &png, &svg).unwrap();
        check(&png, &svg, &["Fiedler value λ₂", "t (s)", "λ₂(G) (1)", "λ₂(G∪)"]);
    }

    #[test]
    fn plot_step_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let (png, svg) = (dir.path().join("sub/s.png"), dir.path().join("sub/s.svg"));
        let plot = LinePlot {
            title: "Switching signal".into(),
            x_label: "t (s)".into(),
            y_label: "target id".into(),
            series: vec![Series {
                label: "agent 0".into(),
                points: vec![(0.0, 1.0), (2.0, 3.0), (3.5, 0.0), (7.0, 2.0), (10.0, 2.0)],
            }],
        };
        step_plot(&plot, &png, &svg).unwrap();
        check(&png, &svg, &["Switching signal", "t (s)", "target id"]);
    }

    #[test]
    fn plot_trajectory_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let (png, svg) = (dir.path().join("t.png"), dir.path().join("t.svg"));
        let paths: Vec<Trajectory> = (0..3)
            .map(|a| Trajectory {
                label: format!("agent {a}"),
                points: (0..50).map(|i| (i as f64 * 0.2, a as f64 + (i as f64 * 0.3).cos())).collect(),
                band: Vec::new(),
            })
            .collect();
        trajectory_plot("Paths", &paths, &png, &svg).unwrap();
        check(&png, &svg, &["Paths", "x (m)", "y (m)", "agent 2"]);
    }

    #[test]
    fn plot_empty_and_constant_do_not_panic() {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n);
        let empty = LinePlot { title: "empty".into(), x_label: "x".into(), y_label: "y".into(), series: vec![] };
        line_plot(&empty, &p("e.png"), &p("e.svg")).unwrap();
        step_plot(&empty, &p("es.png"), &p("es.svg")).unwrap();
        let mut with_empty = empty.clone();
        with_empty.series.push(Series::default());
        with_empty.series.push(Series { label: "nan".into(), points: vec![(f64::NAN, f64::NAN)] });
        line_plot(&with_empty, &p("e2.png"), &p("e2.svg")).unwrap();
        step_plot(&with_empty, &p("e3.png"), &p("e3.svg")).unwrap();
        trajectory_plot("none", &[], &p("t0.png"), &p("t0.svg")).unwrap();
        trajectory_plot("one empty", &[Trajectory::default()], &p("t1.png"), &p("t1.svg")).unwrap();

        let constant = LinePlot {
            title: "constant".into(),
            x_label: "t (s)".into(),
            y_label: "v".into(),
            series: vec![Series { label: "c".into(), points: vec![(1.0, 3.0), (1.0, 3.0)] }],
        };
        line_plot(&constant, &p("c.png"), &p("c.svg")).unwrap();
        step_plot(&constant, &p("cs.png"), &p("cs.svg")).unwrap();
        let still = Trajectory { label: "still".into(), points: vec![(2.0, -1.0); 5], band: Vec::new() };
        trajectory_plot("still", &[still], &p("tc.png"), &p("tc.svg")).unwrap();
        check(&p("tc.png"), &p("tc.svg"), &["still"]);
        check(&p("c.png"), &p("c.svg"), &["constant"]);
    }

    #[test]
    fn plot_grid_of_panels_with_a_band() {
        let dir = tempfile::tempdir().unwrap();
        let (png, svg) = (dir.path().join("g.png"), dir.path().join("g.svg"));
        let path: Vec<(f64, f64)> = (0..40).map(|i| (i as f64 * 0.1, (i as f64 * 0.2).sin())).collect();
        let banded = Trajectory { label: "mean".into(), points: path.clone(), band: vec![0.1; path.len()] };
        let panels = vec![
            Panel::Line(sample_plot()),
            Panel::Step(sample_plot()),
            Panel::Trajectories { title: "with band".into(), paths: vec![banded.clone()], walls: None },
            Panel::Trajectories {
                title: "two".into(),
                paths: vec![banded, Trajectory::default()],
                walls: Some([(-2.0, -2.0), (2.0, 2.0)]),
            },
            Panel::Line(LinePlot { title: "fifth".into(), ..LinePlot::default() }),
        ];
        grid_plot("Grid title", &panels, 3, &png, &svg).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!((w, h), (3 * PANEL_SIZE.0, 2 * PANEL_SIZE.1 + GRID_TITLE_HEIGHT));
        let (png1, svg1) = (dir.path().join("g1.png"), dir.path().join("g1.svg"));
        grid_plot("one column", &panels[..2], 1, &png1, &svg1).unwrap();
        assert_eq!(png_dims(&png1), (GRID_MIN_WIDTH, 2 * PANEL_SIZE.1 + GRID_TITLE_HEIGHT));
        let s = std::fs::read_to_string(&svg).unwrap();
        for t in ["Grid title", "with band", "two", "fifth", "Fiedler value λ₂"] {
            assert!(s.contains(t), "SVG lacks {t:?}");
        }
        // The band is drawn as filled polygons in the band colour, one per step.
        assert!(s.matches("fill=\"#D4D4D4\"").count() >= 2 * 39, "band quadrilaterals missing");
        grid_plot("empty", &[], 2, &png, &svg).unwrap();
    }

    #[test]
    fn plot_helpers() {
        assert_eq!(padded(f64::INFINITY, f64::NEG_INFINITY, 0.1), (0.0, 1.0));
        assert_eq!(padded(2.0, 2.0, 0.1), (1.5, 2.5));
        let (x, y) = equal_aspect((0.0, 1.0), (0.0, 4.0), 200, 100);
        assert!(((x.1 - x.0) / 200.0 - (y.1 - y.0) / 100.0).abs() < 1e-12);
        assert_eq!(tick_label(-0.0), "0");
        // The tick grid's rounding of zero is zero; a small value on a small axis is not.
        assert_eq!(tick_label(on_axis(-2.220_446e-16, (-1.2, 1.2))), "0");
        assert_eq!(tick_label(on_axis(1e-5, (0.0, 4e-5))), "1.00e-5");
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(3.0), "3");
        assert_eq!(series_color(13, 3), PALETTE[1]);
        assert_eq!(series_color(5, 20), series_color(5, 20));
        // Many series: every one of 40 gets its own colour.
        let many: Vec<RGBColor> = (0..40).map(|i| series_color(i, 40)).collect();
        for (i, c) in many.iter().enumerate() {
            assert!(many[..i].iter().all(|d| d != c), "series {i} repeats a colour");
        }
    }
}

/// Values over a grid of two parameters: one cell per (x, y) pair, coloured on one scale from
/// `range.0` (dark blue) to `range.1` (yellow), each cell labelled with its value.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HeatMap {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Column labels (the x grid values) and row labels (the y grid values), bottom to top.
    pub xs: Vec<String>,
    pub ys: Vec<String>,
    /// `values[row][column]`; non-finite cells are drawn grey and labelled "–".
    pub values: Vec<Vec<f64>>,
    /// The colour scale's ends (e.g. (0, 1) for polarisation); `None`: the data's range.
    pub range: Option<(f64, f64)>,
}

/// A viridis-like scale: `u` in [0, 1] from dark blue through teal and green to yellow.
fn scale_colour(u: f64) -> RGBColor {
    const STOPS: [(f64, (f64, f64, f64)); 5] = [
        (0.0, (68.0, 1.0, 84.0)),
        (0.25, (59.0, 82.0, 139.0)),
        (0.5, (33.0, 145.0, 140.0)),
        (0.75, (94.0, 201.0, 98.0)),
        (1.0, (253.0, 231.0, 37.0)),
    ];
    let u = if u.is_finite() { u.clamp(0.0, 1.0) } else { 0.0 };
    let i = STOPS.iter().rposition(|(s, _)| *s <= u).unwrap_or(0).min(STOPS.len() - 2);
    let ((a, ca), (b, cb)) = (STOPS[i], STOPS[i + 1]);
    let f = (u - a) / (b - a);
    let mix = |p: f64, q: f64| {
        // Between two channel values in 0..=255: the cast is exact after the clamp.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let v = (p + f * (q - p)).round().clamp(0.0, 255.0) as u8;
        v
    };
    RGBColor(mix(ca.0, cb.0), mix(ca.1, cb.1), mix(ca.2, cb.2))
}

/// A [`HeatMap`] as PNG and SVG.
pub fn heat_map(map: &HeatMap, png: &Path, svg: &Path) -> Result<(), PlotError> {
    prepare(png, svg)?;
    paint_heat_map(map, BitMapBackend::new(png, FIGURE_SIZE).into_drawing_area()).map_err(draw_error(png))?;
    paint_heat_map(map, SVGBackend::new(svg, FIGURE_SIZE).into_drawing_area()).map_err(draw_error(svg))?;
    Ok(())
}

fn paint_heat_map<DB: DrawingBackend>(map: &HeatMap, root: DrawingArea<DB, Shift>) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let text = FIGURE_TEXT;
    let area = root.margin(10, 0, 0, 0).titled(&map.title, (FONT_FAMILY, text.title).into_font()).map_err(e)?;
    let area = area.margin(6, 10, 10, 30);
    // The cells on the left, the colour bar on the right.
    let (w, _) = area.dim_in_pixel();
    let (area, bar) = area.split_horizontally(w.saturating_sub(COLOUR_BAR_PX));
    let (nx, ny) = (map.xs.len().max(1), map.ys.len().max(1));
    let finite: Vec<f64> = map.values.iter().flatten().copied().filter(|v| v.is_finite()).collect();
    let (lo, hi) = map.range.unwrap_or_else(|| {
        let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() { (lo, if hi > lo { hi } else { lo + 1.0 }) } else { (0.0, 1.0) }
    });
    let (nxf, nyf) = (nx as f64, ny as f64);
    let mut chart = ChartBuilder::on(&area)
        .x_label_area_size(50)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..nxf, 0.0..nyf)
        .map_err(e)?;
    let label = |labels: &[String], v: f64| {
        // Cell centres only (i + 0.5): the cast is of a small non-negative index.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let i = v.floor() as usize;
        if (v - (i as f64 + 0.5)).abs() < 1e-6 { labels.get(i).cloned().unwrap_or_default() } else { String::new() }
    };
    let (xf, yf) = (|v: &f64| label(&map.xs, *v), |v: &f64| label(&map.ys, *v));
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(map.x_label.as_str())
        .y_desc(map.y_label.as_str())
        .axis_desc_style((FONT_FAMILY, text.desc).into_font())
        .label_style((FONT_FAMILY, text.label).into_font())
        .x_labels(2 * nx + 1)
        .y_labels(2 * ny + 1)
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .draw()
        .map_err(e)?;
    for (row, values) in map.values.iter().enumerate() {
        for (col, v) in values.iter().enumerate() {
            let (x, y) = (col as f64, row as f64);
            let fill = if v.is_finite() { scale_colour((v - lo) / (hi - lo)) } else { RGBColor(200, 200, 200) };
            chart
                .draw_series(std::iter::once(Rectangle::new([(x, y), (x + 1.0, y + 1.0)], fill.filled())))
                .map_err(e)?;
            let shown = if v.is_finite() { cell_label(*v) } else { "–".to_owned() };
            let light = v.is_finite() && (v - lo) / (hi - lo) < 0.6;
            let colour = if light { WHITE } else { BLACK };
            let style =
                (FONT_FAMILY, text.label).into_font().color(&colour).pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                ));
            chart.draw_series(std::iter::once(Text::new(shown, (x + 0.5, y + 0.5), style))).map_err(e)?;
        }
    }
    // The colour bar: the scale from lo (bottom) to hi (top) beside the cells, with value ticks;
    // drawn in pixels, its height that of the cells (the chart's bottom 50 px hold the x labels).
    let (_, h) = bar.dim_in_pixel();
    let (top, bottom) = (0i32, i32::try_from(h).unwrap_or(i32::MAX).saturating_sub(50));
    let (left, right) = (16i32, 40i32);
    let steps = 64;
    for k in 0..steps {
        let y = |f: i32| bottom - (bottom - top) * f / steps;
        let colour = scale_colour((f64::from(k) + 0.5) / f64::from(steps));
        bar.draw(&Rectangle::new([(left, y(k + 1)), (right, y(k))], colour.filled())).map_err(e)?;
    }
    bar.draw(&Rectangle::new([(left, top), (right, bottom)], BLACK.mix(0.5).stroke_width(1))).map_err(e)?;
    let ticks = 5;
    for k in 0..=ticks {
        let f = f64::from(k) / f64::from(ticks);
        let y = bottom - ((f64::from(bottom - top)) * f).round() as i32;
        bar.draw(&PathElement::new(vec![(right, y), (right + 5, y)], BLACK.stroke_width(1))).map_err(e)?;
        let label = tick_label(on_axis(significant(lo + f * (hi - lo), 3), (lo, hi)));
        let style = (FONT_FAMILY, text.label).into_font().color(&BLACK).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Left,
            plotters::style::text_anchor::VPos::Center,
        ));
        bar.draw(&Text::new(label, (right + 9, y), style)).map_err(e)?;
    }
    Ok(())
}

/// Width of a heat map's colour bar with its labels (px).
const COLOUR_BAR_PX: u32 = 130;

/// A heat map cell's value: three decimals below 10, fewer above.
fn cell_label(v: f64) -> String {
    let a = v.abs();
    if a < 10.0 {
        format!("{v:.3}")
    } else if a < 1000.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}
