//! PNG plots of the benchmarks (plotters, text drawn with the shipped DejaVu Sans so that no
//! system font is needed).

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::prelude::*;

use crate::transport::{Mode, TransportResult, Wait, TRANSPORTS};

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in; should it be unreadable the plots lose their text only.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

type Root<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Draws a `size` picture on white with `draw` into memory and writes it to `path` as a PNG
/// (with the workspace's `image`, so plotters needs no encoder of its own).
fn draw_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Root<'_>) -> Result<()>,
) -> Result<PathBuf> {
    register_font();
    let err = draw_error(path);
    let (width, height) = size;
    let mut pixels = vec![0u8; 3 * width as usize * height as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        root.fill(&WHITE).map_err(&err)?;
        draw(&root)?;
        root.present().map_err(&err)?;
    }
    image::save_buffer(path, &pixels, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(path.to_path_buf())
}

fn colour(i: usize) -> RGBColor {
    [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
    ][i % 6]
}

fn draw_error<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> anyhow::Error {
    let shown = path.display().to_string();
    move |e| anyhow!("cannot draw {shown}: {e:?}")
}

/// `transport.png`: one panel per wait (the receiver woken by its event; already awake and
/// polling), p50 lines and p99 dots per transport, thin for hand-off and thick for read.
pub fn transport(dir: &Path, results: &[TransportResult]) -> Result<PathBuf> {
    let path = dir.join("transport.png");
    let err = draw_error(&path);
    draw_png(&path, (1400, 560), |root| {
        let x_max = results.iter().map(|r| r.size_bytes).max().unwrap_or(1) as f64 * 2.0;
        let y_min = results
            .iter()
            .map(|r| r.p50_us)
            .fold(f64::INFINITY, f64::min)
            .max(0.1)
            / 2.0;
        let y_max = results.iter().map(|r| r.p99_us).fold(1.0, f64::max) * 2.0;
        let panels = root.split_evenly((1, 2));
        for (panel, wait) in panels.iter().zip(Wait::ALL) {
            let caption = match wait {
                Wait::Event => "receiver woken by its event (as every stage waits)",
                Wait::Poll => "receiver already awake, polling (the transport alone)",
            };
            let mut chart = ChartBuilder::on(panel)
                .caption(caption, ("sans-serif", 18))
                .margin(15)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d((32.0..x_max).log_scale(), (y_min..y_max).log_scale())
                .map_err(&err)?;
            chart
                .configure_mesh()
                .x_desc("payload (bytes)")
                .y_desc("one-way latency (µs): p50 line, p99 dots")
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(&err)?;
            for (t, transport) in TRANSPORTS.iter().enumerate() {
                for mode in Mode::ALL {
                    let rows: Vec<&TransportResult> = results
                        .iter()
                        .filter(|r| r.transport == *transport && r.mode == mode && r.wait == wait)
                        .collect();
                    if rows.is_empty() {
                        continue;
                    }
                    let c = colour(t);
                    let width = if mode == Mode::Handoff { 1 } else { 3 };
                    chart
                        .draw_series(LineSeries::new(
                            rows.iter().map(|r| (r.size_bytes as f64, r.p50_us)),
                            c.stroke_width(width),
                        ))
                        .map_err(&err)?
                        .label(format!("{transport} {}", mode.name()))
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(width))
                        });
                    chart
                        .draw_series(
                            rows.iter().map(|r| {
                                Circle::new((r.size_bytes as f64, r.p99_us), 4, c.filled())
                            }),
                        )
                        .map_err(&err)?;
                }
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .label_font(("sans-serif", 14))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(&err)?;
        }
        Ok(())
    })
}

/// A histogram-like CDF plot of several latency series (ms), one line each.
pub fn cdf(
    dir: &Path,
    file: &str,
    title: &str,
    x_desc: &str,
    series: &[(String, Vec<f64>)],
) -> Result<PathBuf> {
    let path = dir.join(file);
    let err = draw_error(&path);
    draw_png(&path, (900, 560), |root| {
        let x_max = series
            .iter()
            .flat_map(|(_, v)| v.iter().copied())
            .fold(1e-3, f64::max)
            * 1.05;
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x_max, 0.0..1.0)
            .map_err(&err)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("fraction ≤ x")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(&err)?;
        for (i, (name, values)) in series.iter().enumerate() {
            let mut sorted = values.clone();
            sorted.sort_by(|a, b| a.total_cmp(b));
            let n = sorted.len().max(1) as f64;
            let c = colour(i);
            chart
                .draw_series(LineSeries::new(
                    sorted
                        .iter()
                        .enumerate()
                        .map(|(k, &x)| (x, (k + 1) as f64 / n)),
                    c.stroke_width(2),
                ))
                .map_err(&err)?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font(("sans-serif", 16))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(&err)?;
        Ok(())
    })
}
