//! Line plots as SVG (plotters' SVG backend only, so no system fonts or
//! font libraries are needed: text is written as SVG `<text>` elements and
//! laid out by whatever displays the file).

use crate::diag::{Error, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// One curve of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points (x, y); non-finite points are left out.
    pub points: Vec<(f64, f64)>,
}

/// One chart: title, axis labels (with units) and its curves.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Horizontal reference lines (y, label), drawn dashed where they fall
    /// inside the data's range.
    pub refs: Vec<(f64, String)>,
}

/// Curve colours, in order (matplotlib's tab10, readable on white).
const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Width of a plot in pixels, and height of each panel.
pub const WIDTH: u32 = 800;
pub const PANEL_HEIGHT: u32 = 420;

/// Renders panels stacked vertically into one SVG document.
pub fn svg(panels: &[Panel]) -> Result<String> {
    if panels.is_empty() {
        return Err(Error::msg("plot: nothing to draw"));
    }
    let height = PANEL_HEIGHT * panels.len() as u32;
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let areas = root.split_evenly((panels.len(), 1));
        for (panel, area) in panels.iter().zip(&areas) {
            draw_panel(area, panel)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(buf)
}

/// Renders panels into an SVG file.
pub fn write_svg(path: &Path, panels: &[Panel]) -> Result<()> {
    let text =
        svg(panels).map_err(|e| Error::msg(format!("{}: {}", path.display(), e.message())))?;
    crate::outfile::write(path, text)
}

/// A tick label: the value rounded to 10 significant digits (so that
/// 3 * 0.2 shows as 0.6), without trailing zeros.
fn tick(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v.is_finite() {
            "0".into()
        } else {
            format!("{v}")
        };
    }
    let scale = 10f64.powi(9 - v.abs().log10().floor() as i32);
    let r = (v * scale).round() / scale;
    if r.is_finite() {
        format!("{r}")
    } else {
        format!("{v}")
    }
}

fn plot_err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> Error {
    Error::msg(format!("plot: {e}"))
}

/// The data range of the panel, padded so that curves do not touch the frame.
fn ranges(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let finite = panel
        .series
        .iter()
        .flat_map(|s| &s.points)
        .filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in finite {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let widen = |lo: f64, hi: f64| {
        if hi - lo > 1e-12 * (lo.abs() + hi.abs()) && hi > lo {
            (lo, hi)
        } else {
            let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
            (lo - d, hi + d)
        }
    };
    let (x0, x1) = widen(x0, x1);
    let (y0, y1) = widen(y0, y1);
    let pad = 0.06 * (y1 - y0);
    ((x0, x1), (y0 - pad, y1 + pad))
}

/// The corner of the plot that the fewest points fall into, for the legend.
fn legend_corner(panel: &Panel, xr: (f64, f64), yr: (f64, f64)) -> SeriesLabelPosition {
    let corners = [
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, right, upper) in corners {
        let n = panel
            .series
            .iter()
            .flat_map(|s| &s.points)
            .filter(|(x, y)| {
                let u = (x - xr.0) / (xr.1 - xr.0);
                let v = (y - yr.0) / (yr.1 - yr.0);
                let in_x = if right { u > 0.68 } else { u < 0.32 };
                let in_y = if upper { v > 0.62 } else { v < 0.38 };
                in_x && in_y
            })
            .count();
        if n < best.0 {
            best = (n, pos);
        }
    }
    best.1
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (xr, yr) = ranges(panel);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 22).into_font())
        .margin(14)
        .margin_right(28)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .axis_desc_style(("sans-serif", 18).into_font())
        .label_style(("sans-serif", 15).into_font())
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .max_light_lines(1)
        .light_line_style(RGBColor(242, 242, 242))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(plot_err)?;
    let grey = RGBColor(110, 110, 110);
    for (y, label) in &panel.refs {
        if !(*y > yr.0 && *y < yr.1) {
            continue;
        }
        chart
            .draw_series(DashedLineSeries::new(
                vec![(xr.0, *y), (xr.1, *y)],
                6,
                4,
                grey.stroke_width(1),
            ))
            .map_err(plot_err)?;
        let x = xr.0 + 0.01 * (xr.1 - xr.0);
        let style = TextStyle::from(("sans-serif", 14).into_font())
            .color(&grey)
            .pos(Pos::new(HPos::Left, VPos::Bottom));
        chart
            .draw_series(std::iter::once(Text::new(label.clone(), (x, *y), style)))
            .map_err(plot_err)?;
    }
    for (i, s) in panel.series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let points: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(plot_err)?
            .label(s.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
    }
    if panel.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .position(legend_corner(panel, xr, yr))
            .label_font(("sans-serif", 16).into_font())
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .margin(12)
            .draw()
            .map_err(plot_err)?;
    }
    Ok(())
}

/// A heat map of z[row = y][column = x] (an error surface, thesis Fig
/// 5.12), darker for lower values on a log scale, with an optional marker.
#[allow(clippy::too_many_arguments)]
pub fn write_heatmap(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    xs: &[f64],
    ys: &[f64],
    z: &[Vec<f64>],
    mark: Option<(f64, f64)>,
) -> Result<()> {
    if xs.len() < 2 || ys.len() < 2 {
        return Err(Error::msg("heat map: needs at least 2 x 2 cells"));
    }
    let fin: Vec<f64> = z
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let lo = fin
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .max(1e-300)
        .ln();
    let hi = fin
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
        .max(1e-300)
        .ln();
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (WIDTH, WIDTH)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (x0, x1) = (xs[0], xs[xs.len() - 1]);
        let (y0, y1) = (ys[0], ys[ys.len() - 1]);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20).into_font())
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .disable_mesh()
            .draw()
            .map_err(plot_err)?;
        let dx = (x1 - x0) / (xs.len() - 1) as f64;
        let dy = (y1 - y0) / (ys.len() - 1) as f64;
        let cells = z
            .iter()
            .enumerate()
            .flat_map(|(r, row)| row.iter().enumerate().map(move |(c, v)| (r, c, *v)));
        chart
            .draw_series(cells.map(|(r, c, v)| {
                let s = if v.is_finite() && v > 0.0 && hi > lo {
                    ((v.ln() - lo) / (hi - lo)).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                // Dark blue (low) to pale yellow (high).
                let col = RGBColor(
                    (20.0 + 230.0 * s) as u8,
                    (30.0 + 200.0 * s) as u8,
                    (90.0 + 60.0 * s) as u8,
                );
                let (cx, cy) = (xs[c], ys[r]);
                Rectangle::new(
                    [
                        ((cx - dx / 2.0).max(x0), (cy - dy / 2.0).max(y0)),
                        ((cx + dx / 2.0).min(x1), (cy + dy / 2.0).min(y1)),
                    ],
                    col.filled(),
                )
            }))
            .map_err(plot_err)?;
        if let Some((mx, my)) = mark {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (mx, my),
                    8,
                    RED.stroke_width(3),
                )))
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    crate::outfile::write(path, buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel() -> Panel {
        let pts = |k: f64| {
            (0..200)
                .map(|i| i as f64 * 0.01)
                .map(|t| (t, k * t.sin()))
                .collect()
        };
        Panel {
            title: "test & <plot>".into(),
            x_label: "time (s)".into(),
            y_label: "angle (deg)".into(),
            series: vec![
                Series {
                    label: "one".into(),
                    points: pts(1.0),
                },
                Series {
                    label: "two".into(),
                    points: pts(2.0),
                },
            ],
            refs: vec![(0.5, "half".into()), (10.0, "outside".into())],
        }
    }

    #[test]
    fn text_and_curves_in_svg() {
        let s = svg(&[panel()]).unwrap();
        assert!(s.contains("time (s)") && s.contains("angle (deg)"), "{s}");
        assert!(s.contains("<text"));
        assert!(s.contains("test &amp; &lt;plot&gt;"));
        assert!(s.matches("<polyline").count() >= 2);
        assert!(s.contains("\none\n"));
        assert!(s.contains("\nhalf\n") && !s.contains("outside"));
    }

    #[test]
    fn tick_labels() {
        assert_eq!(tick(240.0), "240");
        assert_eq!(tick(0.25), "0.25");
        assert_eq!(tick(0.6000000000000001), "0.6");
        assert_eq!(tick(-0.0), "0");
        assert_eq!(tick(-1.2e-5), "-0.000012");
    }

    #[test]
    fn degenerate_and_non_finite_data() {
        let p = Panel {
            series: vec![Series {
                label: "flat".into(),
                points: vec![(0.0, 1.0), (1.0, 1.0), (f64::NAN, 2.0)],
            }],
            ..Panel::default()
        };
        assert!(svg(&[p.clone(), p]).is_ok());
        let empty = Panel {
            series: vec![Series {
                label: String::new(),
                points: vec![],
            }],
            ..Panel::default()
        };
        assert!(svg(&[empty]).is_ok());
        assert!(svg(&[]).is_err());
    }
}
