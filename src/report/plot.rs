//! The picture next to the paper's Fig. 2: mean depth error per attention level for each
//! object (left), and the 2-D density of attention against depth error (right). PNG or
//! SVG, drawn with plotters and a bundled DejaVu Sans (no system fonts needed).

use super::annotate::{register_font as register, FONT_NAME};
use crate::correlate::{Density, Report};
use crate::error::{Error, Result};
use crate::image::{ImageSize, RgbImage};
use plotters::prelude::*;
use std::path::Path;

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(20, 20, 20),
];

type DrawResult<T, DB> =
    std::result::Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Where the attention maps came from, for the figure's title: `files` with the method
/// (and model) that made them, or `target` (the renderer's ground-truth attention).
pub fn attention_source(rep: &Report) -> String {
    let s = &rep.settings;
    match s.get("attention").and_then(|v| v.as_str()) {
        Some("target") => {
            "attention: the pair-derived target (from the clean and aerosol RGB)".into()
        }
        Some(src) => {
            let by = s.get("attention_by");
            let method = by.and_then(|b| b.get("method")).and_then(|v| v.as_str());
            let model = by.and_then(|b| b.get("model")).and_then(|v| v.as_str());
            match (method, model) {
                (Some(m), Some(md)) => format!("attention: {src}, made by {m} ({md})"),
                (Some(m), None) => format!("attention: {src}, made by {m}"),
                _ => format!("attention: {src}"),
            }
        }
        None => "attention".into(),
    }
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    rep: &Report,
) -> DrawResult<(), DB>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let root = root.titled(&attention_source(rep), (FONT_NAME, 16))?;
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
        .build_cartesian_2d(0.0f64..1.0, 0.0f64..ymax)?;
    chart
        .configure_mesh()
        .x_desc("attention")
        .y_desc("mean |D_aerosol - D_clean| (mm)")
        .label_style((FONT_NAME, 13))
        .draw()?;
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
            .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))?;
    }
    chart
        .configure_series_labels()
        .label_font((FONT_NAME, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    // right: density, with its colour bar
    if let Some(d) = &rep.density {
        let (plot, bar) = right.split_horizontally(right.dim_in_pixel().0 as i32 - 80);
        let max = density(&plot, d)?;
        density_bar(&bar, max)?;
    }
    root.present()
}

/// The density's colour bar: pixel counts per cell, logarithmic, 1 to `max`.
fn density_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    max: f64,
) -> DrawResult<(), DB> {
    let h = area.dim_in_pixel().1;
    let (top, bottom) = (52i32, h as i32 - 40);
    let x0 = 6i32;
    let bar_w = 14i32;
    area.draw(&Text::new("pixels", (x0, top - 22), (FONT_NAME, 13)))?;
    let span = (bottom - top).max(1);
    for v in top..bottom {
        let t = f64::from(bottom - 1 - v) / f64::from(span - 1).max(1.0);
        let [r, g, b] = super::sheet::ramp(t);
        area.draw(&Rectangle::new(
            [(x0, v), (x0 + bar_w, v + 1)],
            RGBColor(r, g, b).filled(),
        ))?;
    }
    // ticks at counts 1, √max and max (the ramp is ln(count) / ln(max))
    let ticks = [(0.0, 1.0), (0.5, max.sqrt()), (1.0, max)];
    for (t, count) in ticks {
        let v = bottom - 1 - (t * f64::from(span - 1)).round() as i32;
        area.draw(&PathElement::new(
            vec![(x0 + bar_w, v), (x0 + bar_w + 4, v)],
            BLACK,
        ))?;
        area.draw(&Text::new(
            format!("{}", count.round() as u64),
            (x0 + bar_w + 6, v - 6),
            (FONT_NAME, 12),
        ))?;
    }
    Ok(())
}

/// The density plot; returns the largest count (the top of the colour bar).
fn density<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    d: &Density,
) -> DrawResult<f64, DB> {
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
    Ok(max)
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
            .map_err(|m| Error::draw(path, m))?;
            crate::io::write_bytes_atomic(path, s.as_bytes())
        }
        Some("png") => {
            let mut buf = vec![0u8; (w * h * 3) as usize];
            draw(
                BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
                rep,
            )
            .map_err(|m| Error::draw(path, m))?;
            let img = RgbImage::from_vec(ImageSize::new(w as usize, h as usize), buf)
                .map_err(|e| Error::malformed(path, "plot", e))?;
            crate::io::png::write_rgb(path, &img)
        }
        _ => Err(Error::invalid(
            path,
            "--plot",
            "expected a file ending in .png or .svg",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(settings: serde_json::Value) -> Report {
        Report {
            schema_version: 1,
            settings,
            rows: Vec::new(),
            density: None,
        }
    }

    #[test]
    fn the_title_names_whose_attention_maps() {
        let files = report(serde_json::json!({
            "attention": "files",
            "attention_by": {"method": "net", "model": "sample_data/models/dehaze"}
        }));
        assert_eq!(
            attention_source(&files),
            "attention: files, made by net (sample_data/models/dehaze)"
        );
        let dcp =
            report(serde_json::json!({"attention": "files", "attention_by": {"method": "dcp"}}));
        assert_eq!(attention_source(&dcp), "attention: files, made by dcp");
        let target = report(serde_json::json!({"attention": "target", "attention_by": null}));
        assert!(attention_source(&target).contains("pair-derived target"));
    }

    #[test]
    fn png_and_svg_are_drawn_and_other_extensions_refused() {
        let dir = tempfile::tempdir().unwrap();
        let rep = report(serde_json::json!({"attention": "target"}));
        for name in ["c.png", "c.svg"] {
            let p = dir.path().join(name);
            correlation_plot(&rep, &p).unwrap();
            assert!(std::fs::metadata(&p).unwrap().len() > 1000, "{name}");
        }
        let svg = std::fs::read_to_string(dir.path().join("c.svg")).unwrap();
        assert!(
            svg.contains("pair-derived target"),
            "the title is in the SVG"
        );
        assert!(correlation_plot(&rep, &dir.path().join("c.jpg")).is_err());
    }
}
