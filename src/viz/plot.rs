//! Small SVG line charts: stacked panels sharing a time axis, one polyline per series.

use std::path::Path;

use crate::error::{Error, Result};

/// One curve of a panel.
pub struct Series<'a> {
    pub label: &'a str,
    pub color: &'a str,
    /// Dashed lines tell a second backend apart when colours repeat.
    pub dashed: bool,
    pub values: &'a [f64],
}

/// One panel: a title and its curves, plotted against the sample index × `dt`.
pub struct Panel<'a> {
    pub title: String,
    pub series: Vec<Series<'a>>,
}

/// The shared horizontal axis: sample `i` sits at `start + i·step` (in `unit`).
pub struct XAxis<'a> {
    pub name: &'a str,
    pub unit: &'a str,
    pub start: f64,
    pub step: f64,
}

/// Writes the panels stacked vertically against time (`t = i·dt` seconds).
pub fn write_panels(path: &Path, title: &str, dt: f64, panels: &[Panel]) -> Result<()> {
    let axis = XAxis {
        name: "t",
        unit: "s",
        start: 0.0,
        step: dt,
    };
    write_panels_on(path, title, &axis, panels)
}

/// Writes the panels stacked vertically, each 160 px high, 800 px wide.
pub fn write_panels_on(path: &Path, title: &str, axis: &XAxis, panels: &[Panel]) -> Result<()> {
    let (w, ph, left, top) = (800.0, 160.0, 60.0, 30.0);
    let height = top + ph * panels.len() as f64 + 20.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{height}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{left}\" y=\"18\" font-size=\"14\">{title}</text>\n"
    );
    for (p, panel) in panels.iter().enumerate() {
        let y0 = top + ph * p as f64;
        let (plot_w, plot_h) = (w - left - 20.0, ph - 35.0);
        let n = panel
            .series
            .iter()
            .map(|s| s.values.len())
            .max()
            .unwrap_or(0)
            .max(2);
        let finite = panel
            .series
            .iter()
            .flat_map(|s| s.values.iter())
            .filter(|v| v.is_finite());
        let (mut lo, mut hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
        if !lo.is_finite() {
            (lo, hi) = (-1.0, 1.0);
        }
        if hi - lo < 1e-9 {
            (lo, hi) = (lo - 0.5, hi + 0.5);
        }
        let x = |i: usize| left + plot_w * i as f64 / (n - 1) as f64;
        let y = |v: f64| y0 + 15.0 + plot_h * (1.0 - (v - lo) / (hi - lo));
        s += &format!(
            "<rect x=\"{left}\" y=\"{:.1}\" width=\"{plot_w}\" height=\"{plot_h}\" fill=\"none\" stroke=\"#bbb\"/>\n<text x=\"{left}\" y=\"{:.1}\">{}</text>\n",
            y0 + 15.0,
            y0 + 11.0,
            panel.title
        );
        s += &format!(
            "<text x=\"4\" y=\"{:.1}\">{hi:.3}</text><text x=\"4\" y=\"{:.1}\">{lo:.3}</text>\n",
            y0 + 24.0,
            y0 + 15.0 + plot_h
        );
        let x_end = axis.start + axis.step * (n - 1) as f64;
        s += &format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{} = {} {}</text>\n",
            left + plot_w,
            y0 + 15.0 + plot_h + 12.0,
            axis.name,
            if x_end.abs() >= 1e5 {
                format!("{x_end:.3e}")
            } else {
                format!("{x_end:.1}")
            },
            axis.unit
        );
        let (mut legend_x, mut legend_row) = (left + 200.0, 0.0);
        for ser in &panel.series {
            let dash = if ser.dashed {
                " stroke-dasharray=\"5,3\""
            } else {
                ""
            };
            // One polyline per run of finite values: a NaN is a gap, not a point to join
            // across. A lone finite value is a dot.
            for run in finite_runs(ser.values) {
                if run.len() == 1 {
                    s += &format!(
                        "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"1.5\" fill=\"{}\"/>\n",
                        x(run.start),
                        y(ser.values[run.start]),
                        ser.color
                    );
                    continue;
                }
                let pts: Vec<String> = run
                    .map(|i| format!("{:.1},{:.1}", x(i), y(ser.values[i])))
                    .collect();
                s += &format!(
                    "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.3\"{dash} points=\"{}\"/>\n",
                    ser.color,
                    pts.join(" ")
                );
            }
            // Legend entries follow each other by their text width (~6 px a character) and
            // wrap to a second row before the right edge.
            let width = 6.0 * ser.label.chars().count() as f64 + 20.0;
            if legend_x + width > w - 10.0 && legend_x > left + 200.0 {
                (legend_x, legend_row) = (left + 200.0, legend_row + 1.0);
            }
            s += &format!(
                "<text x=\"{:.1}\" y=\"{:.1}\" fill=\"{}\">{}</text>\n",
                legend_x,
                y0 + 11.0 + 12.0 * legend_row,
                ser.color,
                ser.label
            );
            legend_x += width;
        }
    }
    s += "</svg>\n";
    std::fs::write(path, s).map_err(|source| Error::Io {
        path: path.into(),
        source,
    })
}

/// Distinct line colours, in order.
pub const COLORS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
];

/// A curve with an interval band: `mean[i]` at `x[i]`, the band between `low[i]` and
/// `high[i]`; non-finite entries are gaps.
pub struct Band {
    pub label: String,
    pub x: Vec<f64>,
    pub mean: Vec<f64>,
    pub low: Vec<f64>,
    pub high: Vec<f64>,
}

/// Stacked panels of curves with shaded interval bands against a shared numeric x axis.
pub fn write_band_chart(
    path: &Path,
    title: &str,
    x_name: &str,
    panels: &[(&str, &[Band])],
) -> Result<()> {
    let (w, ph, left, right) = (800.0, 180.0, 70.0, 20.0);
    let plot_w = w - left - right;
    let h = 30.0 + panels.len() as f64 * (ph + 30.0);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{left}\" y=\"16\" font-size=\"13\">{title}</text>\n"
    );
    let finite = |v: &[f64]| {
        v.iter()
            .copied()
            .filter(|x| x.is_finite())
            .collect::<Vec<_>>()
    };
    for (p, (name, bands)) in panels.iter().enumerate() {
        let y0 = 30.0 + p as f64 * (ph + 30.0);
        let xs: Vec<f64> = bands.iter().flat_map(|b| finite(&b.x)).collect();
        let ys: Vec<f64> = bands
            .iter()
            .flat_map(|b| {
                finite(&b.low)
                    .into_iter()
                    .chain(finite(&b.high))
                    .chain(finite(&b.mean))
            })
            .collect();
        let range = |v: &[f64]| {
            let (lo, hi) = v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(*x), b.max(*x))
                });
            if !lo.is_finite() {
                (0.0, 1.0)
            } else if hi - lo < 1e-9 {
                (lo - 0.5, hi + 0.5)
            } else {
                (lo, hi)
            }
        };
        let ((x_lo, x_hi), (y_lo, y_hi)) = (range(&xs), range(&ys));
        let px = |x: f64| left + plot_w * (x - x_lo) / (x_hi - x_lo);
        let py = |y: f64| y0 + 15.0 + ph * (1.0 - (y - y_lo) / (y_hi - y_lo));
        s += &format!(
            "<rect x=\"{left}\" y=\"{:.1}\" width=\"{plot_w}\" height=\"{ph}\" fill=\"none\" stroke=\"#bbb\"/>\n<text x=\"{left}\" y=\"{:.1}\">{name}</text>\n<text x=\"4\" y=\"{:.1}\">{y_hi:.1}</text><text x=\"4\" y=\"{:.1}\">{y_lo:.1}</text>\n<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{x_name} = {x_hi:.3e}</text>\n",
            y0 + 15.0,
            y0 + 11.0,
            y0 + 24.0,
            y0 + 15.0 + ph,
            left + plot_w,
            y0 + 15.0 + ph + 12.0
        );
        for (k, b) in bands.iter().enumerate() {
            let color = COLORS[k % COLORS.len()];
            // The band: one closed polygon per run of points where both bounds are finite.
            let both: Vec<f64> = (0..b.x.len())
                .map(|i| {
                    if b.low[i].is_finite() && b.high[i].is_finite() && b.x[i].is_finite() {
                        0.0
                    } else {
                        f64::NAN
                    }
                })
                .collect();
            for run in finite_runs(&both) {
                let upper = run
                    .clone()
                    .map(|i| format!("{:.1},{:.1}", px(b.x[i]), py(b.high[i])));
                let lower = run
                    .clone()
                    .rev()
                    .map(|i| format!("{:.1},{:.1}", px(b.x[i]), py(b.low[i])));
                let pts: Vec<String> = upper.chain(lower).collect();
                s += &format!(
                    "<polygon fill=\"{color}\" fill-opacity=\"0.18\" stroke=\"none\" points=\"{}\"/>\n",
                    pts.join(" ")
                );
            }
            for run in finite_runs(&b.mean) {
                if run.len() == 1 {
                    s += &format!(
                        "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"1.5\" fill=\"{color}\"/>\n",
                        px(b.x[run.start]),
                        py(b.mean[run.start])
                    );
                    continue;
                }
                let pts: Vec<String> = run
                    .map(|i| format!("{:.1},{:.1}", px(b.x[i]), py(b.mean[i])))
                    .collect();
                s += &format!(
                    "<polyline fill=\"none\" stroke=\"{color}\" stroke-width=\"1.4\" points=\"{}\"/>\n",
                    pts.join(" ")
                );
            }
            s += &format!(
                "<text x=\"{:.1}\" y=\"{:.1}\" fill=\"{color}\">{}</text>\n",
                left + 150.0,
                y0 + 11.0 + 12.0 * k as f64,
                b.label
            );
        }
    }
    s += "</svg>\n";
    std::fs::write(path, s).map_err(|source| Error::Io {
        path: path.into(),
        source,
    })
}

/// Index ranges of the maximal runs of finite values.
fn finite_runs(values: &[f64]) -> Vec<std::ops::Range<usize>> {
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

    fn svg_of(values: &[f64]) -> String {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("plot.svg");
        let panel = Panel {
            title: "t".into(),
            series: vec![Series {
                label: "s",
                color: "#000",
                dashed: false,
                values,
            }],
        };
        write_panels(&path, "title", 1.0, &[panel]).unwrap();
        std::fs::read_to_string(&path).unwrap()
    }

    #[test]
    fn a_nan_gap_splits_the_line_and_empty_series_draw_nothing() {
        let nan = f64::NAN;
        let svg = svg_of(&[1.0, 2.0, nan, nan, 3.0, 4.0, 5.0, nan, 6.0]);
        let lines: Vec<&str> = svg.matches("<polyline").collect();
        assert_eq!(lines.len(), 2, "{svg}");
        assert_eq!(
            svg.matches("<circle").count(),
            1,
            "the lone last value is a dot"
        );
        // The first line has 2 points, the second 3.
        let points: Vec<usize> = svg
            .split("points=\"")
            .skip(1)
            .map(|p| p.split('"').next().unwrap().split(' ').count())
            .collect();
        assert_eq!(points, vec![2, 3]);
        let empty = svg_of(&[nan; 7]);
        assert!(!empty.contains("<polyline") && !empty.contains("<circle"));
        assert!(finite_runs(&[]).is_empty());
    }
}
