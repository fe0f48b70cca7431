//! The picture next to the paper's Fig. 2: mean depth error per attention level for each
//! object (left), and the 2-D density of attention against depth error (right). PNG or
//! SVG, drawn with plotters and a bundled DejaVu Sans (no system fonts needed).

use crate::correlate::{Density, Report};
use crate::error::{Error, Result};
use crate::image::{ImageSize, RgbImage};
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;

static FONT: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");
const FONT_NAME: &str = "sans-serif";

fn register() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(FONT_NAME, FontStyle::Normal, FONT);
    });
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(20, 20, 20),
];

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    rep: &Report,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (left, right) = root.split_horizontally(560);
    // left: binned curves, scene scope
    let rows: Vec<_> = rep.rows.iter().filter(|r| r.scope == "scene").collect();
    let ymax = rows
        .iter()
        .flat_map(|r| {
            r.bins
                .iter()
                .filter(|b| b.pixels > 0)
                .map(|b| b.mean_error_mm)
        })
        .fold(1.0f64, f64::max)
        * 1.08;
    let mut chart = ChartBuilder::on(&left)
        .caption("mean depth error per attention level", (FONT_NAME, 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0f64..1.0, 0.0f64..ymax)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("attention")
        .y_desc("mean |D_aerosol - D_clean| (mm)")
        .label_style((FONT_NAME, 13))
        .draw()
        .map_err(e)?;
    for (k, r) in rows.iter().enumerate() {
        let c = PALETTE[if r.object == "all" { 5 } else { k % 5 }];
        let pts: Vec<(f64, f64)> = r
            .bins
            .iter()
            .filter(|b| b.pixels > 0)
            .map(|b| (b.mean_attention, b.mean_error_mm))
            .collect();
        let label = format!(
            "{}  ρ {}  binned {}",
            r.object,
            r.spearman.map_or("–".into(), |v| format!("{v:.3}")),
            r.spearman_binned.map_or("–".into(), |v| format!("{v:.3}"))
        );
        chart
            .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
            .map_err(e)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .label_font((FONT_NAME, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(e)?;
    // right: density
    if let Some(d) = &rep.density {
        density(&right, d).map_err(e)?;
    }
    root.present().map_err(e)
}

fn density<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    d: &Density,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let mut chart = ChartBuilder::on(area)
        .caption(
            "pixels: attention vs depth error (log density)",
            (FONT_NAME, 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0f64..1.0, 0.0f64..Density::MAX_LOG_ERROR)?;
    chart
        .configure_mesh()
        .x_desc("attention")
        .y_desc("log10(1 + error / mm)")
        .label_style((FONT_NAME, 13))
        .disable_mesh()
        .draw()?;
    let max = d.counts.iter().copied().max().unwrap_or(1).max(1) as f64;
    let (na, ne) = (d.attention_bins, d.error_bins);
    chart.draw_series(
        (0..ne)
            .flat_map(|ei| (0..na).map(move |ai| (ai, ei)))
            .filter_map(|(ai, ei)| {
                let c = d.counts[ei * na + ai];
                if c == 0 {
                    return None;
                }
                let t = (c as f64).ln() / max.ln().max(1e-9);
                let [r, g, b] = super::sheet::ramp(t);
                let x0 = ai as f64 / na as f64;
                let y0 = ei as f64 / ne as f64 * Density::MAX_LOG_ERROR;
                Some(Rectangle::new(
                    [
                        (x0, y0),
                        (
                            x0 + 1.0 / na as f64,
                            y0 + Density::MAX_LOG_ERROR / ne as f64,
                        ),
                    ],
                    RGBColor(r, g, b).filled(),
                ))
            }),
    )?;
    Ok(())
}

/// Draws the correlation figure to `path` (`.png` or `.svg`), atomically.
pub fn correlation_plot(rep: &Report, path: &Path) -> Result<()> {
    register();
    let (w, h) = (1120u32, 480u32);
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("svg") => {
            let mut s = String::new();
            draw(
                SVGBackend::with_string(&mut s, (w, h)).into_drawing_area(),
                rep,
            )
            .map_err(|m| Error::invalid(path, "plot", m))?;
            crate::io::write_bytes_atomic(path, s.as_bytes())
        }
        Some("png") => {
            let mut buf = vec![0u8; (w * h * 3) as usize];
            draw(
                BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
                rep,
            )
            .map_err(|m| Error::invalid(path, "plot", m))?;
            let img = RgbImage::from_vec(ImageSize::new(w as usize, h as usize), buf)
                .map_err(|e| Error::invalid(path, "plot", e.to_string()))?;
            crate::io::png::write_rgb(path, &img)
        }
        _ => Err(Error::invalid(
            path,
            "--plot",
            "expected a file ending in .png or .svg",
        )),
    }
}
