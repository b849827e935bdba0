//! Plots of runs, drawn with plotters into PNG and SVG files.
//!
//! Text is rendered with the bundled DejaVu Sans font (`assets/fonts`, freely licensed) through
//! plotters' `ab_glyph` feature, so a picture looks the same on any machine, fonts installed or not.
//! Every plot is written to a temporary file and renamed into place.

use std::path::{Path, PathBuf};
use std::sync::Once;

use optinf_framework::Error;
use optinf_framework::io::{Overwrite, write_atomic};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register() {
    REGISTER.call_once(|| {
        // The bundled font is valid; a failure here would only mean text is not drawn.
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// The colour of category (option) `i`: the ten "tableau" colours, repeating.
pub fn palette(i: usize) -> RGBColor {
    const P: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = P[i % P.len()];
    RGBColor(r, g, b)
}

/// A light version of a category colour (for filled regions under overlays).
pub fn light(c: RGBColor, amount: f64) -> RGBColor {
    let mix = |v: u8| (v as f64 + (255.0 - v as f64) * amount).round() as u8;
    RGBColor(mix(c.0), mix(c.1), mix(c.2))
}

/// A line (or a set of markers) of (x, y) points.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label (empty: no legend entry).
    pub label: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Markers instead of a line.
    pub markers: bool,
}

/// Axes and title of a chart.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Title.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// Range of the x axis.
    pub x: (f64, f64),
    /// Range of the y axis.
    pub y: (f64, f64),
}

/// Filled rectangular cells: `(x0, x1, y0, y1, colour)`.
pub type Cells = Vec<(f64, f64, f64, f64, RGBColor)>;

/// One panel: cells under series, in a frame.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Axes.
    pub frame: Frame,
    /// Background cells (a policy map, a heat map).
    pub cells: Cells,
    /// Lines and markers drawn over the cells.
    pub series: Vec<Series>,
}

fn plot_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::io(path, std::io::Error::other(format!("drawing failed: {e}")))
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), String> {
    let f = &panel.frame;
    let mut chart = ChartBuilder::on(area)
        .caption(&f.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(f.x.0..f.x.1, f.y.0..f.y.1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(&f.x_label)
        .y_desc(&f.y_label)
        .label_style(("sans-serif", 12))
        .disable_mesh()
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(
            panel
                .cells
                .iter()
                .map(|(x0, x1, y0, y1, c)| Rectangle::new([(*x0, *y0), (*x1, *y1)], c.filled())),
        )
        .map_err(|e| e.to_string())?;
    let mut legend = false;
    for s in &panel.series {
        let color = s.color;
        let drawn = if s.markers {
            chart
                .draw_series(s.points.iter().map(|p| Circle::new(*p, 2, color.filled())))
                .map_err(|e| e.to_string())?
        } else {
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?
        };
        if !s.label.is_empty() {
            legend = true;
            drawn.label(s.label.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(3))
            });
        }
    }
    if legend {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 12))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn draw_all<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[Panel],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Draws panels side by side into `<stem>.png` and `<stem>.svg`; returns both paths.
pub fn draw(
    stem: &Path,
    panels: &[Panel],
    panel_size: (u32, u32),
    overwrite: Overwrite,
) -> Result<Vec<PathBuf>, Error> {
    register();
    let size = (panel_size.0 * panels.len().max(1) as u32, panel_size.1);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    for p in [&png, &svg] {
        if overwrite == Overwrite::Never && p.exists() {
            return Err(Error::AlreadyExists { path: p.clone() });
        }
    }
    if let Some(dir) = png.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let mut text = String::new();
    draw_all(
        SVGBackend::with_string(&mut text, size).into_drawing_area(),
        panels,
    )
    .map_err(|e| plot_error(&svg, e))?;
    write_atomic(&svg, text.as_bytes(), overwrite)?;
    let tmp = png.with_extension(format!("tmp-{}.png", std::process::id()));
    draw_all(BitMapBackend::new(&tmp, size).into_drawing_area(), panels)
        .map_err(|e| plot_error(&png, e))?;
    std::fs::rename(&tmp, &png).map_err(|e| Error::io(&png, e))?;
    Ok(vec![png, svg])
}

/// The range of a set of values with a margin of 5 % (a unit range around a single value).
pub fn padded_range(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let m = 0.05 * (hi - lo);
    (lo - m, hi + m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_png_and_svg_and_refuses_to_overwrite() {
        let dir = std::env::temp_dir().join(format!("optinf-plot-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let panel = Panel {
            frame: Frame {
                title: "test".into(),
                x_label: "x".into(),
                y_label: "y".into(),
                x: (0.0, 1.0),
                y: (0.0, 1.0),
            },
            cells: vec![(0.0, 0.5, 0.0, 0.5, palette(1))],
            series: vec![Series {
                label: "line".into(),
                points: vec![(0.0, 0.0), (1.0, 1.0)],
                color: palette(0),
                markers: false,
            }],
        };
        let files = draw(
            &dir.join("p"),
            std::slice::from_ref(&panel),
            (300, 200),
            Overwrite::Never,
        )
        .unwrap();
        for f in &files {
            assert!(std::fs::metadata(f).unwrap().len() > 100, "{f:?} is empty");
        }
        let svg = std::fs::read_to_string(&files[1]).unwrap();
        assert!(svg.contains("test") && svg.contains("line"));
        assert!(matches!(
            draw(&dir.join("p"), &[panel], (300, 200), Overwrite::Never),
            Err(Error::AlreadyExists { .. })
        ));
        if std::env::var_os("OPTINF_KEEP_TEST_PLOTS").is_none() {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}
