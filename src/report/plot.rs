//! Figures (plotters): line charts with error bars and false-colour maps with a labelled
//! colour bar, as SVG and PNG. Each file is drawn to a temporary path and renamed, so it
//! is whole or absent. Fonts come from the `dejavu` crate, registered once.

use crate::error::{Error, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// One line of a chart; `err` gives symmetric error bars (e.g. 2 standard errors).
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub err: Option<Vec<f64>>,
    /// Draw markers only (no line), e.g. for Monte Carlo checks.
    pub markers_only: bool,
}

fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

fn perr<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> Error + '_ {
    move |e| Error::failure(format!("cannot draw {}: {e}", path.display()))
}

const PALETTE: [RGBColor; 10] = [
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
];

/// Writes `stem.EXT` for each extension ("svg", "png") via a temporary file + rename:
/// a white area of `size` pixels on which `draw` (or `draw_png`, the same drawing for
/// the other backend) draws.
fn write_both(
    stem: &Path,
    exts: &[&str],
    size: (u32, u32),
    draw: &dyn Fn(&DrawingArea<SVGBackend, Shift>) -> Result<()>,
    draw_png: &dyn Fn(&DrawingArea<BitMapBackend, Shift>) -> Result<()>,
) -> Result<Vec<PathBuf>> {
    register_fonts();
    let mut written = Vec::new();
    for ext in exts {
        let path = stem.with_extension(ext);
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir)
            .map_err(|e| Error::failure(format!("cannot create {}: {e}", dir.display())))?;
        let tmp = dir.join(format!(
            ".{}.tmp{}.{ext}",
            stem.file_name().and_then(|s| s.to_str()).unwrap_or("fig"),
            std::process::id()
        ));
        let res = match *ext {
            "svg" => {
                let root = SVGBackend::new(&tmp, size).into_drawing_area();
                root.fill(&WHITE)
                    .map_err(perr(stem))
                    .and_then(|_| draw(&root))
                    .and_then(|_| root.present().map_err(perr(&path)))
            }
            _ => {
                let root = BitMapBackend::new(&tmp, size).into_drawing_area();
                root.fill(&WHITE)
                    .map_err(perr(stem))
                    .and_then(|_| draw_png(&root))
                    .and_then(|_| root.present().map_err(perr(&path)))
            }
        };
        if let Err(e) = res {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        std::fs::rename(&tmp, &path)
            .map_err(|e| Error::failure(format!("cannot write {}: {e}", path.display())))?;
        written.push(path);
    }
    Ok(written)
}

/// `write_both(stem, exts, size, ..)` with the drawing `$draw` (`$root` names the area).
/// The SVG and bitmap areas are different types and a closure cannot be generic over
/// them, so the drawing is written once here and compiled for each.
macro_rules! figure {
    ($stem:expr, $exts:expr, $size:expr, |$root:ident| $draw:block) => {
        write_both($stem, $exts, $size, &|$root| $draw, &|$root| $draw)
    };
}

/// The legend box of a chart's labelled series, in its upper right corner.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    p: &Path,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(perr(p))
}

/// A line series' key in the legend: a short thick stroke of its colour.
fn line_key(c: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| {
        PathElement::new(
            vec![(x, y), (x + 18, y)],
            ShapeStyle::from(&c).stroke_width(3),
        )
    }
}

/// A map's plane coordinates.
type Plane<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The smallest and largest of `values`.
fn value_range(values: &[Vec<f64>]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.iter().flatten() {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    (lo, hi)
}

/// A false-colour map's grid, one filled cell per value: `values[j][i]` is cell (i, j)
/// of the grid spanning `x` × `y`, its colour scaled over [lo, hi].
fn draw_cells<DB: DrawingBackend>(
    chart: &mut Plane<'_, DB>,
    values: &[Vec<f64>],
    x: (f64, f64),
    y: (f64, f64),
    (lo, hi): (f64, f64),
    p: &Path,
) -> Result<()> {
    let n2 = values.len();
    let n1 = values[0].len();
    let (dx, dy) = ((x.1 - x.0) / n1 as f64, (y.1 - y.0) / n2 as f64);
    chart
        .draw_series((0..n2).flat_map(|j| {
            (0..n1).map(move |i| {
                let c = colour((values[j][i] - lo) / (hi - lo));
                let (xa, ya) = (x.0 + dx * i as f64, y.0 + dy * j as f64);
                Rectangle::new([(xa, ya), (xa + dx, ya + dy)], c.filled())
            })
        }))
        .map_err(perr(p))?;
    Ok(())
}

/// A colour bar over [lo, hi] on `area`, captioned `label` in `font` px; returned so
/// that marks can be added on it.
fn draw_colour_bar<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    label: &str,
    font: u32,
    (lo, hi): (f64, f64),
    p: &Path,
) -> Result<Plane<'a, DB>> {
    let mut bar = ChartBuilder::on(area)
        .margin_top(50)
        .margin_bottom(56)
        .margin_right(12)
        .y_label_area_size(90)
        .caption(label, ("sans-serif", font))
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(perr(p))?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(8)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(perr(p))?;
    let steps = 200;
    bar.draw_series((0..steps).map(|k| {
        let (a, b) = (
            lo + (hi - lo) * k as f64 / steps as f64,
            lo + (hi - lo) * (k + 1) as f64 / steps as f64,
        );
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            colour((k as f64 + 0.5) / steps as f64).filled(),
        )
    }))
    .map_err(perr(p))?;
    Ok(bar)
}

/// The error of a chart with no point it can show.
fn nothing_to_plot(stem: &Path) -> Error {
    Error::failure(format!("{}: nothing to plot", stem.display()))
}

/// A line chart of several series against a common x axis.
pub fn line_chart(
    stem: &Path,
    exts: &[&str],
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
) -> Result<Vec<PathBuf>> {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in series {
        for (i, &(x, y)) in s.points.iter().enumerate() {
            let e = s.err.as_ref().map_or(0.0, |e| e[i]);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y - e);
            y1 = y1.max(y + e);
        }
    }
    if !(x0.is_finite() && y0.is_finite()) {
        return Err(nothing_to_plot(stem));
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = 0.06 * (y1 - y0).max(1e-12 * y1.abs().max(1e-300));
    // Room at the top for the legend (about one line per series).
    let legend = pad * (1.0 + 0.9 * series.len() as f64);
    let (y0, y1) = (y0 - pad, y1 + legend);
    figure!(stem, exts, (900, 600), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(perr(stem))?;
        chart
            .configure_mesh()
            .x_desc(xlabel)
            .y_desc(ylabel)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(perr(stem))?;
        for (k, s) in series.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let style = ShapeStyle::from(&c).stroke_width(2);
            let anno = if s.markers_only {
                chart
                    .draw_series(
                        s.points
                            .iter()
                            .map(|&(x, y)| Circle::new((x, y), 4, style.filled())),
                    )
                    .map_err(perr(stem))?
            } else {
                chart
                    .draw_series(LineSeries::new(s.points.iter().copied(), style))
                    .map_err(perr(stem))?
            };
            anno.label(s.label.clone()).legend(line_key(c));
            if let Some(err) = &s.err {
                chart
                    .draw_series(
                        s.points.iter().zip(err).map(|(&(x, y), &e)| {
                            ErrorBar::new_vertical(x, y - e, y, y + e, style, 6)
                        }),
                    )
                    .map_err(perr(stem))?;
            }
        }
        draw_legend(&mut chart, stem)
    })
}

/// A viridis-like colour for t ∈ [0, 1].
pub fn colour(t: f64) -> RGBColor {
    const ANCHORS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    } * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let (a, b) = (ANCHORS[i], ANCHORS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A false-colour map: `values[j][i]` is the cell (i, j) of an n1 × n2 grid spanning
/// x ∈ [x0, x1], y ∈ [y0, y1]; with a colour bar labelled `bar_label`.
#[allow(clippy::too_many_arguments)]
pub fn heat_map(
    stem: &Path,
    exts: &[&str],
    title: &str,
    xlabel: &str,
    ylabel: &str,
    bar_label: &str,
    values: &[Vec<f64>],
    x: (f64, f64),
    y: (f64, f64),
) -> Result<Vec<PathBuf>> {
    let n2 = values.len();
    let n1 = values.first().map_or(0, |r| r.len());
    if n1 == 0 || n2 == 0 {
        return Err(Error::failure(format!("{}: empty map", stem.display())));
    }
    let (lo, mut hi) = value_range(values);
    if hi <= lo {
        hi = lo + 1e-12_f64.max(lo.abs() * 1e-9);
    }
    let range = (lo, hi);
    figure!(stem, exts, (820, 640), |root| {
        let (map_area, bar_area) = root.split_horizontally(640);
        let mut chart = ChartBuilder::on(&map_area)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .map_err(perr(stem))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(xlabel)
            .y_desc(ylabel)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(perr(stem))?;
        draw_cells(&mut chart, values, x, y, range, stem)?;
        draw_colour_bar(&bar_area, bar_label, 15, range, stem)?;
        Ok(())
    })
}

/// Two panels side by side, both with a log y axis: `left` against `xlabels.0` and
/// `right` against `xlabels.1` (e.g. residual against iterations and against seconds).
/// Points with y ≤ 0 are left out (a log axis cannot show them).
pub fn log_y_pair(
    stem: &Path,
    exts: &[&str],
    title: &str,
    xlabels: (&str, &str),
    ylabel: &str,
    left: &[Series],
    right: &[Series],
) -> Result<Vec<PathBuf>> {
    let bounds = |series: &[Series]| {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in series.iter().flat_map(|s| &s.points) {
            if y > 0.0 && y.is_finite() && x.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        if y1 <= y0 {
            y1 = y0 * 10.0;
        }
        (x0, x1, y0 / 2.0, y1 * 2.0)
    };
    let (lb, rb) = (bounds(left), bounds(right));
    if !(lb.0.is_finite() && rb.0.is_finite() && lb.2.is_finite() && rb.2.is_finite()) {
        return Err(nothing_to_plot(stem));
    }
    figure!(stem, exts, (1400, 560), |root| {
        let root = root.titled(title, ("sans-serif", 22)).map_err(perr(stem))?;
        let panels = root.split_evenly((1, 2));
        for ((area, series), (b, xl)) in panels
            .iter()
            .zip([left, right])
            .zip([(lb, xlabels.0), (rb, xlabels.1)])
        {
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .x_label_area_size(44)
                .y_label_area_size(70)
                .build_cartesian_2d(b.0..b.1, (b.2..b.3).log_scale())
                .map_err(perr(stem))?;
            chart
                .configure_mesh()
                .x_desc(xl)
                .y_desc(ylabel)
                .y_label_formatter(&|y| format!("{y:.0e}"))
                .label_style(("sans-serif", 14))
                .axis_desc_style(("sans-serif", 16))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(perr(stem))?;
            for (k, s) in series.iter().enumerate() {
                let c = PALETTE[k % PALETTE.len()];
                let style = ShapeStyle::from(&c).stroke_width(2);
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|&(x, y)| y > 0.0 && y.is_finite() && x.is_finite())
                    .collect();
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), style))
                    .map_err(perr(stem))?
                    .label(s.label.clone())
                    .legend(line_key(c));
                chart
                    .draw_series(
                        pts.iter()
                            .map(|&(x, y)| Circle::new((x, y), 2, style.filled())),
                    )
                    .map_err(perr(stem))?;
            }
            draw_legend(&mut chart, stem)?;
        }
        Ok(())
    })
}

/// A polar diagram of curves given as (signed angle t in degrees, radius ≥ 0): t = 0
/// points down (the nadir), t > 0 to the right; rings at round radii labelled in `unit`.
pub fn polar_chart(
    stem: &Path,
    exts: &[&str],
    title: &str,
    unit: &str,
    series: &[Series],
) -> Result<Vec<PathBuf>> {
    let rmax = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .fold(0.0f64, f64::max);
    if !(rmax > 0.0 && rmax.is_finite()) {
        return Err(nothing_to_plot(stem));
    }
    // Rings at 1, 2 or 5 × 10^k, four to eight of them.
    let mag = 10f64.powf((rmax / 4.0).log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| rmax / s <= 8.0)
        .unwrap_or(10.0 * mag);
    let rings = (rmax / step).ceil() as usize;
    let r = rings as f64 * step;
    let xy = |t: f64, rad: f64| {
        let a = t.to_radians();
        (rad * a.sin(), -rad * a.cos())
    };
    figure!(stem, exts, (700, 700), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(16)
            .build_cartesian_2d(-1.08 * r..1.08 * r, -1.08 * r..1.08 * r)
            .map_err(perr(stem))?;
        let grid = ShapeStyle::from(&RGBColor(200, 200, 200)).stroke_width(1);
        for k in 1..=rings {
            let rad = k as f64 * step;
            chart
                .draw_series(LineSeries::new((0..=360).map(|d| xy(d as f64, rad)), grid))
                .map_err(perr(stem))?;
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{}", rad),
                    (0.01 * r, -rad + 0.01 * r),
                    ("sans-serif", 12),
                )))
                .map_err(perr(stem))?;
        }
        for d in (0..360).step_by(30) {
            let t = d as f64;
            chart
                .draw_series(LineSeries::new([(0.0, 0.0), xy(t, r)], grid))
                .map_err(perr(stem))?;
            let (x, y) = xy(t, 1.03 * r);
            let label = if d <= 180 { d } else { 360 - d };
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{label}°"),
                    (x - 0.02 * r, y + 0.01 * r),
                    ("sans-serif", 12),
                )))
                .map_err(perr(stem))?;
        }
        for (k, s) in series.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let style = ShapeStyle::from(&c).stroke_width(2);
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().map(|&(t, rad)| xy(t, rad)),
                    style,
                ))
                .map_err(perr(stem))?
                .label(s.label.clone())
                .legend(line_key(c));
        }
        chart
            .draw_series(std::iter::once(Text::new(
                unit.to_string(),
                (-1.05 * r, 1.0 * r),
                ("sans-serif", 14),
            )))
            .map_err(perr(stem))?;
        draw_legend(&mut chart, stem)
    })
}

/// A segment of an isolux line, from one point to another.
pub type Segment = [(f64, f64); 2];

/// An isolux line: its level and its segments.
pub type Isoline = (f64, Vec<Segment>);

/// A work-plane grid's false-colour map with isolux lines: `values[j][i]` is the point
/// (i, j) of an n1 × n2 grid of cells spanning `x` × `y`, drawn as its cell; `lines` are
/// (level, segments) from [`crate::report::grids::isolines`], each labelled with its
/// level and marked on the colour bar.
#[allow(clippy::too_many_arguments)]
pub fn grid_map(
    stem: &Path,
    exts: &[&str],
    title: &str,
    labels: (&str, &str),
    bar_label: &str,
    values: &[Vec<f64>],
    x: (f64, f64),
    y: (f64, f64),
    lines: &[Isoline],
) -> Result<Vec<PathBuf>> {
    let n2 = values.len();
    let n1 = values.first().map_or(0, |r| r.len());
    if n1 == 0 || n2 == 0 {
        return Err(Error::failure(format!("{}: empty map", stem.display())));
    }
    let (lo, mut hi) = value_range(values);
    if !(lo.is_finite() && hi.is_finite()) {
        return Err(Error::failure(format!(
            "{}: the map has values that are not finite",
            stem.display()
        )));
    }
    if hi <= lo {
        hi = lo + 1e-12_f64.max(lo.abs() * 1e-9);
    }
    // The map keeps the grid's aspect ratio within its 640 × 600 area.
    let aspect = (y.1 - y.0) / (x.1 - x.0);
    let (w, h) = if aspect > 1.0 {
        ((600.0 / aspect) as u32 + 100, 680)
    } else {
        (740, (640.0 * aspect) as u32 + 100)
    };
    let size = (w.max(300) + 170, h.max(300));
    let range = (lo, hi);
    figure!(stem, exts, size, |root| {
        let (map_area, bar_area) = root.split_horizontally(size.0 - 170);
        let mut chart = ChartBuilder::on(&map_area)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .map_err(perr(stem))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(labels.0)
            .y_desc(labels.1)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .draw()
            .map_err(perr(stem))?;
        draw_cells(&mut chart, values, x, y, range, stem)?;
        for (level, segs) in lines {
            chart
                .draw_series(segs.iter().map(|s| {
                    PathElement::new(vec![s[0], s[1]], ShapeStyle::from(&BLACK).stroke_width(1))
                }))
                .map_err(perr(stem))?;
            if let Some(s) = segs.get(segs.len() / 2) {
                let at = ((s[0].0 + s[1].0) / 2.0, (s[0].1 + s[1].1) / 2.0);
                chart
                    .draw_series(std::iter::once(Text::new(
                        format!("{level}"),
                        at,
                        ("sans-serif", 12).into_font().color(&BLACK),
                    )))
                    .map_err(perr(stem))?;
            }
        }
        let mut bar = draw_colour_bar(&bar_area, bar_label, 13, range, stem)?;
        bar.draw_series(lines.iter().map(|(level, _)| {
            PathElement::new(
                vec![(0.0, *level), (1.0, *level)],
                ShapeStyle::from(&BLACK).stroke_width(1),
            )
        }))
        .map_err(perr(stem))?;
        Ok(())
    })
}

/// Grouped bars: for each category (x, labelled by `categories`) one bar per series
/// (`values[series][category]`, None where there is no value: no bar), with a legend of
/// `series_labels`. Bars start at 0; negative values are drawn down from it.
pub fn grouped_bars(
    stem: &Path,
    exts: &[&str],
    title: &str,
    ylabel: &str,
    categories: &[String],
    series_labels: &[&str],
    values: &[Vec<Option<f64>>],
) -> Result<Vec<PathBuf>> {
    let n = categories.len();
    let m = series_labels.len().max(1);
    let (mut y0, mut y1) = (0.0f64, 0.0f64);
    for v in values.iter().flatten().flatten() {
        if v.is_finite() {
            y0 = y0.min(*v);
            y1 = y1.max(*v);
        }
    }
    if n == 0 {
        return Err(nothing_to_plot(stem));
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    // Room at the top for the legend (about one line per series).
    let pad = 0.06 * (y1 - y0);
    let (y0, y1) = (
        if y0 < 0.0 { y0 - pad } else { 0.0 },
        y1 + pad * (1.0 + 0.9 * m as f64),
    );
    let width = 0.8 / m as f64;
    let label_of = |x: &f64| -> String {
        let i = x.round();
        if (x - i).abs() < 1e-9 && i >= 0.0 && (i as usize) < n {
            categories[i as usize].clone()
        } else {
            String::new()
        }
    };
    figure!(stem, exts, (900, 600), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), y0..y1)
            .map_err(perr(stem))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n.max(2) * 2 + 1)
            .x_label_formatter(&label_of)
            .y_desc(ylabel)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(perr(stem))?;
        for (k, label) in series_labels.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let bars: Vec<(f64, f64)> = values
                .get(k)
                .map(|row| {
                    row.iter()
                        .enumerate()
                        .filter_map(|(i, v)| v.filter(|v| v.is_finite()).map(|v| (i as f64, v)))
                        .collect()
                })
                .unwrap_or_default();
            let left = -0.4 + width * k as f64;
            chart
                .draw_series(bars.iter().map(|&(i, v)| {
                    let (a, b) = if v >= 0.0 { (0.0, v) } else { (v, 0.0) };
                    Rectangle::new([(i + left, a), (i + left + width * 0.9, b)], c.filled())
                }))
                .map_err(perr(stem))?
                .label(label.to_string())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled()));
        }
        draw_legend(&mut chart, stem)
    })
}
