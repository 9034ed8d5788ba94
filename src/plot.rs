//! PNG figures people look at instead of reading tables: the seed's Fig. 1 (error histograms),
//! Fig. 2 (error vs latency with ±1σ bars), Fig. 3 (outlier Monte Carlo curves), Fig. 4
//! (trajectory), and error-vs-time plots.
//!
//! Drawn with plotters' bitmap backend and the embedded DejaVu Sans font (no system fonts
//! needed). Files are written atomically (see [`crate::output`]).

use crate::output::{produce_atomic, OutputError};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::path::Path;
use std::sync::Once;

/// Plotting failure.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Drawing failed (message from plotters).
    #[error("{path}: drawing failed: {message}")]
    Draw {
        /// Output file.
        path: String,
        /// What plotters reported.
        message: String,
    },
    /// Nothing to draw.
    #[error("{0}: no finite data to plot")]
    NoData(String),
    /// The values span more than an axis can hold (the padded range overflows f64).
    #[error("{0}: values span [{1:e}, {2:e}], beyond what an axis can show")]
    Range(String, f64, f64),
    /// The file could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

const SIZE: (u32, u32) = (1000, 640);
/// Twelve distinguishable colours (Tableau 10 plus black and teal): a Fig. 2a plot has up to
/// ~11 satellites and the RTCM-style curve, which must not share a colour.
const COLORS: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(0, 0, 0),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 110, 110),
];

/// Colour of the i-th series.
pub fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

fn init_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid by construction; a failure would only mean text is missing.
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

fn draw_err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw { path: path.display().to_string(), message: format!("{e:?}") }
}

/// Draw a figure of `size` pixels into an RGB buffer with `draw`, then write it to `tmp` as
/// a PNG (`path` names the figure in errors). plotters' own file writer (through `image`)
/// chooses each row's filter adaptively, trying all five on every row; here every row takes
/// the Paeth filter (type 4 of ISO/IEC 15948 (PNG) §9.2), with the same fast deflate: the
/// same pixels in other bytes (test `figures_have_the_pixels_of_the_plotters_writer`). On
/// the three figures of a default `dgnss run`: 170 → 139 M instructions, 671 → 690 kB (Sub:
/// 150 M, 1.6 MB; no filter: 3.9 MB).
fn render_png(
    tmp: &Path,
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), PlotError>,
) -> Result<(), PlotError> {
    let mut rgb = vec![0u8; 3 * size.0 as usize * size.1 as usize];
    draw(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area())?;
    let fail = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder.set_filter(png::FilterType::Paeth);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::NonAdaptive);
    let mut writer = encoder.write_header().map_err(|e| fail(&e))?;
    writer.write_image_data(&rgb).map_err(|e| fail(&e))?;
    writer.finish().map_err(|e| fail(&e))?;
    std::fs::write(tmp, &bytes).map_err(|e| fail(&e))
}

/// One curve: points (x, y) and an optional symmetric error bar per point.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// ±bar half-widths, same length as `points` (empty for none).
    pub bars: Vec<f64>,
}

/// An axis range (start, end).
type Range = (f64, f64);

/// A line chart with axis labels (units in the label text) and a legend.
#[derive(Debug, Clone, Default)]
pub struct LineChart {
    /// Title above the plot.
    pub title: String,
    /// X-axis label.
    pub x_label: String,
    /// Y-axis label.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
    /// Horizontal reference lines (value, label), e.g. a 1 m requirement.
    pub h_lines: Vec<(f64, String)>,
    /// Draw points as dots only (scatter) instead of lines.
    pub scatter: bool,
    /// Keep x and y scales equal (trajectory maps).
    pub equal_aspect: bool,
}

/// Padded axis range of the finite `values`. A range whose padded bounds overflow (finite
/// values near ±f64::MAX) is an error: plotters' tick search never ends on an infinite axis.
fn range_of(name: &str, values: impl Iterator<Item = f64>) -> Result<(f64, f64), PlotError> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return Err(PlotError::NoData(name.to_string()));
    }
    if hi - lo < 1e-9 {
        return Ok((lo - 0.5, hi + 0.5));
    }
    let pad = 0.04 * (hi - lo);
    let (a, b) = (lo - pad, hi + pad);
    if !(a.is_finite() && b.is_finite() && (b - a).is_finite()) {
        return Err(PlotError::Range(name.to_string(), lo, hi));
    }
    Ok((a, b))
}

impl LineChart {
    /// Render to a PNG file at `path`.
    pub fn render(&self, path: &Path) -> Result<(), PlotError> {
        init_fonts();
        let (xs, ys) = self.axes(&path.display().to_string())?;
        produce_atomic(path, |tmp| render_png(tmp, path, SIZE, |root| self.draw(root, path, xs, ys)))?
    }

    /// The x and y axis ranges of the figure `name`: the data's, padded, and made equal in
    /// scale for an equal-aspect chart.
    fn axes(&self, name: &str) -> Result<(Range, Range), PlotError> {
        let xs = self.series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let (mut x0, mut x1) = range_of(name, xs)?;
        let ys = self.series.iter().flat_map(|s| {
            s.points.iter().enumerate().flat_map(move |(i, p)| {
                let b = s.bars.get(i).copied().unwrap_or(0.0);
                [p.1 - b, p.1 + b]
            })
        });
        let ys = ys.chain(self.h_lines.iter().map(|h| h.0));
        let (mut y0, mut y1) = range_of(name, ys)?;
        if self.equal_aspect {
            let (w, h) = (x1 - x0, y1 - y0);
            let aspect = SIZE.0 as f64 / SIZE.1 as f64;
            if w / h > aspect {
                let c = 0.5 * (y0 + y1);
                y0 = c - 0.5 * w / aspect;
                y1 = c + 0.5 * w / aspect;
            } else {
                let c = 0.5 * (x0 + x1);
                x0 = c - 0.5 * h * aspect;
                x1 = c + 0.5 * h * aspect;
            }
        }
        Ok(((x0, x1), (y0, y1)))
    }

    /// Draw the chart on `root` with axes `x0..x1`, `y0..y1` (`path` names the figure in
    /// errors).
    fn draw(
        &self,
        root: DrawingArea<BitMapBackend<'_>, Shift>,
        path: &Path,
        (x0, x1): Range,
        (y0, y1): Range,
    ) -> Result<(), PlotError> {
        root.fill(&WHITE).map_err(draw_err(path))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 26))
            .margin(14)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(draw_err(path))?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 18))
            .draw()
            .map_err(draw_err(path))?;
        for (value, label) in &self.h_lines {
            let c = RGBColor(120, 120, 120);
            chart
                .draw_series(LineSeries::new([(x0, *value), (x1, *value)], c.stroke_width(1)))
                .map_err(draw_err(path))?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        }
        for (i, s) in self.series.iter().enumerate() {
            let c = color(i);
            let pts: Vec<(f64, f64)> =
                s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
            let anno = if self.scatter {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 2, c.filled())))
                    .map_err(draw_err(path))?
            } else {
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                    .map_err(draw_err(path))?
            };
            anno.label(s.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
            if !s.bars.is_empty() {
                chart
                    .draw_series(
                        s.points.iter().zip(&s.bars).filter(|(p, b)| p.1.is_finite() && b.is_finite()).map(
                            |(p, b)| ErrorBar::new_vertical(p.0, p.1 - b, p.1, p.1 + b, c.stroke_width(1), 6),
                        ),
                    )
                    .map_err(draw_err(path))?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(draw_err(path))?;
        root.present().map_err(draw_err(path))?;
        Ok(())
    }
}

/// A histogram's bins as [`Histogram::render`] draws them.
#[derive(Debug, Clone)]
struct Bins {
    /// Per panel, the share of its finite values in each bin, %.
    counts: Vec<Vec<f64>>,
    /// Bin width, x units.
    bw: f64,
    /// End of the x axis (the last bin's upper edge).
    x_max: f64,
    /// End of the y axis, %.
    y_max: f64,
    /// Figure height, pixels.
    height: u32,
}

/// Stacked histograms (one panel per series, shared x axis), as the seed's Fig. 1.
#[derive(Debug, Clone, Default)]
pub struct Histogram {
    /// Title above the figure.
    pub title: String,
    /// X-axis label (with unit).
    pub x_label: String,
    /// Bin width in x units.
    pub bin_width: f64,
    /// (panel label, values).
    pub panels: Vec<(String, Vec<f64>)>,
}

impl Histogram {
    /// Render to a PNG file: y axis in % of epochs per bin.
    pub fn render(&self, path: &Path) -> Result<(), PlotError> {
        init_fonts();
        let bins = self.bins(&path.display().to_string())?;
        produce_atomic(path, |tmp| {
            render_png(tmp, path, (SIZE.0, bins.height), |root| self.draw(root, path, &bins))
        })?
    }

    /// The bins of the figure `name`: each panel's share of its finite values per bin, %.
    fn bins(&self, name: &str) -> Result<Bins, PlotError> {
        let (_, x1) = range_of(name, self.panels.iter().flat_map(|p| p.1.iter().copied()))?;
        let bw = if self.bin_width > 0.0 { self.bin_width } else { 0.1 };
        let nbins = ((x1.max(bw) / bw).ceil() as usize).clamp(1, 2000);
        let x_max = nbins as f64 * bw;
        let counts: Vec<Vec<f64>> = self
            .panels
            .iter()
            .map(|(_, v)| {
                let mut c = vec![0.0; nbins];
                let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
                for x in &finite {
                    let b = ((x / bw).floor().max(0.0) as usize).min(nbins - 1);
                    c[b] += 100.0 / finite.len().max(1) as f64;
                }
                c
            })
            .collect();
        let y_max = counts.iter().flatten().copied().fold(0.0, f64::max).max(1.0) * 1.1;
        let height = 120 + 280 * self.panels.len().max(1) as u32;
        Ok(Bins { counts, bw, x_max, y_max, height })
    }

    /// Draw the panels' `bins` on `root` (`path` names the figure in errors).
    fn draw(
        &self,
        root: DrawingArea<BitMapBackend<'_>, Shift>,
        path: &Path,
        bins: &Bins,
    ) -> Result<(), PlotError> {
        let Bins { counts, bw, x_max, y_max, .. } = bins;
        let (bw, x_max, y_max) = (*bw, *x_max, *y_max);
        root.fill(&WHITE).map_err(draw_err(path))?;
        let root = root.titled(&self.title, ("sans-serif", 26)).map_err(draw_err(path))?;
        let areas = root.split_evenly((self.panels.len().max(1), 1));
        for (i, ((label, _), area)) in self.panels.iter().zip(areas.iter()).enumerate() {
            let c = color(i);
            let mut chart = ChartBuilder::on(area)
                .caption(label, ("sans-serif", 20))
                .margin(10)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..x_max, 0.0..y_max)
                .map_err(draw_err(path))?;
            chart
                .configure_mesh()
                .x_desc(&self.x_label)
                .y_desc("epochs per bin, %")
                .label_style(("sans-serif", 15))
                .axis_desc_style(("sans-serif", 16))
                .draw()
                .map_err(draw_err(path))?;
            chart
                .draw_series(counts[i].iter().enumerate().map(|(b, &h)| {
                    let xl = b as f64 * bw;
                    Rectangle::new([(xl, 0.0), (xl + bw, h)], c.mix(0.75).filled())
                }))
                .map_err(draw_err(path))?;
        }
        root.present().map_err(draw_err(path))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The RGB pixels of a PNG file.
    fn pixels(path: &Path) -> (u32, u32, Vec<u8>) {
        let mut reader = png::Decoder::new(std::fs::File::open(path).unwrap()).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.color_type, info.bit_depth), (png::ColorType::Rgb, png::BitDepth::Eight));
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    /// Both figure kinds, drawn as `render` draws them, hold the same pixels as the file
    /// plotters' own bitmap backend writes (through `image`, adaptive filters).
    #[test]
    fn figures_have_the_pixels_of_the_plotters_writer() {
        let dir = std::env::temp_dir().join(format!("dgnss-plot-pixels-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let chart = LineChart {
            title: "error vs time".into(),
            x_label: "time, s".into(),
            y_label: "error, m".into(),
            series: (0..3)
                .map(|k| Series {
                    name: format!("s{k}"),
                    points: (0..500)
                        .map(|i| (i as f64, (0.05 * i as f64 + k as f64).sin() + k as f64))
                        .collect(),
                    bars: if k == 1 { vec![0.2; 500] } else { Vec::new() },
                })
                .collect(),
            h_lines: vec![(1.0, "1 m".into())],
            ..Default::default()
        };
        let (new, old) = (dir.join("line.png"), dir.join("line-plotters.png"));
        chart.render(&new).unwrap();
        let root = BitMapBackend::new(&old, SIZE).into_drawing_area();
        let (xs, ys) = chart.axes("line").unwrap();
        chart.draw(root, &old, xs, ys).unwrap();
        assert_eq!(pixels(&new), pixels(&old), "line chart");

        let h = Histogram {
            title: "h".into(),
            x_label: "horizontal error, m".into(),
            bin_width: 0.1,
            panels: vec![("PVA".into(), vec![0.1, 0.5, 0.7, 0.71]), ("INS".into(), vec![0.2, 0.3])],
        };
        let (new, old) = (dir.join("hist.png"), dir.join("hist-plotters.png"));
        h.render(&new).unwrap();
        let bins = h.bins("hist").unwrap();
        let root = BitMapBackend::new(&old, (SIZE.0, bins.height)).into_drawing_area();
        h.draw(root, &old, &bins).unwrap();
        assert_eq!(pixels(&new), pixels(&old), "histogram");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn renders_png_files() {
        let dir = std::env::temp_dir().join(format!("dgnss-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let chart = LineChart {
            title: "test".into(),
            x_label: "latency, s".into(),
            y_label: "error, m".into(),
            series: vec![Series {
                name: "a".into(),
                points: (0..10).map(|i| (i as f64, (i as f64).sqrt())).collect(),
                bars: vec![0.1; 10],
            }],
            h_lines: vec![(1.0, "1 m".into())],
            ..Default::default()
        };
        let p = dir.join("line.png");
        chart.render(&p).unwrap();
        let h = Histogram {
            title: "h".into(),
            x_label: "horizontal error, m".into(),
            bin_width: 0.1,
            panels: vec![("PVA".into(), vec![0.1, 0.5, 0.7]), ("INS".into(), vec![0.2, 0.3])],
        };
        let q = dir.join("hist.png");
        h.render(&q).unwrap();
        for f in [&p, &q] {
            let bytes = std::fs::read(f).unwrap();
            assert_eq!(&bytes[1..4], b"PNG");
        }
        let empty = LineChart::default().render(&dir.join("empty.png"));
        assert!(matches!(empty, Err(PlotError::NoData(_))));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
