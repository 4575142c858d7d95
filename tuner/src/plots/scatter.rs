//! The scatter of candidates with its front and marked points, and where its legend goes.

use std::path::Path;

use plotters::prelude::*;

use super::{cartesian, draw_marks, err, legend};

/// Scatter of candidates (feasible / infeasible) with fronts drawn through `fronts` (each its
/// legend label and points: the first black, the next red with its points circled), and
/// highlighted named points.
#[allow(clippy::too_many_arguments)]
pub fn scatter(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    feasible: &[(f64, f64)],
    infeasible: &[(f64, f64)],
    fronts: &[(String, Vec<(f64, f64)>)],
    marks: &[(String, (f64, f64), usize)],
) -> anyhow::Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let pts: Vec<(f64, f64)> = feasible
            .iter()
            .chain(infeasible)
            .chain(fronts.iter().flat_map(|f| &f.1))
            .chain(marks.iter().map(|m| &m.1))
            .copied()
            .collect();
        let fx = |f: fn(f64, f64) -> f64, init: f64, g: fn(&(f64, f64)) -> f64| {
            pts.iter().map(g).fold(init, f)
        };
        let (x0, x1) = (
            fx(f64::min, f64::INFINITY, |p| p.0),
            fx(f64::max, f64::NEG_INFINITY, |p| p.0),
        );
        let (y0, y1) = (
            fx(f64::min, f64::INFINITY, |p| p.1),
            fx(f64::max, f64::NEG_INFINITY, |p| p.1),
        );
        let (x0, x1) = if x1 > x0 {
            (x0 - 0.03 * (x1 - x0), x1 + 0.03 * (x1 - x0))
        } else {
            (x0 - 1.0, x0 + 1.0)
        };
        let (y0, mut y1) = if y1 > y0 {
            (y0 - 0.05 * (y1 - y0), y1 + 0.05 * (y1 - y0))
        } else {
            (y0 - 1.0, y0 + 1.0)
        };
        let entries = 1 + usize::from(!infeasible.is_empty()) + fronts.len() + marks.len();
        let marked = marks.iter().map(|m| m.1);
        let (hidden, mut corner) = quiet_corner(&pts, marked.clone(), (x0, x1), (y0, y1), entries);
        if hidden >= MARK_WEIGHT {
            // every corner would hide a marked point: room above the data for the legend
            let h = legend_height(entries);
            y1 += h / (1.0 - h) * (y1 - y0);
            corner = quiet_corner(&pts, marked, (x0, x1), (y0, y1), entries).1;
        }
        let mut chart = cartesian(&root, title, (x0..x1, y0..y1), (x_label, y_label), path)?;
        let grey = RGBColor(190, 190, 190);
        if !infeasible.is_empty() {
            chart
                .draw_series(infeasible.iter().map(|p| Cross::new(*p, 3, grey)))
                .map_err(|e| err(path, e))?
                .label("infeasible (margins)")
                .legend(move |(x, y)| Cross::new((x + 8, y), 4, grey));
        }
        let blue = RGBColor(31, 119, 180);
        chart
            .draw_series(
                feasible
                    .iter()
                    .map(|p| Circle::new(*p, 2, blue.mix(0.6).filled())),
            )
            .map_err(|e| err(path, e))?
            .label("feasible")
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, blue.filled()));
        for (i, (label, line)) in fronts.iter().enumerate() {
            let col = if i == 0 {
                RGBColor(0, 0, 0)
            } else {
                RGBColor(214, 39, 40)
            };
            chart
                .draw_series(LineSeries::new(
                    line.clone(),
                    ShapeStyle::from(&col).stroke_width(2),
                ))
                .map_err(|e| err(path, e))?
                .label(label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(
                        vec![(x, y), (x + 20, y)],
                        ShapeStyle::from(&col).stroke_width(2),
                    )
                });
            if i > 0 {
                chart
                    .draw_series(line.iter().map(|p| Circle::new(*p, 4, col.stroke_width(2))))
                    .map_err(|e| err(path, e))?;
            }
        }
        draw_marks(&mut chart, marks, 9, path)?;
        legend(&mut chart, corner, path)?;
        root.present().map_err(|e| err(path, e))?;
    }
    crate::files::write_atomic(path, svg.as_bytes())
}

/// What a marked point under the legend counts as, against one point.
const MARK_WEIGHT: usize = 100;

/// The legend box's height as a fraction of the plotting area (13 px lines on a ≈ 400 px
/// high area).
fn legend_height(entries: usize) -> f64 {
    (0.045 * entries as f64 + 0.04).min(0.95)
}

/// The corner of a chart with ranges `xs`, `ys` where a legend of `entries` lines covers the
/// fewest points (a marked point counts as [`MARK_WEIGHT`]: a legend must never hide one);
/// the upper right on a tie. With what it covers there.
fn quiet_corner(
    points: &[(f64, f64)],
    marked: impl Iterator<Item = (f64, f64)> + Clone,
    xs: (f64, f64),
    ys: (f64, f64),
    entries: usize,
) -> (usize, SeriesLabelPosition) {
    // the legend box as fractions of the plotting area (≈ 800 px wide)
    let (w, h) = (0.34, legend_height(entries));
    let frac = |p: (f64, f64)| ((p.0 - xs.0) / (xs.1 - xs.0), (p.1 - ys.0) / (ys.1 - ys.0));
    let corners = [
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let covered = |right: bool, upper: bool, p: (f64, f64)| {
        let (fx, fy) = frac(p);
        let inx = if right { fx >= 1.0 - w } else { fx <= w };
        let iny = if upper { fy >= 1.0 - h } else { fy <= h };
        inx && iny
    };
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, right, upper) in corners {
        let n = points.iter().filter(|&&p| covered(right, upper, p)).count()
            + MARK_WEIGHT * marked.clone().filter(|&p| covered(right, upper, p)).count();
        if n < best.0 {
            best = (n, pos);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_legend_goes_where_it_hides_no_marked_point() {
        let ranges = ((0.0, 10.0), (0.0, 10.0));
        // a front falling from the upper left to the lower right: the upper right is empty
        let front: Vec<(f64, f64)> = (0..20)
            .map(|i| (i as f64 / 2.0, 9.5 - i as f64 / 2.0))
            .collect();
        let corner = quiet_corner(&front, std::iter::empty(), ranges.0, ranges.1, 5).1;
        assert!(matches!(corner, SeriesLabelPosition::UpperRight));
        // a baseline marked in the upper right (the paper's P 585 on a front plot): not there
        let marked = [(9.8, 9.7)];
        let corner = quiet_corner(&front, marked.iter().copied(), ranges.0, ranges.1, 5).1;
        assert!(
            !matches!(corner, SeriesLabelPosition::UpperRight),
            "the legend would hide the marked point"
        );
        // points everywhere but the lower left
        let cloud: Vec<(f64, f64)> = (0..100)
            .map(|i| ((i % 10) as f64 + 0.5, (i / 10) as f64 + 0.5))
            .filter(|p| !(p.0 < 3.0 && p.1 < 3.0))
            .collect();
        let corner = quiet_corner(&cloud, std::iter::empty(), ranges.0, ranges.1, 4).1;
        assert!(matches!(corner, SeriesLabelPosition::LowerLeft));
        // a mark in every corner: each corner hides one, and the count says so
        let corners = [(0.5, 0.5), (9.5, 0.5), (0.5, 9.5), (9.5, 9.5)];
        let (hidden, _) = quiet_corner(&[], corners.iter().copied(), ranges.0, ranges.1, 4);
        assert_eq!(hidden, MARK_WEIGHT);
    }
}
