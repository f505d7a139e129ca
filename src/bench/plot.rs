//! The plots of `trirad bench trade`, drawn with plotters into an RGB buffer and saved as PNG.
//!
//! Text needs a TrueType font: plotters' `ab_glyph` backend takes one from bytes, read here from
//! the first of a few usual system paths (`TRIRAD_PLOT_FONT` first). With none found the plots
//! are drawn without any text (no tick labels, captions or legend), which is still correct.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::scale::ScalePoint;
use super::trade::{pareto_front, TradeResult};
use super::GrowthPoint;

const FONT_PATHS: [&str; 5] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
];

/// Register a font for plot text once; whether one was found.
pub fn font_available() -> bool {
    static FOUND: OnceLock<bool> = OnceLock::new();
    *FOUND.get_or_init(|| {
        let env = std::env::var("TRIRAD_PLOT_FONT").ok();
        for p in env.iter().map(|s| s.as_str()).chain(FONT_PATHS) {
            if p.is_empty() {
                // TRIRAD_PLOT_FONT= (empty) forces plots without text.
                return false;
            }
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("plot: {e:?}")
}

/// Log range covering `v` with a margin.
fn log_range(v: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && *x > 0.0)
        .fold((f64::INFINITY, 0.0f64), |a, x| (a.0.min(x), a.1.max(x)));
    if !lo.is_finite() {
        return 1e-3..1.0;
    }
    let hi = if hi > lo { hi } else { lo * 10.0 };
    lo / 1.5..hi * 1.5
}

/// A short tick label: three significant-looking decimals, trailing zeros dropped.
fn tick(v: &f64) -> String {
    if *v != 0.0 && (v.abs() < 0.01 || v.abs() >= 1e5) {
        return format!("{v:.0e}");
    }
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn save_rgb(path: &Path, buf: &[u8], w: u32, h: u32) -> Result<(), String> {
    image::save_buffer(path, buf, w, h, image::ExtendedColorType::Rgb8)
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// Draw a `w x h` picture with `draw` (told whether a font is there for text) and save it.
fn plot_png(
    path: &Path,
    (w, h): (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>, bool) -> Result<(), String>,
) -> Result<(), String> {
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        draw(&root, font_available())?;
        root.present().map_err(err)?;
    }
    save_rgb(path, &buf, w, h)
}

/// The text of a log-log chart.
struct Axes<'t> {
    caption: &'t str,
    x: &'t str,
    y: &'t str,
    /// Room for the y labels, in pixels.
    y_area: u32,
}

/// A chart drawing on a bitmap with logarithmic axes.
type LogLogChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// A log-log chart over `xr` x `yr` with its grid drawn, labelled by `axes` when `text`.
fn log_log_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    xr: std::ops::Range<f64>,
    yr: std::ops::Range<f64>,
    axes: &Axes,
    text: bool,
) -> Result<LogLogChart<'a, 'b>, String> {
    let mut builder = ChartBuilder::on(root);
    builder.margin(20);
    if text {
        builder
            .caption(axes.caption, ("sans-serif", 22))
            .x_label_area_size(45)
            .y_label_area_size(axes.y_area);
    }
    let mut chart = builder.build_cartesian_2d(xr.log_scale(), yr.log_scale()).map_err(err)?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc(axes.x)
            .y_desc(axes.y)
            .label_style(("sans-serif", 15))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick);
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(err)?;
    Ok(chart)
}

/// `trade.png`: rel_rmse against total seconds on log axes. Per scene (one colour): every
/// sweep render as a small dot, the Pareto front as a line, the presets as a triangle (draft),
/// square (normal) and diamond-like cross (high), and the path tracer's curve dashed-looking
/// with crosses at each sample count.
pub fn trade_plot(path: &Path, result: &TradeResult) -> Result<(), String> {
    plot_png(path, (1000, 700), |root, text| draw_trade(root, result, text))
}

fn draw_trade(
    root: &DrawingArea<BitMapBackend, Shift>,
    result: &TradeResult,
    text: bool,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let clamp = |e: f32| (e as f64).max(1e-4);
    let xs = result.rows.iter().map(|r| r.seconds).chain(result.path_tracer.iter().map(|r| r.seconds));
    let ys = result
        .rows
        .iter()
        .map(|r| clamp(r.rel_rmse))
        .chain(result.path_tracer.iter().map(|r| clamp(r.rel_rmse)));
    let (xr, yr) = (log_range(xs), log_range(ys));
    let axes = Axes {
        caption: "error against time: hierarchical solver (solid) and path tracer (crosses)",
        x: "seconds (total render)",
        y: "relative RMSE",
        y_area: 65,
    };
    let mut chart = log_log_chart(root, xr.clone(), yr.clone(), &axes, text)?;

    let on_front = pareto_front(&result.rows);
    let mut scenes: Vec<&str> = Vec::new();
    for r in &result.rows {
        if !scenes.contains(&r.scene.as_str()) {
            scenes.push(&r.scene);
        }
    }
    for (k, scene) in scenes.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let rows: Vec<_> = result.rows.iter().zip(&on_front).filter(|(r, _)| r.scene == *scene).collect();
        let mut front: Vec<(f64, f64)> =
            rows.iter().filter(|(_, f)| **f).map(|(r, _)| (r.seconds, clamp(r.rel_rmse))).collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        let series = chart.draw_series(LineSeries::new(front, color.stroke_width(2))).map_err(err)?;
        if text {
            series
                .label(*scene)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        chart
            .draw_series(
                rows.iter()
                    .filter(|(r, _)| r.quality == "sweep")
                    .map(|(r, _)| Circle::new((r.seconds, clamp(r.rel_rmse)), 3, color.filled())),
            )
            .map_err(err)?;
        for (r, _) in rows.iter().filter(|(r, _)| r.quality != "sweep") {
            let p = (r.seconds, clamp(r.rel_rmse));
            let style = ShapeStyle::from(&BLACK).stroke_width(2);
            match r.quality.as_str() {
                "draft" => {
                    chart.draw_series(std::iter::once(TriangleMarker::new(p, 9, style))).map_err(err)?
                }
                "normal" => chart
                    .draw_series(std::iter::once(
                        EmptyElement::at(p) + Rectangle::new([(-7, -7), (7, 7)], style),
                    ))
                    .map_err(err)?,
                _ => chart
                    .draw_series(std::iter::once(
                        EmptyElement::at(p)
                            + Circle::new((0, 0), 9, style)
                            + PathElement::new(vec![(-9, 0), (9, 0)], style)
                            + PathElement::new(vec![(0, -9), (0, 9)], style),
                    ))
                    .map_err(err)?,
            };
        }
        let mut pt: Vec<(f64, f64)> = result
            .path_tracer
            .iter()
            .filter(|r| r.scene == *scene)
            .map(|r| (r.seconds, clamp(r.rel_rmse)))
            .collect();
        pt.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart.draw_series(LineSeries::new(pt.clone(), color.mix(0.5).stroke_width(1))).map_err(err)?;
        chart.draw_series(pt.into_iter().map(|p| Cross::new(p, 6, color.stroke_width(2)))).map_err(err)?;
    }
    if text {
        let style = ShapeStyle::from(&BLACK).stroke_width(2);
        chart
            .draw_series(std::iter::once(Circle::new((xr.start, yr.start), 0, style)))
            .map_err(err)?
            .label("draft (triangle)")
            .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 7, style));
        chart
            .draw_series(std::iter::once(Circle::new((xr.start, yr.start), 0, style)))
            .map_err(err)?
            .label("normal (square)")
            .legend(move |(x, y)| Rectangle::new([(x + 4, y - 6), (x + 16, y + 6)], style));
        chart
            .draw_series(std::iter::once(Circle::new((xr.start, yr.start), 0, style)))
            .map_err(err)?
            .label("high (circled cross)")
            .legend(move |(x, y)| Circle::new((x + 10, y), 7, style));
        chart
            .draw_series(std::iter::once(Circle::new((xr.start, yr.start), 0, style)))
            .map_err(err)?
            .label("path tracer (x, 4..256 spp)")
            .legend(move |(x, y)| Cross::new((x + 10, y), 6, style));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// `growth.png`: triples against n on log axes, one curve per glossy exponent (the paper's
/// Figures 7 and 8), with the n and n² slopes as grey guides through the first point.
pub fn growth_plot(path: &Path, curves: &[(f32, Vec<GrowthPoint>)]) -> Result<(), String> {
    plot_png(path, (900, 650), |root, text| draw_growth(root, curves, text))
}

fn draw_growth(
    root: &DrawingArea<BitMapBackend, Shift>,
    curves: &[(f32, Vec<GrowthPoint>)],
    text: bool,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let pts = || curves.iter().flat_map(|(_, c)| c.iter());
    let xr = log_range(pts().map(|p| p.n));
    let yr = log_range(pts().map(|p| p.triples.max(1) as f64));
    let axes = Axes {
        caption: "fig6-parallel: triples against n (grey: slopes 1 and 2)",
        x: "n (finest elements Aeps allows)",
        y: "triples",
        y_area: 70,
    };
    let mut chart = log_log_chart(root, xr.clone(), yr.clone(), &axes, text)?;
    if let Some(p0) = pts().next() {
        let (x0, y0) = (p0.n, p0.triples.max(1) as f64);
        for slope in [1.0, 2.0] {
            let x1 = xr.end.min(x0 * (yr.end / y0).powf(1.0 / slope));
            let guide = vec![(x0, y0), (x1, y0 * (x1 / x0).powf(slope))];
            chart
                .draw_series(LineSeries::new(guide, RGBColor(170, 170, 170).stroke_width(1)))
                .map_err(err)?;
        }
    }
    for (k, (exponent, c)) in curves.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let line: Vec<(f64, f64)> = c.iter().map(|p| (p.n, p.triples.max(1) as f64)).collect();
        let series = chart.draw_series(LineSeries::new(line.clone(), color.stroke_width(2))).map_err(err)?;
        if text {
            series
                .label(format!("exponent {exponent}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        chart.draw_series(line.into_iter().map(|p| Circle::new(p, 4, color.filled()))).map_err(err)?;
    }
    if text {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// `scale.png`: seconds (refine, gather and image) and links (Lambertian links and glossy
/// triples) against triangles on log axes, with the slope-1 guide through the first point.
pub fn scale_plot(path: &Path, points: &[ScalePoint]) -> Result<(), String> {
    plot_png(path, (900, 650), |root, text| draw_scale(root, points, text))
}

fn draw_scale(
    root: &DrawingArea<BitMapBackend, Shift>,
    points: &[ScalePoint],
    text: bool,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let (left, right) = root.split_horizontally(450);
    type Measure = fn(&ScalePoint) -> f64;
    let seconds: Measure = |p| p.seconds();
    let links: Measure = |p| p.all_links() as f64;
    let panels = [
        (&left, "seconds against triangles", "seconds", seconds),
        (&right, "links and triples against triangles", "links + triples", links),
    ];
    for (k, (area, caption, y, f)) in panels.into_iter().enumerate() {
        let xr = log_range(points.iter().map(|p| p.triangles as f64));
        let yr = log_range(points.iter().map(f));
        let axes = Axes { caption, x: "triangles", y, y_area: 70 };
        let mut chart = log_log_chart(area, xr.clone(), yr.clone(), &axes, text)?;
        if let Some(p0) = points.first() {
            let (x0, y0) = (p0.triangles as f64, f(p0));
            let x1 = xr.end.min(x0 * yr.end / y0);
            chart
                .draw_series(LineSeries::new(vec![(x0, y0), (x1, y0 * x1 / x0)], RGBColor(170, 170, 170)))
                .map_err(err)?;
        }
        let color = COLORS[k];
        let line: Vec<(f64, f64)> = points.iter().map(|p| (p.triangles as f64, f(p))).collect();
        chart.draw_series(LineSeries::new(line.clone(), color.stroke_width(2))).map_err(err)?;
        chart.draw_series(line.into_iter().map(|p| Circle::new(p, 4, color.filled()))).map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_without_a_font() {
        let (w, h) = (200u32, 150u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        let result = TradeResult::default();
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            draw_trade(&root, &result, false).unwrap();
            draw_growth(&root, &[], false).unwrap();
            draw_scale(&root, &[], false).unwrap();
            root.present().unwrap();
        }
    }
}
