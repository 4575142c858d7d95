//! SVG plots of a run (plotters, SVG backend: text stays text, no font files needed).

use std::path::Path;

use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

mod scatter;

pub use scatter::scatter;

/// A plot failure as an anyhow error naming the file.
fn err(path: &Path, e: impl std::fmt::Debug) -> anyhow::Error {
    anyhow::anyhow!("cannot draw {}: {e:?}", path.display())
}

/// Draws the legend box of a chart in the common style.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    path: &Path,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(path, e))
}

/// Draws the axes, grid and axis labels of a chart in the common style.
fn mesh<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    x_label: &str,
    y_label: &str,
    path: &Path,
) -> anyhow::Result<()>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(path, e))
}

/// Draws labelled reference points as filled triangles of `size` pixels.
fn draw_marks<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    marks: &[(String, (f64, f64), usize)],
    size: i32,
    path: &Path,
) -> anyhow::Result<()> {
    for (label, p, c) in marks {
        let col = COLORS[*c % COLORS.len()];
        chart
            .draw_series(std::iter::once(TriangleMarker::new(*p, size, col.filled())))
            .map_err(|e| err(path, e))?
            .label(label.clone())
            .legend(move |(x, y)| TriangleMarker::new((x + 8, y), 6, col.filled()));
    }
    Ok(())
}

/// A linear x-y chart on `root` with the common caption, margins and mesh.
fn cartesian<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    title: &str,
    (x, y): (std::ops::Range<f64>, std::ops::Range<f64>),
    (x_label, y_label): (&str, &str),
    path: &Path,
) -> anyhow::Result<ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .map_err(|e| err(path, e))?;
    mesh(&mut chart, x_label, y_label, path)?;
    Ok(chart)
}

/// Colours of the series, in order (tuned, NL-P, P 585, encoder, ...).
pub const COLORS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(80, 80, 80),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

/// One line of a line plot.
pub struct Line {
    /// Legend label.
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Colour index into [`COLORS`].
    pub color: usize,
    /// Draw as a staircase (an encoder reading) instead of a line.
    pub steps: bool,
    /// Dashed.
    pub dashed: bool,
}

/// Horizontal guide lines (y, label).
pub type Guides = Vec<(f64, String)>;

fn range(lines: &[Line], f: impl Fn(&(f64, f64)) -> f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for l in lines {
        for p in &l.points {
            let v = f(p);
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-300 {
        return (lo - 0.5, hi + 0.5);
    }
    (lo, hi)
}

/// Draws `lines` with `guides` on a built chart: mesh, guides, series, legend.
#[allow(clippy::too_many_arguments)]
fn draw_lines<'a, DB, X>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, RangedCoordf64>>,
    lines: &[Line],
    guides: &Guides,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
    x_label: &str,
    y_label: &str,
    path: &Path,
) -> anyhow::Result<()>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    mesh(chart, x_label, y_label, path)?;
    for (y, label) in guides {
        let s = ShapeStyle::from(&RGBColor(150, 150, 150)).stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new(vec![(x0, *y), (x1, *y)], 6, 4, s))
            .map_err(|e| err(path, e))?;
        chart
            .draw_series(std::iter::once(Text::new(
                label.clone(),
                (x0, *y),
                ("sans-serif", 12)
                    .into_font()
                    .color(&RGBColor(110, 110, 110)),
            )))
            .map_err(|e| err(path, e))?;
    }
    for l in lines {
        // dashed series (encoder readings) are drawn lighter so the legend tells them apart
        let c = if l.dashed {
            COLORS[l.color % COLORS.len()].mix(0.45).to_rgba()
        } else {
            COLORS[l.color % COLORS.len()].to_rgba()
        };
        let pts: Vec<(f64, f64)> = if l.steps {
            let mut v = Vec::with_capacity(2 * l.points.len());
            for w in l.points.windows(2) {
                v.push(w[0]);
                v.push((w[1].0, w[0].1));
            }
            if let Some(p) = l.points.last() {
                v.push(*p);
            }
            v
        } else {
            l.points.clone()
        };
        let pts: Vec<(f64, f64)> = pts
            .into_iter()
            .filter(|p| p.1 >= y0 - (y1 - y0) && p.1 <= y1 + (y1 - y0))
            .collect();
        let style = ShapeStyle::from(&c).stroke_width(2);
        let anno = if l.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, style))
                .map_err(|e| err(path, e))?
        } else {
            chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(|e| err(path, e))?
        };
        anno.label(l.label.clone()).legend(move |(x, y)| {
            PathElement::new(
                vec![(x, y), (x + 20, y)],
                ShapeStyle::from(&c).stroke_width(2),
            )
        });
    }
    legend(chart, SeriesLabelPosition::LowerRight, path)
}

/// The y range of `lines` with 5 % padding, or `fixed`.
fn y_range_of(lines: &[Line], fixed: Option<(f64, f64)>) -> (f64, f64) {
    fixed.unwrap_or_else(|| {
        let (a, b) = range(lines, |p| p.1);
        let pad = 0.05 * (b - a);
        (a - pad, b + pad)
    })
}

/// A line plot with labelled axes and a legend.
#[allow(clippy::too_many_arguments)]
pub fn lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
    y_range: Option<(f64, f64)>,
    guides: &Guides,
    log_x: bool,
) -> anyhow::Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 460)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let (x0, x1) = range(lines, |p| p.0);
        let (y0, y1) = y_range_of(lines, y_range);
        let mut b = ChartBuilder::on(&root);
        b.caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(70);
        let bounds = (x0, x1, y0, y1);
        if log_x {
            let mut chart = b
                .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                .map_err(|e| err(path, e))?;
            draw_lines(&mut chart, lines, guides, bounds, x_label, y_label, path)?;
        } else {
            let mut chart = b
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| err(path, e))?;
            draw_lines(&mut chart, lines, guides, bounds, x_label, y_label, path)?;
        }
        root.present().map_err(|e| err(path, e))?;
    }
    crate::files::write_atomic(path, svg.as_bytes())
}

/// One panel of [`panels`]: a title, a y axis, lines, an optional fixed y range and guides.
pub struct Panel {
    /// Panel title.
    pub title: String,
    /// y axis label, with its unit.
    pub y_label: String,
    /// The lines.
    pub lines: Vec<Line>,
    /// A fixed y range (a zoom), or `None` for the lines' own.
    pub y_range: Option<(f64, f64)>,
    /// Horizontal guides.
    pub guides: Guides,
}

/// Panels stacked over one shared x axis (time), one SVG.
pub fn panels(path: &Path, title: &str, x_label: &str, panels: &[Panel]) -> anyhow::Result<()> {
    let mut svg = String::new();
    {
        let h = 40 + 300 * panels.len() as u32;
        let root = SVGBackend::with_string(&mut svg, (900, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let root = root
            .titled(title, ("sans-serif", 22))
            .map_err(|e| err(path, e))?;
        let all: Vec<&Line> = panels.iter().flat_map(|p| &p.lines).collect();
        let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
        for l in &all {
            for p in &l.points {
                x0 = x0.min(p.0);
                x1 = x1.max(p.0);
            }
        }
        if !(x0.is_finite() && x1 > x0) {
            (x0, x1) = (0.0, 1.0);
        }
        for (area, p) in root.split_evenly((panels.len(), 1)).iter().zip(panels) {
            let (y0, y1) = y_range_of(&p.lines, p.y_range);
            let mut chart = ChartBuilder::on(area)
                .caption(&p.title, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(38)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| err(path, e))?;
            draw_lines(
                &mut chart,
                &p.lines,
                &p.guides,
                (x0, x1, y0, y1),
                x_label,
                &p.y_label,
                path,
            )?;
        }
        root.present().map_err(|e| err(path, e))?;
    }
    crate::files::write_atomic(path, svg.as_bytes())
}

/// Overlaid histograms of several samples on common bins.
pub fn histograms(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[(String, Vec<f64>)],
    bins: usize,
) -> anyhow::Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let all: Vec<f64> = series
            .iter()
            .flat_map(|s| s.1.iter().copied())
            .filter(|v| v.is_finite())
            .collect();
        let lo = all.iter().copied().fold(f64::INFINITY, f64::min).min(0.0);
        let hi = all
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            .max(lo + 1e-3);
        let w = (hi - lo) / bins as f64;
        let counts: Vec<Vec<usize>> = series
            .iter()
            .map(|s| {
                let mut c = vec![0; bins];
                for v in &s.1 {
                    let i = (((v - lo) / w).floor() as usize).min(bins - 1);
                    c[i] += 1;
                }
                c
            })
            .collect();
        let ymax = counts.iter().flatten().copied().max().unwrap_or(1) as f64 * 1.15;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi + w * 0.01, 0f64..ymax)
            .map_err(|e| err(path, e))?;
        mesh(&mut chart, x_label, "scenarios", path)?;
        let k = series.len().max(1) as f64;
        for (j, (label, _)) in series.iter().enumerate() {
            let c = COLORS[j % COLORS.len()];
            let rects = counts[j].iter().enumerate().map(move |(i, &n)| {
                let x0 = lo + i as f64 * w + w * j as f64 / k;
                Rectangle::new(
                    [(x0, 0.0), (x0 + w / k * 0.9, n as f64)],
                    c.mix(0.75).filled(),
                )
            });
            chart
                .draw_series(rects)
                .map_err(|e| err(path, e))?
                .label(label.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], c.filled()));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, path)?;
        root.present().map_err(|e| err(path, e))?;
    }
    crate::files::write_atomic(path, svg.as_bytes())
}

/// A labelled series of points: (legend label, points, colour index).
pub type PointSeries = (String, Vec<(f64, f64)>, usize);

/// A scatter of labelled point series (circles) with marked reference points (triangles,
/// labelled in the legend) and a shaded horizontal band `(y_low, y_high, label)`.
#[allow(clippy::too_many_arguments)]
pub fn points(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[PointSeries],
    marks: &[(String, (f64, f64), usize)],
    band: Option<(f64, f64, String)>,
    origin: bool,
) -> anyhow::Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let mut all: Vec<(f64, f64)> = series
            .iter()
            .flat_map(|s| s.1.iter().copied())
            .chain(marks.iter().map(|m| m.1))
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        if let Some((lo, hi, _)) = &band {
            all.push((all.first().map_or(0.0, |p| p.0), *lo));
            all.push((all.first().map_or(0.0, |p| p.0), *hi));
        }
        if origin {
            all.push((0.0, 0.0));
        }
        let span = |f: fn(&(f64, f64)) -> f64| {
            let lo = all.iter().map(f).fold(f64::INFINITY, f64::min);
            let hi = all.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
            if hi > lo {
                (lo - 0.04 * (hi - lo), hi + 0.04 * (hi - lo))
            } else if lo.is_finite() {
                (lo - 1.0, lo + 1.0)
            } else {
                (0.0, 1.0)
            }
        };
        let (x0, x1) = span(|p| p.0);
        let (y0, y1) = span(|p| p.1);
        let mut chart = cartesian(&root, title, (x0..x1, y0..y1), (x_label, y_label), path)?;
        if let Some((lo, hi, label)) = band {
            let shade = RGBColor(255, 210, 120).mix(0.35);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, lo), (x1, hi)],
                    shade.filled(),
                )))
                .map_err(|e| err(path, e))?
                .label(label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], shade.filled())
                });
        }
        for (label, pts, c) in series {
            let col = COLORS[*c % COLORS.len()];
            chart
                .draw_series(
                    pts.iter()
                        .map(|p| Circle::new(*p, 4, col.mix(0.7).filled())),
                )
                .map_err(|e| err(path, e))?
                .label(label.clone())
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, col.filled()));
        }
        draw_marks(&mut chart, marks, 10, path)?;
        legend(&mut chart, SeriesLabelPosition::UpperRight, path)?;
        root.present().map_err(|e| err(path, e))?;
    }
    crate::files::write_atomic(path, svg.as_bytes())
}

/// Grouped vertical bars: one group per category (named on the x axis), one bar per series
/// (with its legend label), values on a linear y axis from `y0` to `y1`.
pub fn bars(
    path: &Path,
    title: &str,
    y_label: &str,
    categories: &[String],
    series: &[(String, Vec<f64>)],
    (y0, y1): (f64, f64),
) -> anyhow::Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 460)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let n = categories.len().max(1) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(60)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..n - 0.5, y0..y1)
            .map_err(|e| err(path, e))?;
        let names = categories.to_vec();
        chart
            .configure_mesh()
            .y_desc(y_label)
            .x_labels(categories.len().max(1))
            .x_label_formatter(&move |x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    names.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| err(path, e))?;
        let k = series.len().max(1) as f64;
        let w = 0.8 / k;
        for (j, (label, values)) in series.iter().enumerate() {
            let col = COLORS[j % COLORS.len()];
            let x_of = |i: usize| i as f64 - 0.4 + w * j as f64;
            chart
                .draw_series(values.iter().enumerate().map(|(i, v)| {
                    Rectangle::new(
                        [(x_of(i), 0.0), (x_of(i) + 0.9 * w, v.clamp(y0, y1))],
                        col.filled(),
                    )
                }))
                .map_err(|e| err(path, e))?
                .label(label.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], col.filled()));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, path)?;
        root.present().map_err(|e| err(path, e))?;
    }
    crate::files::write_atomic(path, svg.as_bytes())
}
