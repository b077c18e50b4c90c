//! SVG charts drawn with `plotters` (SVG backend only: no font or image library): stacked
//! panels sharing an x axis, with ticks, gridlines, axis titles with units and a legend in a
//! column of its own beside each panel, so that it never covers the data or an axis title.
//!
//! [`write_panels_on`] draws line panels (one line per run of finite values; a NaN is a gap),
//! or markers where the x axis is categorical (evaluation episodes); [`write_band_chart`] draws
//! curves with shaded interval bands (seeds).

use std::ops::Range;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};

/// One curve of a panel.
pub struct Series<'a> {
    /// The legend entry.
    pub label: &'a str,
    /// `#rrggbb` (or `#rgb`); anything else draws black.
    pub color: &'a str,
    /// Dashed lines tell a second backend, a limit or a threshold apart when colours repeat.
    pub dashed: bool,
    /// Sample `i` sits at the axis' `start + i·step`.
    pub values: &'a [f64],
}

/// One panel: its title (what the y axis shows, with its unit) and its curves.
pub struct Panel<'a> {
    /// The panel's caption and y-axis title, e.g. `cost velocity (m/s)`.
    pub title: String,
    /// Its curves.
    pub series: Vec<Series<'a>>,
}

/// The shared horizontal axis: sample `i` sits at `start + i·step` (in `unit`).
pub struct XAxis<'a> {
    /// The axis title, e.g. `t` or `env steps`.
    pub name: &'a str,
    /// Its unit (empty for counts).
    pub unit: &'a str,
    /// The x of sample 0.
    pub start: f64,
    /// The x distance between samples.
    pub step: f64,
    /// Samples are categories (evaluation episodes): drawn as markers on integer ticks, not
    /// as lines; dashed series (a limit) stay lines.
    pub categorical: bool,
}

impl XAxis<'_> {
    fn title(&self) -> String {
        if self.unit.is_empty() {
            self.name.to_string()
        } else {
            format!("{} ({})", self.name, self.unit)
        }
    }
}

/// Distinct line colours, in order.
pub const COLORS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
];

/// A curve with an interval band: `mean[i]` at `x[i]`, the band between `low[i]` and
/// `high[i]`; non-finite entries are gaps.
pub struct Band {
    /// The legend entry.
    pub label: String,
    /// The x of each point.
    pub x: Vec<f64>,
    /// The curve.
    pub mean: Vec<f64>,
    /// The band's lower edge.
    pub low: Vec<f64>,
    /// The band's upper edge.
    pub high: Vec<f64>,
}

const WIDTH: u32 = 900;
const LEGEND_WIDTH: u32 = 190;
const TITLE_HEIGHT: u32 = 30;
const FONT: &str = "sans-serif";

/// Writes the panels stacked vertically against time (`t = i·dt` seconds).
pub fn write_panels(path: &Path, title: &str, dt: f64, panels: &[Panel]) -> Result<()> {
    let axis = XAxis {
        name: "t",
        unit: "s",
        start: 0.0,
        step: dt,
        categorical: false,
    };
    write_panels_on(path, title, &axis, panels)
}

/// Writes the panels stacked vertically, each 220 px high, against a shared x axis.
pub fn write_panels_on(path: &Path, title: &str, axis: &XAxis, panels: &[Panel]) -> Result<()> {
    let mut svg = String::new();
    {
        let height = TITLE_HEIGHT + 220 * panels.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        let areas = page(&root, title)?;
        let cells = areas.split_evenly((panels.len().max(1), 1));
        for (cell, panel) in cells.iter().zip(panels) {
            draw_panel(cell, axis, panel)?;
        }
        root.present().map_err(plot_error)?;
    }
    write_svg(path, &svg)
}

/// One panel of a band chart: its title (the y axis), its curves, and what else it draws.
pub struct BandPanel<'a> {
    /// The panel's caption, e.g. `evaluation cost`.
    pub title: &'a str,
    /// Its curves with their bands.
    pub bands: &'a [Band],
    /// A horizontal line at this y (a cost limit), drawn dashed in black and named in the
    /// legend.
    pub limit: Option<(&'a str, f64)>,
    /// A log10 y axis: values ≤ 0 are gaps (for sums that span orders of magnitude).
    pub log_y: bool,
}

impl<'a> BandPanel<'a> {
    /// A linear panel with no limit line.
    pub fn new(title: &'a str, bands: &'a [Band]) -> Self {
        Self {
            title,
            bands,
            limit: None,
            log_y: false,
        }
    }
    /// The same panel with a limit line at `y`, named `label` in the legend.
    pub fn with_limit(mut self, label: &'a str, y: f64) -> Self {
        self.limit = Some((label, y));
        self
    }
    /// The same panel on a log10 y axis.
    pub fn log_y(mut self) -> Self {
        self.log_y = true;
        self
    }
}

/// Stacked panels of curves with shaded interval bands against a shared numeric x axis.
pub fn write_band_chart(
    path: &Path,
    title: &str,
    x_name: &str,
    panels: &[BandPanel],
) -> Result<()> {
    let mut svg = String::new();
    {
        // Each panel is tall enough for its legend (long labels wrap onto more lines).
        let legend = |p: &BandPanel| -> u32 {
            let labels = p
                .bands
                .iter()
                .map(|b| b.label.as_str())
                .chain(p.limit.map(|l| l.0));
            40 + labels
                .map(|l| 14 + 13 * wrap(l, 26).len() as u32)
                .sum::<u32>()
        };
        let cell_height = panels.iter().map(legend).fold(240, u32::max);
        let height = TITLE_HEIGHT + cell_height * panels.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        let areas = page(&root, title)?;
        let cells = areas.split_evenly((panels.len().max(1), 1));
        for (cell, panel) in cells.iter().zip(panels) {
            draw_band_panel(cell, x_name, panel)?;
        }
        root.present().map_err(plot_error)?;
    }
    write_svg(path, &svg)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// A white page with the title on top; returns the area below it.
fn page<'a>(root: &Area<'a>, title: &str) -> Result<Area<'a>> {
    root.fill(&WHITE).map_err(plot_error)?;
    let (top, rest) = root.split_vertically(TITLE_HEIGHT);
    top.draw_text(title, &(FONT, 20).into_font().color(&BLACK), (12, 8))
        .map_err(plot_error)?;
    Ok(rest)
}

fn draw_panel(cell: &Area, axis: &XAxis, panel: &Panel) -> Result<()> {
    let (plot_area, legend_area) = cell.split_horizontally(WIDTH - LEGEND_WIDTH);
    let n = panel
        .series
        .iter()
        .map(|s| s.values.len())
        .max()
        .unwrap_or(0);
    let x_at = |i: usize| axis.start + axis.step * i as f64;
    let last = x_at(n.saturating_sub(1));
    let x_range = if axis.categorical {
        (axis.start.min(last) - 0.5)..(axis.start.max(last) + 0.5)
    } else {
        padded(axis.start.min(last), axis.start.max(last), 0.0)
    };
    let ys: Vec<f64> = panel
        .series
        .iter()
        .flat_map(|s| s.values.iter().copied())
        .collect();
    let (lo, hi) = finite_range(&ys);
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(&panel.title, (FONT, 16))
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(70)
        .build_cartesian_2d(x_range, padded(lo, hi, 0.05))
        .map_err(plot_error)?;
    let mut mesh = chart.configure_mesh();
    // The caption above the axis names what y is and its unit; a rotated copy of a long title
    // would run past the panel.
    mesh.x_desc(axis.title())
        .max_light_lines(2)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205));
    if axis.categorical {
        // One tick per episode, at most 20 of them.
        mesh.x_labels(n.clamp(2, 20));
    }
    mesh.draw().map_err(plot_error)?;
    // Categorical markers of different series sit side by side around their category, so that
    // equal values do not hide each other.
    let markers = panel.series.iter().filter(|s| !s.dashed).count();
    let mut marker_index = 0;
    for ser in &panel.series {
        let color = parse_color(ser.color);
        let dodge = if axis.categorical && !ser.dashed && markers > 1 {
            let k = marker_index as f64 - (markers - 1) as f64 / 2.0;
            marker_index += 1;
            0.5 * k / markers as f64
        } else {
            0.0
        };
        let points = |run: Range<usize>| {
            run.map(|i| (x_at(i) + dodge, ser.values[i]))
                .collect::<Vec<(f64, f64)>>()
        };
        for run in finite_runs(ser.values) {
            if axis.categorical && !ser.dashed {
                chart
                    .draw_series(
                        points(run)
                            .into_iter()
                            .map(|p| Circle::new(p, 4, color.filled())),
                    )
                    .map_err(plot_error)?;
            } else if run.len() == 1 {
                let p = (x_at(run.start), ser.values[run.start]);
                chart
                    .draw_series(std::iter::once(Circle::new(p, 2, color.filled())))
                    .map_err(plot_error)?;
            } else if ser.dashed {
                chart
                    .draw_series(DashedLineSeries::new(
                        points(run),
                        6,
                        4,
                        color.stroke_width(1),
                    ))
                    .map_err(plot_error)?;
            } else {
                chart
                    .draw_series(LineSeries::new(points(run), color.stroke_width(1)))
                    .map_err(plot_error)?;
            }
        }
    }
    let entries: Vec<(&str, RGBColor, Marker)> = panel
        .series
        .iter()
        .map(|s| {
            let marker = match (axis.categorical, s.dashed) {
                (_, true) => Marker::Dashed,
                (true, false) => Marker::Dot,
                (false, false) => Marker::Line,
            };
            (s.label, parse_color(s.color), marker)
        })
        .collect();
    draw_legend(&legend_area, &entries)
}

/// `bands` on a log10 scale: each value's log10, a gap where it is not positive.
fn log10_bands(bands: &[Band]) -> Vec<Band> {
    let log = |v: &[f64]| -> Vec<f64> {
        v.iter()
            .map(|&y| if y > 0.0 { y.log10() } else { f64::NAN })
            .collect()
    };
    bands
        .iter()
        .map(|b| Band {
            label: b.label.clone(),
            x: b.x.clone(),
            mean: log(&b.mean),
            low: log(&b.low),
            high: log(&b.high),
        })
        .collect()
}

fn draw_band_panel(cell: &Area, x_name: &str, panel: &BandPanel) -> Result<()> {
    let (plot_area, legend_area) = cell.split_horizontally(WIDTH - LEGEND_WIDTH);
    // A log axis draws log10 of every value and labels its ticks with the values themselves.
    let logged;
    let (bands, limit) = if panel.log_y {
        logged = log10_bands(panel.bands);
        let limit = panel
            .limit
            .and_then(|(l, y)| (y > 0.0).then(|| (l, y.log10())));
        (&logged[..], limit)
    } else {
        (panel.bands, panel.limit)
    };
    let xs: Vec<f64> = bands.iter().flat_map(|b| b.x.iter().copied()).collect();
    let ys: Vec<f64> = bands
        .iter()
        .flat_map(|b| b.low.iter().chain(&b.high).chain(&b.mean).copied())
        .chain(limit.map(|(_, y)| y))
        .collect();
    let (x_lo, x_hi) = finite_range(&xs);
    let (y_lo, y_hi) = finite_range(&ys);
    let y_tick = |v: &f64| {
        if panel.log_y {
            tick(10f64.powf(*v))
        } else {
            tick(*v)
        }
    };
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(panel.title, (FONT, 16))
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(70)
        .build_cartesian_2d(padded(x_lo, x_hi, 0.0), padded(y_lo, y_hi, 0.05))
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc(x_name)
        .max_light_lines(2)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&y_tick)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(plot_error)?;
    let mut entries = Vec::new();
    if let Some((label, y)) = limit {
        let ends = vec![(x_lo, y), (x_hi, y)];
        chart
            .draw_series(DashedLineSeries::new(ends, 6, 4, BLACK.stroke_width(1)))
            .map_err(plot_error)?;
        entries.push((label, BLACK, Marker::Dashed));
    }
    for (k, b) in bands.iter().enumerate() {
        let color = parse_color(COLORS[k % COLORS.len()]);
        // The band: one closed polygon per run of points where x and both bounds are finite.
        let both: Vec<f64> = (0..b.x.len())
            .map(|i| {
                let ok = [b.x[i], b.low[i], b.high[i]].iter().all(|v| v.is_finite());
                if ok { 0.0 } else { f64::NAN }
            })
            .collect();
        for run in finite_runs(&both) {
            let upper = run.clone().map(|i| (b.x[i], b.high[i]));
            let lower = run.clone().rev().map(|i| (b.x[i], b.low[i]));
            let outline: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    color.mix(0.18).filled(),
                )))
                .map_err(plot_error)?;
        }
        let both_mean: Vec<f64> = (0..b.x.len())
            .map(|i| {
                if b.x[i].is_finite() {
                    b.mean[i]
                } else {
                    f64::NAN
                }
            })
            .collect();
        for run in finite_runs(&both_mean) {
            let points: Vec<(f64, f64)> = run.map(|i| (b.x[i], b.mean[i])).collect();
            if points.len() == 1 {
                chart
                    .draw_series(std::iter::once(Circle::new(points[0], 2, color.filled())))
                    .map_err(plot_error)?;
            } else {
                chart
                    .draw_series(LineSeries::new(points, color.stroke_width(2)))
                    .map_err(plot_error)?;
            }
        }
        entries.push((b.label.as_str(), color, Marker::Band));
    }
    draw_legend(&legend_area, &entries)
}

/// How a legend entry shows its series.
#[derive(Clone, Copy)]
enum Marker {
    Line,
    Dashed,
    Dot,
    Band,
}

/// The legend as a column beside the plot: a sample of each series, then its label (long labels
/// wrap onto a second line rather than running off the page).
fn draw_legend(area: &Area, entries: &[(&str, RGBColor, Marker)]) -> Result<()> {
    let mut y = 40;
    for (label, color, marker) in entries {
        let (x0, x1) = (4, 26);
        match marker {
            Marker::Line => area.draw(&PathElement::new(
                vec![(x0, y), (x1, y)],
                color.stroke_width(2),
            )),
            Marker::Dashed => area
                .draw(&PathElement::new(
                    vec![(x0, y), (x0 + 8, y)],
                    color.stroke_width(2),
                ))
                .and_then(|_| {
                    area.draw(&PathElement::new(
                        vec![(x0 + 14, y), (x1, y)],
                        color.stroke_width(2),
                    ))
                }),
            Marker::Dot => area.draw(&Circle::new((x0 + 11, y), 4, color.filled())),
            Marker::Band => area
                .draw(&Rectangle::new(
                    [(x0, y - 5), (x1, y + 5)],
                    color.mix(0.18).filled(),
                ))
                .and_then(|_| {
                    area.draw(&PathElement::new(
                        vec![(x0, y), (x1, y)],
                        color.stroke_width(2),
                    ))
                }),
        }
        .map_err(plot_error)?;
        let style = (FONT, 14).into_font().color(&BLACK);
        for (k, line) in wrap(label, 26).iter().enumerate() {
            area.draw_text(line, &style, (x1 + 6, y - 5 + 13 * k as i32))
                .map_err(plot_error)?;
        }
        y += 14 + 13 * wrap(label, 26).len() as i32;
    }
    Ok(())
}

/// Splits a label at spaces into lines of at most `width` characters; a longer word (a sweep's
/// method name) is cut into pieces of `width`.
fn wrap(label: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    let pieces = label.split_whitespace().flat_map(|word| {
        let chars: Vec<char> = word.chars().collect();
        chars
            .chunks(width.max(1))
            .map(|c| c.iter().collect::<String>())
            .collect::<Vec<_>>()
    });
    for word in pieces {
        match lines.last_mut() {
            Some(line) if line.chars().count() + 1 + word.chars().count() <= width => {
                line.push(' ');
                line.push_str(&word);
            }
            _ => lines.push(word),
        }
    }
    if lines.is_empty() {
        lines.push(String::new());
    }
    lines
}

/// A tick label: integers without decimals, large or tiny numbers in scientific notation,
/// otherwise at most three significant decimals with trailing zeros dropped.
fn tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        // 2.00e6 -> 2e6, 2.50e6 -> 2.5e6
        match s.split_once('e') {
            Some((m, e)) => {
                let m = m.trim_end_matches('0').trim_end_matches('.');
                format!("{m}e{e}")
            }
            None => s,
        }
    } else if (v - v.round()).abs() < 1e-9 * a.max(1.0) {
        format!("{}", v.round() as i64)
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// The min and max of the finite values; (-1, 1) if there are none.
fn finite_range(values: &[f64]) -> (f64, f64) {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    if lo.is_finite() {
        (lo, hi)
    } else {
        (-1.0, 1.0)
    }
}

/// `lo..hi` widened by `fraction` of its span on each side; a degenerate span becomes ±0.5.
fn padded(lo: f64, hi: f64, fraction: f64) -> Range<f64> {
    if hi - lo < 1e-9 * lo.abs().max(1.0) {
        (lo - 0.5)..(hi + 0.5)
    } else {
        let pad = (hi - lo) * fraction;
        (lo - pad)..(hi + pad)
    }
}

fn parse_color(hex: &str) -> RGBColor {
    let h = hex.trim_start_matches('#');
    let digits: Option<Vec<u8>> = match h.len() {
        6 => (0..3)
            .map(|i| u8::from_str_radix(&h[2 * i..2 * i + 2], 16).ok())
            .collect(),
        3 => h
            .chars()
            .map(|c| c.to_digit(16).map(|d| (d * 17) as u8))
            .collect(),
        _ => None,
    };
    match digits.as_deref() {
        Some([r, g, b]) => RGBColor(*r, *g, *b),
        _ => BLACK,
    }
}

fn plot_error<E: std::fmt::Debug>(e: E) -> Error {
    Error::Io {
        path: "<svg plot>".into(),
        source: std::io::Error::other(format!("plotting failed: {e:?}")),
    }
}

fn write_svg(path: &Path, svg: &str) -> Result<()> {
    std::fs::write(path, svg).map_err(|source| Error::Io {
        path: path.into(),
        source,
    })
}

/// Index ranges of the maximal runs of finite values.
fn finite_runs(values: &[f64]) -> Vec<Range<usize>> {
    let mut runs = Vec::new();
    let mut start = None;
    for (i, v) in values.iter().enumerate() {
        match (v.is_finite(), start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                runs.push(s..i);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push(s..values.len());
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    const INK: &str = "#123456";

    fn svg_of(values: &[f64], categorical: bool) -> String {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("plot.svg");
        let panel = Panel {
            title: "speed (m/s)".into(),
            series: vec![Series {
                label: "s",
                color: INK,
                dashed: false,
                values,
            }],
        };
        let axis = XAxis {
            name: "episode",
            unit: "",
            start: 0.0,
            step: 1.0,
            categorical,
        };
        write_panels_on(&path, "title", &axis, &[panel]).unwrap();
        std::fs::read_to_string(&path).unwrap()
    }

    /// Data polylines and dots in the series' colour, the legend's sample excluded (it is the
    /// one of width 2; data lines are width 1).
    fn data_lines(svg: &str) -> Vec<usize> {
        svg.split("<polyline")
            .skip(1)
            .filter(|p| {
                let tag = p.split("/>").next().unwrap();
                tag.contains(&format!("stroke=\"{INK}\"")) && tag.contains("stroke-width=\"1\"")
            })
            .map(|p| {
                let pts = p.split("points=\"").nth(1).unwrap();
                pts.split('"').next().unwrap().split_whitespace().count()
            })
            .collect()
    }

    /// Dots in the series' colour inside the plotting area (the legend's sample is right of it).
    fn dots(svg: &str) -> usize {
        svg.split("<circle")
            .skip(1)
            .map(|c| c.split("/>").next().unwrap())
            .filter(|c| c.contains(&format!("fill=\"{INK}\"")))
            .filter(|c| {
                let cx: f64 = c
                    .split("cx=\"")
                    .nth(1)
                    .unwrap()
                    .split('"')
                    .next()
                    .unwrap()
                    .parse()
                    .unwrap();
                cx < (WIDTH - LEGEND_WIDTH) as f64
            })
            .count()
    }

    /// Every text element's x and content.
    fn texts(svg: &str) -> Vec<(i64, String)> {
        svg.split("<text")
            .skip(1)
            .map(|t| {
                let x = t.split("x=\"").nth(1).unwrap().split('"').next().unwrap();
                let body = t
                    .split_once('>')
                    .unwrap()
                    .1
                    .split("</text>")
                    .next()
                    .unwrap();
                (x.parse().unwrap(), body.trim().to_string())
            })
            .collect()
    }

    #[test]
    fn a_nan_gap_splits_the_line_and_empty_series_draw_nothing() {
        let nan = f64::NAN;
        let svg = svg_of(&[1.0, 2.0, nan, nan, 3.0, 4.0, 5.0, nan, 6.0], false);
        assert_eq!(data_lines(&svg), vec![2, 3], "{svg}");
        assert_eq!(dots(&svg), 1, "the lone last value is a dot");
        let empty = svg_of(&[nan; 7], false);
        assert!(data_lines(&empty).is_empty());
        assert_eq!(dots(&empty), 0);
        assert!(finite_runs(&[]).is_empty());
    }

    #[test]
    fn axes_have_ticks_titles_and_the_legend_sits_beside_the_plot() {
        let svg = svg_of(&[3.0, 1.0, 4.0, 1.0, 5.0], true);
        // Categories are markers, one per episode, not a line.
        assert_eq!(dots(&svg), 5, "{svg}");
        assert!(data_lines(&svg).is_empty());
        let texts = texts(&svg);
        let has = |t: &str| texts.iter().any(|(_, s)| s == t);
        assert!(has("episode") && has("speed (m/s)"), "{texts:?}");
        assert!(has("title"), "{texts:?}");
        // Integer episode ticks, and more than the min and max on the y axis.
        for t in ["0", "1", "2", "3", "4"] {
            assert!(has(t), "tick {t} missing: {texts:?}");
        }
        assert!(has("2.5") && has("3.5"), "{texts:?}");
        // The legend's text starts right of the plotting area.
        let legend_x = texts.iter().find(|(_, s)| s == "s").unwrap().0;
        assert!(legend_x > (WIDTH - LEGEND_WIDTH) as i64, "{legend_x}");
    }

    #[test]
    fn ticks_read_as_numbers_people_write() {
        assert_eq!(tick(2_000_000.0), "2e6");
        assert_eq!(tick(2_500_000.0), "2.5e6");
        assert_eq!(tick(3.0), "3");
        assert_eq!(tick(0.25), "0.25");
        assert_eq!(tick(0.0), "0");
        assert_eq!(
            wrap("validation one-step RMSE, velocity (m/s)", 26).len(),
            2
        );
        let long = "mappo-shielded-b1-budget_margin_fraction=null";
        assert!(wrap(long, 26).iter().all(|l| l.chars().count() <= 26));
        assert_eq!(wrap(long, 26).concat(), long);
        assert_eq!(parse_color("#1f77b4"), RGBColor(0x1f, 0x77, 0xb4));
        assert_eq!(parse_color("nonsense"), BLACK);
    }
}
