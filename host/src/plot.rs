//! Line charts as PNG files (ROC, precision-recall, recall curves), drawn with plotters and the
//! font bundled in `host/assets/`, so no system font is needed anywhere.

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The bundled file is a valid TrueType font; registration cannot fail for it.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One curve of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points in drawing order.
    pub points: Vec<(f64, f64)>,
}

/// Axes and labels of a chart.
#[derive(Clone, Debug)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// X range shown.
    pub x_range: (f64, f64),
    /// Y range shown.
    pub y_range: (f64, f64),
    /// Logarithmic x axis (recall vs number of proposals).
    pub log_x: bool,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Draws `series` on `chart` into an 800x600 PNG at `path`.
pub fn line_chart(path: &Path, chart: &Chart, series: &[Series]) -> Result<()> {
    register_font();
    let (w, h) = (800u32, 600u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    draw(&mut buf, (w, h), chart, series)
        .map_err(|e| anyhow!("{}: cannot draw chart: {e}", path.display()))?;
    let img = image::RgbImage::from_raw(w, h, buf).expect("buffer sized for the chart");
    crate::imageio::write_png(path, &img)
}

fn draw(
    buf: &mut [u8],
    size: (u32, u32),
    chart: &Chart,
    series: &[Series],
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE)?;
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(&chart.title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64);
    let (x0, x1) = chart.x_range;
    let (y0, y1) = chart.y_range;
    macro_rules! finish {
        ($ctx:expr) => {{
            let mut ctx = $ctx;
            ctx.configure_mesh()
                .x_desc(&chart.x_label)
                .y_desc(&chart.y_label)
                .label_style(("sans-serif", 15))
                .axis_desc_style(("sans-serif", 18))
                .draw()?;
            for (i, s) in series.iter().enumerate() {
                let color = PALETTE[i % PALETTE.len()];
                ctx.draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(2),
                ))?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            }
            if series.iter().any(|s| !s.label.is_empty()) {
                ctx.configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 15))
                    .position(SeriesLabelPosition::LowerRight)
                    .draw()?;
            }
        }};
    }
    if chart.log_x {
        finish!(builder.build_cartesian_2d((x0.max(1e-9)..x1).log_scale(), y0..y1)?);
    } else {
        finish!(builder.build_cartesian_2d(x0..x1, y0..y1)?);
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_chart_with_text() {
        let dir = std::env::temp_dir().join(format!("tod-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("roc.png");
        let chart = Chart {
            title: "ROC".into(),
            x_label: "FPR".into(),
            y_label: "TPR".into(),
            x_range: (0.0, 1.0),
            y_range: (0.0, 1.0),
            log_x: false,
        };
        let s = Series {
            label: "diagonal".into(),
            points: vec![(0.0, 0.0), (1.0, 1.0)],
        };
        line_chart(&path, &chart, &[s.clone()]).unwrap();
        let img = image::open(&path).unwrap().into_rgb8();
        assert_eq!(img.dimensions(), (800, 600));
        // Something other than white was drawn (axes, text, the line).
        let dark = img
            .pixels()
            .filter(|p| p.0.iter().all(|&c| c < 100))
            .count();
        assert!(dark > 1000, "only {dark} dark pixels");
        let log = Chart {
            log_x: true,
            x_range: (1.0, 1000.0),
            ..chart
        };
        line_chart(&dir.join("log.png"), &log, &[s]).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
