//! PNG charts for the reports (plotters): lines, scatter points and grouped bars, nothing more.

use plotters::prelude::*;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
#[error("{path}: cannot draw the plot: {msg}")]
pub struct PlotError {
    pub path: PathBuf,
    pub msg: String,
}

/// (x, y) points of one series.
pub type Points = Vec<(f64, f64)>;

pub struct Series<'a> {
    pub name: String,
    pub points: &'a [(f64, f64)],
    /// draw as dots instead of a line
    pub dots: bool,
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
];

fn bounds(series: &[Series]) -> (f64, f64, f64, f64) {
    let mut b = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(x, y) in s.points {
            if x.is_finite() && y.is_finite() {
                b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
            }
        }
    }
    if !(b.1 > b.0) {
        b.1 = b.0 + 1.0;
    }
    if !(b.3 > b.2) {
        b.3 = b.2 + 1.0;
    }
    let pad = 0.05 * (b.3 - b.2);
    (b.0, b.1, b.2 - pad, b.3 + pad)
}

/// One chart per panel, stacked vertically, written atomically.
pub fn panels(path: &Path, width: u32, panels: &[(&str, &str, &str, Vec<Series>)]) -> Result<(), PlotError> {
    atomic(path, |tmp| draw(tmp, width, panels))
}

/// Draws into a temporary file beside `path` and renames it there.
fn atomic(path: &Path, draw: impl FnOnce(&Path) -> Result<(), String>) -> Result<(), PlotError> {
    let fail = |msg: String| PlotError { path: path.to_path_buf(), msg };
    let tmp = path.with_extension("tmp.png");
    draw(&tmp).map_err(fail)?;
    std::fs::rename(&tmp, path).map_err(|e| fail(e.to_string()))
}

fn draw(tmp: &Path, width: u32, panels: &[(&str, &str, &str, Vec<Series>)]) -> Result<(), String> {
    let height = 320 * panels.len() as u32;
    {
        let root = BitMapBackend::new(tmp, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let areas = root.split_evenly((panels.len(), 1));
        for (area, (title, xl, yl, series)) in areas.iter().zip(panels) {
            let (x0, x1, y0, y1) = bounds(series);
            let mut chart = ChartBuilder::on(area)
                .caption(*title, ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(64)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| e.to_string())?;
            chart.configure_mesh().x_desc(*xl).y_desc(*yl).light_line_style(WHITE.mix(0.0)).draw().map_err(|e| e.to_string())?;
            for (i, s) in series.iter().enumerate() {
                let c = COLORS[i % COLORS.len()];
                if s.dots {
                    chart
                        .draw_series(s.points.iter().map(|&(x, y)| Circle::new((x, y), 1, c.mix(0.5).filled())))
                        .map_err(|e| e.to_string())?
                        .label(s.name.clone())
                        .legend(move |(x, y)| Circle::new((x + 10, y), 3, c.filled()));
                } else {
                    chart
                        .draw_series(LineSeries::new(s.points.iter().cloned(), c.stroke_width(2)))
                        .map_err(|e| e.to_string())?
                        .label(s.name.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
                }
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Horizontal bars, one row per label and one bar per series in it (`(name, values)`, a
/// value per label), written atomically.
pub fn bars(path: &Path, title: &str, x_label: &str, labels: &[String], series: &[(String, Vec<f64>)]) -> Result<(), PlotError> {
    atomic(path, |tmp| draw_bars(tmp, title, x_label, labels, series))
}

fn draw_bars(tmp: &Path, title: &str, x_label: &str, labels: &[String], series: &[(String, Vec<f64>)]) -> Result<(), String> {
    let rows = labels.len().max(1);
    let top = series.iter().flat_map(|s| s.1.iter()).copied().filter(|v| v.is_finite()).fold(0.0, f64::max);
    let top = if top > 0.0 { 1.05 * top } else { 1.0 };
    {
        let root = BitMapBackend::new(tmp, (900, 80 + 34 * rows as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(300)
            .build_cartesian_2d(0.0..top, 0.0..rows as f64)
            .map_err(|e| e.to_string())?;
        let name = |y: &f64| {
            let i = rows - 1 - (y.floor() as usize).min(rows - 1);
            labels.get(i).cloned().unwrap_or_default()
        };
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_labels(2 * rows + 1)
            .y_label_formatter(&|y| if (y.fract() - 0.5).abs() < 1e-9 { name(y) } else { String::new() })
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| e.to_string())?;
        let h = 0.8 / series.len().max(1) as f64;
        for (j, (sname, values)) in series.iter().enumerate() {
            let c = COLORS[j % COLORS.len()];
            chart
                .draw_series(values.iter().enumerate().filter(|(_, v)| v.is_finite()).map(|(i, &v)| {
                    let y0 = (rows - 1 - i) as f64 + 0.1 + j as f64 * h;
                    Rectangle::new([(0.0, y0), (v, y0 + h)], c.filled())
                }))
                .map_err(|e| e.to_string())?
                .label(sname.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], c.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Every k-th point, so a chart of a long record stays legible and small.
pub fn thin(points: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max {
        return points;
    }
    let k = points.len().div_ceil(max);
    points.into_iter().step_by(k).collect()
}
