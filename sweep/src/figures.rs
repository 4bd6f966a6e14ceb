//! The report's figures, each drawn twice from the same code: a PNG (for a quick look, and for
//! the Markdown report) and an SVG (for a paper). Plotters draws them with no system library:
//! text goes through `ab_glyph`, with DejaVu Sans read at run time from [`FONT_PATH`] (Debian's
//! `fonts-dejavu-core`; scripts/env.sh must install it), so that a missing font is a clear error
//! naming the file instead of a link-time dependency on fontconfig or freetype.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::error::SweepError;

/// The font every figure's text is set in. scripts/env.sh must install it (Debian package
/// `fonts-dejavu-core`).
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Width and height of every PNG, in pixels (and of every SVG, in user units).
pub const FIGURE_SIZE: (u32, u32) = (960, 600);

/// A figure, drawn.
#[derive(Debug, Clone)]
pub struct Figure {
    /// The PNG file's bytes.
    pub png: Vec<u8>,
    /// The SVG file's text.
    pub svg: String,
}

/// One group's line: (x, y) points, and optionally a band of ±`band` around each point.
#[derive(Debug, Clone)]
pub struct Line {
    /// The legend's text.
    pub label: String,
    /// (x, y), ascending in x.
    pub points: Vec<(f64, f64)>,
    /// Half-widths of the shaded band, one per point (empty: no band).
    pub band: Vec<f64>,
}

/// Lines of more points than this are drawn 1 pixel wide (see [`Chart`]'s drawing).
const DENSE_POINTS: usize = 200;

/// Colour-blind safe (Okabe and Ito), in the order groups come.
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(100, 100, 100),
    RGBColor(240, 228, 66),
];

/// Reads and registers the font once per process (plotters keeps a global table and wants the
/// bytes for the program's life, hence the leak of one 700 kB file). Every call after a failure
/// gives the same error.
fn ensure_font() -> Result<(), SweepError> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| load_font(Path::new(FONT_PATH)))
        .clone()
        .map_err(|reason| SweepError::Figure {
            path: FONT_PATH.into(),
            reason,
        })
}

fn load_font(path: &Path) -> Result<(), String> {
    let bytes = std::fs::read(path).map_err(|e| {
        format!("cannot read the figures' font ({e}); install Debian's fonts-dejavu-core (scripts/env.sh does)")
    })?;
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    register_font("sans-serif", FontStyle::Normal, bytes)
        .map_err(|_| "is not a TrueType or OpenType font".to_string())
}

/// What a chart shows besides its lines.
struct Axes<'a> {
    title: &'a str,
    x_desc: &'a str,
    y_desc: &'a str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    /// Where the legend goes, out of the data's way.
    legend: SeriesLabelPosition,
    /// Decimals of each axis's labels ([`decimals_for`] its range).
    x_decimals: usize,
    y_decimals: usize,
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    axes: &Axes,
    lines: &[Line],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(root)
        .caption(axes.title, ("sans-serif", 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(axes.x.clone(), axes.y.clone())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(axes.x_desc)
        .y_desc(axes.y_desc)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .x_label_formatter(&|x| format!("{x:.*}", axes.x_decimals))
        .y_label_formatter(&|y| format!("{y:.*}", axes.y_decimals))
        .light_line_style(RGBColor(246, 246, 246))
        .bold_line_style(RGBColor(210, 210, 210))
        .draw()
        .map_err(e)?;
    for (i, line) in lines.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        if line.band.len() == line.points.len() && line.points.len() > 1 {
            let upper = line
                .points
                .iter()
                .zip(&line.band)
                .map(|(&(x, y), b)| (x, y + b));
            let lower = line
                .points
                .iter()
                .zip(&line.band)
                .rev()
                .map(|(&(x, y), b)| (x, y - b));
            chart
                .draw_series(std::iter::once(Polygon::new(
                    upper.chain(lower).collect::<Vec<_>>(),
                    color.mix(0.18).filled(),
                )))
                .map_err(e)?;
        }
        // A thick polyline joins its segments with mitres, which spike far past the data where a
        // dense series (a std per rollout step) turns sharply; such series are drawn thin.
        let width = if line.points.len() > DENSE_POINTS {
            1
        } else {
            3
        };
        chart
            .draw_series(LineSeries::new(
                line.points.iter().copied(),
                color.stroke_width(width),
            ))
            .map_err(e)?
            .label(line.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
        if !line.band.is_empty() {
            // Points mark the checkpoints evaluated (and keep a one-checkpoint group visible).
            chart
                .draw_series(
                    line.points
                        .iter()
                        .map(|&p| Circle::new(p, 4, color.filled())),
                )
                .map_err(e)?;
        }
    }
    chart
        .configure_series_labels()
        .position(axes.legend.clone())
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(150, 150, 150))
        .margin(12)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

/// What can be drawn on any plotters backend (the PNG's and the SVG's come from one code).
trait Drawing {
    fn draw_on<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static;
}

struct Chart<'a> {
    axes: &'a Axes<'a>,
    lines: &'a [Line],
}

impl Drawing for Chart<'_> {
    fn draw_on<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        draw(root, self.axes, self.lines)
    }
}

/// Draws the chart into both formats; `name` names the figure in errors.
fn render(name: &Path, axes: &Axes, lines: &[Line]) -> Result<Figure, SweepError> {
    render_drawing(name, FIGURE_SIZE, &Chart { axes, lines })
}

fn render_drawing(
    name: &Path,
    size: (u32, u32),
    drawing: &impl Drawing,
) -> Result<Figure, SweepError> {
    ensure_font()?;
    let bad = |reason: String| SweepError::Figure {
        path: name.to_path_buf(),
        reason,
    };
    let (w, h) = size;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        drawing.draw_on(&root).map_err(bad)?;
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        drawing.draw_on(&root).map_err(bad)?;
    }
    let mut png = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(|e| bad(e.to_string()))?;
        writer
            .write_image_data(&rgb)
            .map_err(|e| bad(e.to_string()))?;
    }
    Ok(Figure { png, svg })
}

/// The paper's Figure 4 (left): for each group, the fraction of its runs (seeds) whose score is
/// above tau, for tau on the x axis (`lines`' points: (tau, fraction); [`profile_steps`] gives
/// the exact step function). `name` names it in errors.
pub fn profile(name: &Path, lines: &[Line]) -> Result<Figure, SweepError> {
    let axes = Axes {
        title: "Performance profile",
        x_desc: "normalised score threshold τ",
        y_desc: "fraction of runs with score > τ",
        x: 0.0..100.0,
        y: 0.0..1.05,
        legend: SeriesLabelPosition::LowerLeft,
        x_decimals: 0,
        y_decimals: 1,
    };
    render(name, &axes, lines)
}

/// The exact points of a performance profile over tau in [0, 100]: the fraction of `scores`
/// above tau is a step function that drops at each score, so it is drawn as one (vertical
/// drops at the scores) rather than sampled at whole taus, which would slant every drop.
pub fn profile_steps(scores: &[f64]) -> Vec<(f64, f64)> {
    if scores.is_empty() {
        return vec![(0.0, 0.0), (100.0, 0.0), (100.0, 0.0)];
    }
    let n = scores.len() as f64;
    let above = |t: f64| scores.iter().filter(|&&s| s > t).count() as f64 / n;
    let at_least = |t: f64| scores.iter().filter(|&&s| s >= t).count() as f64 / n;
    let mut drops: Vec<f64> = scores
        .iter()
        .copied()
        .filter(|&s| s > 0.0 && s < 100.0)
        .collect();
    drops.sort_by(f64::total_cmp);
    drops.dedup();
    let mut points = vec![(0.0, above(0.0))];
    for s in drops {
        points.push((s, at_least(s)));
        points.push((s, above(s)));
    }
    // Runs that scored exactly 100 stay above every tau below it: level to 100, then the drop.
    points.push((100.0, at_least(100.0)));
    points.push((100.0, above(100.0)));
    points
}

/// Learning curves: for each group, the mean score over seeds at each checkpoint step, with a
/// band of ± one standard deviation. `name` names it in errors.
pub fn curves(name: &Path, lines: &[Line]) -> Result<Figure, SweepError> {
    let text = (
        "Learning curves (mean ± std over seeds)",
        "training step (checkpoint)",
        "normalised score",
    );
    banded(name, text, lines)
}

/// The paper's Figure 3 (left): success % against the waypoint horizon K, mean ± std over seeds,
/// one line per task. `name` names it in errors.
pub fn horizon(name: &Path, lines: &[Line]) -> Result<Figure, SweepError> {
    let text = (
        "Success against the waypoint horizon (mean ± std over seeds)",
        "K (steps ahead of the state that the waypoint network predicts; 0: global goal)",
        "success %",
    );
    banded(name, text, lines)
}

/// The paper's Figure 3 (right): success % against the goal waypoint network's held-out RMSE,
/// its training length varied, mean ± std over seeds, one line per task and horizon. `name`
/// names it in errors.
pub fn waypoint_rmse(name: &Path, lines: &[Line]) -> Result<Figure, SweepError> {
    let text = (
        "Success against the waypoint network's held-out RMSE (mean ± std over seeds)",
        "held-out RMSE of the goal waypoint network (its training steps varied)",
        "success %",
    );
    banded(name, text, lines)
}

/// The paper's Figure 4 (right): the standard deviation of the CRTG input over episodes at each
/// rollout step, one line per group. `name` names it in errors.
pub fn crtg_std(name: &Path, lines: &[Line]) -> Result<Figure, SweepError> {
    let text = (
        "Std of the CRTG input along rollouts (over episodes)",
        "rollout step",
        "std of the CRTG the policy reads",
    );
    banded(name, text, lines)
}

/// The paper's Figure 2 (right), as a CDF: for each group, the share of its evaluation episodes
/// that reached the goal within each number of steps. `name` names it in errors.
pub fn time_to_goal(name: &Path, lines: &[Line]) -> Result<Figure, SweepError> {
    let text = (
        "Time to the goal (all seeds' final episodes)",
        "env steps from the start",
        "% of episodes at the goal",
    );
    banded(name, text, lines)
}

/// Lines with ± bands over x (checkpoint steps, horizons), y from 0; `(title, x, y)` texts.
fn banded(
    name: &Path,
    (title, x_desc, y_desc): (&str, &str, &str),
    lines: &[Line],
) -> Result<Figure, SweepError> {
    let xs = lines.iter().flat_map(|l| l.points.iter().map(|p| p.0));
    let (x_lo, x_hi) = bounds(xs);
    // A little room either side, so that the first and last checkpoints' marks show whole.
    let x_pad = (x_hi - x_lo) * 0.02;
    let (x_lo, x_hi) = (x_lo - x_pad, x_hi + x_pad);
    let ys = lines.iter().flat_map(|l| {
        l.points
            .iter()
            .zip(l.band.iter().chain(std::iter::repeat(&0.0)))
            .flat_map(|(p, b)| [p.1 - b, p.1 + b])
    });
    let (y_lo, y_hi) = bounds(ys);
    // Scores start at 0 in the paper's plots; a band below it still shows.
    let y_lo = y_lo.min(0.0);
    let pad = (y_hi - y_lo) * 0.05;
    let axes = Axes {
        title,
        x_desc,
        y_desc,
        x: x_lo..x_hi,
        y: y_lo - if y_lo < 0.0 { pad } else { 0.0 }..y_hi + pad,
        legend: SeriesLabelPosition::LowerRight,
        x_decimals: decimals_for(x_hi - x_lo),
        y_decimals: decimals_for(y_hi - y_lo),
    };
    render(name, &axes, lines)
}

/// Decimals that tell an axis's labels apart: whole numbers on a wide range (steps, scores), tenths
/// or hundredths on a narrow one (a few points of score, an RMSE, a std of a scaled return).
fn decimals_for(range: f64) -> usize {
    match range {
        r if r < 1.0 => 2,
        r if r < 10.0 => 1,
        _ => 0,
    }
}

/// One panel of the maze figure: a group's evaluation rollouts on the maze, and the waypoints
/// the farm answered along them.
#[derive(Debug, Clone)]
pub struct MazePanel {
    /// The panel's title (the group, and how many of its episodes reached the goal).
    pub label: String,
    /// Each episode's positions, (x, y) per step.
    pub paths: Vec<Vec<(f64, f64)>>,
    /// Each episode's waypoints, (x, y) per step (empty for a variant without them).
    pub waypoints: Vec<Vec<(f64, f64)>>,
    /// The evaluation's (start, goal) pairs, (x, y) each: one, or a multi-task maze's every
    /// task (OGBench's five): `tasks::TaskSpec::start_goals_on_map`.
    pub start_goals: Vec<((f64, f64), (f64, f64))>,
    /// How often each part of the maze was visited, drawn under the paths (D4RL's dataset
    /// pages draw their coverage so).
    pub visits: Option<Visits>,
}

/// Visit counts over a maze, `per_cell` x `per_cell` squares to a cell, in the figures'
/// coordinates (cells, centred, y up: [`tasks::TaskSpec::xy_on_map`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Visits {
    rows: usize,
    cols: usize,
    per_cell: usize,
    /// Row-major from the map's top-left square.
    counts: Vec<u64>,
}

impl Visits {
    /// No visits yet, on a map of `rows` x `cols` cells.
    pub fn new(rows: usize, cols: usize, per_cell: usize) -> Visits {
        let per_cell = per_cell.max(1);
        Visits {
            rows,
            cols,
            per_cell,
            counts: vec![0; rows * cols * per_cell * per_cell],
        }
    }

    /// Counts a visit at `(x, y)`; a point off the map is left out.
    pub fn add(&mut self, (x, y): (f64, f64)) {
        let n = self.per_cell as f64;
        let col = ((x + self.cols as f64 / 2.0) * n).floor();
        let row = ((self.rows as f64 / 2.0 - y) * n).floor();
        let (w, h) = (self.cols * self.per_cell, self.rows * self.per_cell);
        if col >= 0.0 && row >= 0.0 && (col as usize) < w && (row as usize) < h {
            self.counts[row as usize * w + col as usize] += 1;
        }
    }

    /// The visits counted, in all.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Each visited square: its corners in the figures' coordinates and its shade in [0, 1]
    /// (log-scaled, so that a corridor visited a little still shows beside a start visited much).
    fn squares(&self) -> impl Iterator<Item = ([(f64, f64); 2], f64)> + '_ {
        let w = self.cols * self.per_cell;
        let max = self.counts.iter().copied().max().unwrap_or(0).max(1) as f64;
        let side = 1.0 / self.per_cell as f64;
        self.counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(move |(i, &c)| {
                let (row, col) = ((i / w) as f64, (i % w) as f64);
                let x = col * side - self.cols as f64 / 2.0;
                let y = self.rows as f64 / 2.0 - row * side;
                (
                    [(x, y), (x + side, y - side)],
                    (1.0 + c as f64).ln() / (1.0 + max).ln(),
                )
            })
    }
}

struct MazeFigure<'a> {
    map: &'a [&'a str],
    panels: &'a [MazePanel],
    waypoint_every: usize,
}

impl Drawing for MazeFigure<'_> {
    fn draw_on<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (rows, cols) = (
            self.map.len() as f64,
            self.map.first().map_or(0, |r| r.len()) as f64,
        );
        let areas = root.split_evenly((1, self.panels.len().max(1)));
        for (panel, area) in self.panels.iter().zip(&areas) {
            // A long group name in a smaller type rather than over its neighbour's.
            let width = area.dim_in_pixel().0 as f64;
            let size =
                (width / (0.56 * panel.label.chars().count().max(1) as f64)).clamp(9.0, 20.0);
            let mut chart = ChartBuilder::on(area)
                .caption(panel.label.as_str(), ("sans-serif", size))
                .margin(12)
                .build_cartesian_2d(-cols / 2.0..cols / 2.0, -rows / 2.0..rows / 2.0)
                .map_err(e)?;
            // Walls: cell (r, c) spans x in [c - W/2, c + 1 - W/2], y in [H/2 - r - 1, H/2 - r].
            let walls = self.map.iter().enumerate().flat_map(|(r, row)| {
                row.bytes()
                    .enumerate()
                    .filter(|&(_, b)| b == b'1')
                    .map(move |(c, _)| {
                        let (x, y) = (c as f64 - cols / 2.0, rows / 2.0 - r as f64);
                        Rectangle::new(
                            [(x, y), (x + 1.0, y - 1.0)],
                            RGBColor(120, 120, 120).filled(),
                        )
                    })
            });
            if let Some(v) = &panel.visits {
                // White to a dark blue.
                let shade = |t: f64| {
                    let mix = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
                    RGBColor(mix(255.0, 8.0), mix(255.0, 48.0), mix(255.0, 107.0))
                };
                chart
                    .draw_series(
                        v.squares()
                            .map(|(corners, t)| Rectangle::new(corners, shade(t).filled())),
                    )
                    .map_err(e)?;
            }
            chart.draw_series(walls).map_err(e)?;
            for (i, path) in panel.paths.iter().enumerate() {
                let color = PALETTE[i % PALETTE.len()];
                chart
                    .draw_series(LineSeries::new(path.iter().copied(), color.stroke_width(2)))
                    .map_err(e)?;
                if let Some(w) = panel.waypoints.get(i) {
                    // Every few steps, the waypoint and a faint line from the state that got it.
                    let every = self.waypoint_every.max(1);
                    let marks = path.iter().zip(w).step_by(every);
                    chart
                        .draw_series(marks.clone().map(|(&s, &p)| {
                            PathElement::new(vec![s, p], color.mix(0.35).stroke_width(1))
                        }))
                        .map_err(e)?;
                    chart
                        .draw_series(marks.map(|(_, &p)| Circle::new(p, 3, color.stroke_width(1))))
                        .map_err(e)?;
                }
            }
            chart
                .draw_series(
                    (panel.start_goals.iter())
                        .map(|&(start, _)| Circle::new(start, 7, BLACK.filled())),
                )
                .map_err(e)?;
            chart
                .draw_series(
                    (panel.start_goals.iter()).map(|&(_, goal)| {
                        TriangleMarker::new(goal, 10, RGBColor(213, 94, 0).filled())
                    }),
                )
                .map_err(e)?;
        }
        root.present().map_err(e)
    }
}

/// The paper's Figure 2 for a maze task: one panel per group, each with evaluation
/// rollouts (lines) from the start (black dot) toward the goal (triangle), and every
/// `waypoint_every`-th step's waypoint (circle, joined to the state it was answered for).
/// `map` is the maze's rows from the top (`tasks::maze_map`).
pub fn maze(
    name: &Path,
    map: &[&str],
    panels: &[MazePanel],
    waypoint_every: usize,
) -> Result<Figure, SweepError> {
    let (rows, cols) = (map.len() as u32, map.first().map_or(1, |r| r.len()) as u32);
    // Square cells: each panel as wide as the figure's height allows.
    let cell = (560 / cols.max(1)).min(480 / rows.max(1)).max(8);
    let size = (
        (cols * cell + 24) * panels.len().max(1) as u32,
        rows * cell + 60,
    );
    render_drawing(
        name,
        size,
        &MazeFigure {
            map,
            panels,
            waypoint_every,
        },
    )
}

/// The finite range of `xs`, widened where it is a single value so that an axis can be drawn.
fn bounds(xs: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = xs
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
    if lo > hi {
        (0.0, 1.0)
    } else if hi - lo < 1e-9 {
        (
            lo - 1.0_f64.max(lo.abs() * 0.1),
            hi + 1.0_f64.max(hi.abs() * 0.1),
        )
    } else {
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_font_names_the_file_and_the_package() {
        let e = load_font(Path::new("/nonexistent/DejaVuSans.ttf")).unwrap_err();
        assert!(e.contains("fonts-dejavu-core"), "{e}");
        let e = SweepError::Figure {
            path: "/nonexistent/DejaVuSans.ttf".into(),
            reason: e,
        }
        .to_string();
        assert!(e.contains("/nonexistent/DejaVuSans.ttf"), "{e}");
    }

    #[test]
    fn a_profile_drops_at_each_score() {
        assert_eq!(
            profile_steps(&[10.0, 20.0, 20.0, 150.0]),
            [
                (0.0, 1.0),
                (10.0, 1.0),
                (10.0, 0.75),
                (20.0, 0.75),
                (20.0, 0.25),
                (100.0, 0.25),
                (100.0, 0.25)
            ]
        );
        assert_eq!(
            profile_steps(&[0.0, -5.0]),
            [(0.0, 0.0), (100.0, 0.0), (100.0, 0.0)]
        );
        // A run at exactly 100 stays above every tau below it, and drops at 100 (not before).
        assert_eq!(
            profile_steps(&[60.0, 100.0]),
            [
                (0.0, 1.0),
                (60.0, 1.0),
                (60.0, 0.5),
                (100.0, 0.5),
                (100.0, 0.0)
            ]
        );
    }

    #[test]
    fn visits_count_by_square_and_leave_out_what_is_off_the_map() {
        // A 2 x 4 map, 2 squares to a cell: x in [-2, 2], y in [-1, 1].
        let mut v = Visits::new(2, 4, 2);
        v.add((-1.9, 0.9)); // the top-left square
        v.add((-1.8, 0.8));
        v.add((1.9, -0.9)); // the bottom-right square
        v.add((2.5, 0.0)); // off the map
        assert_eq!(v.total(), 3);
        let squares: Vec<_> = v.squares().collect();
        assert_eq!(squares.len(), 2);
        assert_eq!(squares[0].0, [(-2.0, 1.0), (-1.5, 0.5)]);
        assert_eq!(squares[0].1, 1.0, "the most visited square is the darkest");
        assert_eq!(squares[1].0, [(1.5, -0.5), (2.0, -1.0)]);
        assert!(squares[1].1 < 1.0);
    }

    #[test]
    fn axis_labels_tell_their_ticks_apart() {
        // An RMSE axis from 0.61 to 1.02 ticks every 0.05: whole numbers would print "1" at each.
        let ticks = |lo: f64, step: f64, n: usize| -> Vec<String> {
            let d = decimals_for(step * n as f64);
            (0..=n)
                .map(|i| format!("{:.*}", d, lo + step * i as f64))
                .collect()
        };
        for (lo, step, n) in [(0.6, 0.05, 8), (2.0, 0.5, 10), (0.0, 1000.0, 5)] {
            let labels = ticks(lo, step, n);
            let mut distinct = labels.clone();
            distinct.dedup();
            assert_eq!(distinct, labels, "ticks every {step} from {lo}");
        }
        assert_eq!(decimals_for(100.0), 0, "a score axis keeps whole numbers");
    }

    #[test]
    fn bounds_widen_a_single_value_and_ignore_non_finite_ones() {
        assert_eq!(bounds([3.0, f64::NAN, 1.0].into_iter()), (1.0, 3.0));
        let (lo, hi) = bounds([500.0].into_iter());
        assert!(lo < 500.0 && hi > 500.0);
        assert_eq!(bounds(std::iter::empty()), (0.0, 1.0));
    }
}
