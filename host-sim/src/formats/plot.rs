//! The demo's figures, as PNG and SVG (plotters; the DejaVu Sans font is embedded, so no system
//! font is needed): the tip's x, y, z under both laws (the paper's Fig 2), J3 under both laws
//! (Fig 3), and each law's joint torques.

use std::path::Path;

use crate::Error;
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

fn register() {
    use std::sync::Once;
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One curve: label and (t, value) points.
pub struct Series<'a> {
    /// Legend text.
    pub label: String,
    /// Points.
    pub points: &'a [(f64, f64)],
}

/// A panel: title, y-axis label, curves.
pub struct Panel<'a> {
    /// Title.
    pub title: String,
    /// Y-axis label.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series<'a>>,
}

const COLORS: [RGBColor; 7] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    panels: &[Panel<'_>],
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        let (mut t0, mut t1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for s in &panel.series {
            for &(t, y) in s.points {
                t0 = t0.min(t);
                t1 = t1.max(t);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if t1.is_nan() || t1 <= t0 {
            t1 = t0 + 1.0;
        }
        let pad = ((y1 - y0) * 0.08).max(1e-6);
        let (y0, y1) = (y0 - pad, y1 + pad);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(84)
            .build_cartesian_2d(t0..t1, y0..y1)?;
        // Enough decimals to tell the ticks apart.
        let decimals = ((-(y1 - y0).log10()).ceil() + 2.0).clamp(0.0, 9.0) as usize;
        let fmt = move |v: &f64| format!("{v:.decimals$}");
        chart
            .configure_mesh()
            .y_label_formatter(&fmt)
            .x_desc("t (s)")
            .y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 12))
            .draw()?;
        for (k, s) in panel.series.iter().enumerate() {
            let color = COLORS[k % COLORS.len()];
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), color.stroke_width(2)))?
                .label(s.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 12))
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// Writes `<stem>.png` and `<stem>.svg` with the panels stacked.
pub fn write(stem: &Path, panels: &[Panel<'_>]) -> Result<(), Error> {
    register();
    let h = 280 * panels.len() as u32;
    let png = stem.with_extension("png");
    let fig = |p: &Path, e: Box<dyn std::error::Error>| Error::Figure(format!("{}: {e}", p.display()));
    draw(BitMapBackend::new(&png, (900, h)).into_drawing_area(), panels).map_err(|e| fig(&png, e))?;
    let svg = stem.with_extension("svg");
    draw(SVGBackend::new(&svg, (900, h)).into_drawing_area(), panels).map_err(|e| fig(&svg, e))?;
    Ok(())
}
