//! # uhp-plot: the figures of the offline tools
//!
//! Figures in the style of the paper's Figs. 4-6 (uhp-validate) and the
//! identification's measured-vs-predicted panels (uhp-ident): stacked panels of signals
//! over time (true vs estimated, then the error), drawn with `plotters` into
//! PNG files. Text uses a TrueType font of the system (none is shipped).
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Fonts tried in order (Debian: fonts-dejavu-core, fonts-liberation);
/// `UHP_FONT` names another file.
const FONT_CANDIDATES: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

static FONT: OnceLock<Result<String, String>> = OnceLock::new();

/// Register the font once; the error says what to install.
pub fn ensure_font() -> Result<(), String> {
    FONT.get_or_init(|| {
        let from_env = std::env::var("UHP_FONT").ok();
        let path = from_env
            .iter()
            .map(String::as_str)
            .chain(FONT_CANDIDATES)
            .find(|p| Path::new(p).is_file())
            .ok_or_else(|| {
                "no TrueType font found for the figures: install fonts-dejavu-core \
                 (apt-get install fonts-dejavu-core) or set UHP_FONT=/path/to/font.ttf"
                    .to_string()
            })?;
        let bytes = std::fs::read(path).map_err(|e| format!("reading font {path}: {e}"))?;
        // plotters keeps fonts for the whole process: leak the one copy.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{path} is not a usable TrueType font"))?;
        Ok(path.to_string())
    })
    .clone()
    .map(|_| ())
}

/// One line of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
}

/// One set of axes.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

pub const TRUE_COLOR: RGBColor = RGBColor(0, 0, 0);
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
];

/// At most `max` points, keeping each bucket's extremes (peaks stay visible).
pub fn decimate(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max || max < 4 {
        return points.to_vec();
    }
    let bucket = points.len().div_ceil(max / 2);
    let mut out = Vec::with_capacity(max + 2);
    for chunk in points.chunks(bucket) {
        let finite = chunk.iter().filter(|p| p.1.is_finite());
        let lo = finite.clone().min_by(|a, b| a.1.total_cmp(&b.1));
        let hi = finite.max_by(|a, b| a.1.total_cmp(&b.1));
        if let (Some(lo), Some(hi)) = (lo, hi) {
            if lo.0 <= hi.0 {
                out.extend([*lo, *hi]);
            } else {
                out.extend([*hi, *lo]);
            }
        }
    }
    out
}

// The negated comparisons (`!(x > y)`) reject NaN on purpose.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn range(panel: &Panel) -> (f64, f64, f64, f64) {
    let pts = panel.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in pts.filter(|p| p.0.is_finite() && p.1.is_finite()) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !(x1 > x0) {
        (x0, x1) = (0.0, 1.0);
    }
    if !(y1 > y0) {
        let c = if y0.is_finite() { y0 } else { 0.0 };
        (y0, y1) = (c - 1.0, c + 1.0);
    }
    let pad = 0.06 * (y1 - y0);
    (x0, x1, y0 - pad, y1 + pad)
}

/// Draw `panels` of signals over time stacked vertically under a title into
/// a PNG file.
pub fn figure(path: &Path, title: &str, panels: &[Panel], width: u32) -> Result<(), String> {
    figure_with_x(path, title, panels, width, "t (s)")
}

/// [`figure`] with another quantity on the x axis.
pub fn figure_with_x(
    path: &Path,
    title: &str,
    panels: &[Panel],
    width: u32,
    x_label: &str,
) -> Result<(), String> {
    ensure_font()?;
    let panel_h = 260;
    let height = 50 + panel_h * panels.len() as u32;
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", 22).into_font())
        .map_err(|e| err(&e))?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        let (x0, x1, y0, y1) = range(panel);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 16))
            .margin(8)
            .margin_right(20)
            .x_label_area_size(34)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| err(&e))?;
        for s in &panel.series {
            let color = s.color;
            let pts = decimate(&s.points, 2 * width as usize);
            chart
                .draw_series(LineSeries::new(
                    pts.into_iter().filter(|p| p.1.is_finite()),
                    color.stroke_width(1),
                ))
                .map_err(|e| err(&e))?
                .label(s.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        draw_legend(&mut chart).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// The legend of a panel in every figure: upper right, on a translucent
/// white box with a grey border.
pub fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font(("sans-serif", 13))
        .draw()
}
