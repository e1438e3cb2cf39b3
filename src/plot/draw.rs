//! Drawing helpers over `plotters`: the compiled-in font, PNG output, panels with a
//! legend column beside the plot area, shading, the time axis and decimation.

use super::{Panel, PlotError};
use crate::time::Tt2000;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;
use std::path::Path;

pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
pub type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
pub type DResult<T> = Result<T, String>;

/// A pixel is a data pixel when its channels spread by at least this much: data
/// are drawn in saturated colours, while background, axes, grid, text and the
/// shading are grey or pale.
pub const DATA_MIN_CHROMA: u8 = 64;

pub fn is_data_pixel(rgb: [u8; 3]) -> bool {
    let (lo, hi) = (
        rgb.iter().copied().min().unwrap_or(0),
        rgb.iter().copied().max().unwrap_or(0),
    );
    hi - lo >= DATA_MIN_CHROMA
}

pub const RED: RGBColor = RGBColor(215, 25, 28);
pub const BLUE: RGBColor = RGBColor(31, 90, 200);
pub const GREEN: RGBColor = RGBColor(0, 140, 60);
pub const ORANGE: RGBColor = RGBColor(235, 120, 0);
pub const PURPLE: RGBColor = RGBColor(130, 50, 180);
pub const GREY: RGBColor = RGBColor(150, 150, 150);
/// Region of interest (chroma 41, below [`DATA_MIN_CHROMA`]).
pub const ROI_SHADE: RGBColor = RGBColor(255, 244, 214);
/// Eclipse branch (dT_S/dt below the threshold).
pub const ECL_SHADE: RGBColor = RGBColor(208, 208, 222);
/// One colour per orbit of a block.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(228, 26, 28),
    RGBColor(55, 126, 184),
    RGBColor(77, 175, 74),
    RGBColor(152, 78, 163),
    RGBColor(255, 127, 0),
    RGBColor(166, 86, 40),
    RGBColor(240, 100, 180),
    RGBColor(0, 165, 165),
];

pub const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES)
            .map_err(|_| "the compiled-in DejaVu Sans font does not parse".to_string())
    })
    .clone()
}

/// Anything displayable into the drawing error text.
pub trait OrDraw<T> {
    fn d(self) -> DResult<T>;
}

impl<T, E: std::fmt::Display> OrDraw<T> for Result<T, E> {
    fn d(self) -> DResult<T> {
        self.map_err(|e| e.to_string())
    }
}

/// PNG bytes of an RGB buffer: 8-bit RGB, or with `palette` 8-bit indexed colour
/// (the 256 most frequent colours, every other pixel mapped to the nearest: plots
/// are mostly a few flat colours, so this costs little and halves the file).
fn encode(rgb: &[u8], w: u32, h: u32, style: PngStyle) -> Result<Vec<u8>, png::EncodingError> {
    let palette = style.palette;
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(if style.fast {
        png::Compression::Fast
    } else {
        png::Compression::Best
    });
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let data: Vec<u8> = if palette {
        let mut count: std::collections::HashMap<[u8; 3], u64> = std::collections::HashMap::new();
        for p in rgb.chunks_exact(3) {
            *count.entry([p[0], p[1], p[2]]).or_default() += 1;
        }
        let mut by: Vec<([u8; 3], u64)> = count.into_iter().collect();
        by.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let pal: Vec<[u8; 3]> = by.iter().take(256).map(|x| x.0).collect();
        let mut index: std::collections::HashMap<[u8; 3], u8> =
            pal.iter().enumerate().map(|(i, c)| (*c, i as u8)).collect();
        let nearest = |c: [u8; 3]| -> u8 {
            let d =
                |q: &[u8; 3]| -> i32 { (0..3).map(|k| (c[k] as i32 - q[k] as i32).pow(2)).sum() };
            (0..pal.len()).min_by_key(|&i| d(&pal[i])).unwrap_or(0) as u8
        };
        let data = rgb
            .chunks_exact(3)
            .map(|p| {
                let c = [p[0], p[1], p[2]];
                *index.entry(c).or_insert_with(|| nearest(c))
            })
            .collect();
        enc.set_color(png::ColorType::Indexed);
        enc.set_palette(pal.concat());
        data
    } else {
        enc.set_color(png::ColorType::Rgb);
        rgb.to_vec()
    };
    let mut wr = enc.write_header()?;
    wr.write_image_data(&data)?;
    wr.finish()?;
    Ok(out)
}

/// How a figure's PNG is written.
#[derive(Clone, Copy, Debug)]
pub struct PngStyle {
    /// Indexed colour ([`encode`]).
    pub palette: bool,
    /// Fast deflate instead of the best (a run report's figures: about 40 % larger
    /// files, a third of the time).
    pub fast: bool,
}

/// Draw a figure of `size` into `path` (PNG, see [`encode`]) with `f`.
pub fn render(
    path: &Path,
    size: (u32, u32),
    style: PngStyle,
    f: impl FnOnce(&Area) -> DResult<Vec<Panel>>,
) -> Result<Vec<Panel>, PlotError> {
    let name = path.display().to_string();
    let de = |detail: String| PlotError::Draw {
        figure: name.clone(),
        detail,
    };
    register_font().map_err(de)?;
    let (w, h) = size;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    let panels = {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).d().map_err(de)?;
        let p = f(&root).map_err(de)?;
        root.present().d().map_err(de)?;
        p
    };
    let png_bytes = encode(&buf, w, h, style).map_err(|e| PlotError::Png {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    crate::io::atomic::write_bytes(path, &png_bytes)?;
    Ok(panels)
}

/// The title block (two lines) and the area below it.
pub fn titled<'a>(root: &Area<'a>, line1: &str, line2: &str) -> DResult<Area<'a>> {
    let (top, rest) = root.split_vertically(62);
    let w = top.dim_in_pixel().0 as i32;
    let s1 = TextStyle::from((FONT, 22).into_font()).color(&BLACK).pos(
        plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Top,
        ),
    );
    let s2 = TextStyle::from((FONT, 15).into_font())
        .color(&RGBColor(60, 60, 60))
        .pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Top,
        ));
    top.draw(&Text::new(line1.to_string(), (w / 2, 8), s1))
        .d()?;
    top.draw(&Text::new(line2.to_string(), (w / 2, 38), s2))
        .d()?;
    Ok(rest)
}

/// A legend entry's sample.
#[derive(Clone, Copy, Debug)]
pub enum Swatch {
    Line(RGBColor),
    Thick(RGBColor),
    Dot(RGBColor),
    Ring(RGBColor),
    Box(RGBColor),
    Tick(RGBColor),
}

/// Width of the legend column beside each panel.
pub const LEGEND_W: u32 = 270;

/// Split a panel area into the chart and its legend column.
pub fn split_legend<'a>(area: &Area<'a>, legend_w: u32) -> (Area<'a>, Area<'a>) {
    let w = area.dim_in_pixel().0;
    area.split_horizontally(w.saturating_sub(legend_w))
}

/// Legend entries stacked from the top of `area` (outside the plot area, so they
/// never hide data nor count as data).
pub fn legend(area: &Area, entries: &[(Swatch, String)]) -> DResult<()> {
    let style = TextStyle::from((FONT, 14).into_font()).color(&BLACK);
    for (i, (sw, label)) in entries.iter().enumerate() {
        let y = 22 + 21 * i as i32;
        let (x0, x1) = (6, 36);
        match *sw {
            Swatch::Line(c) => area
                .draw(&PathElement::new(vec![(x0, y), (x1, y)], c.stroke_width(2)))
                .d()?,
            Swatch::Thick(c) => area
                .draw(&PathElement::new(vec![(x0, y), (x1, y)], c.stroke_width(4)))
                .d()?,
            Swatch::Dot(c) => area.draw(&Circle::new((21, y), 4, c.filled())).d()?,
            Swatch::Ring(c) => area.draw(&Circle::new((21, y), 4, c.stroke_width(1))).d()?,
            Swatch::Box(c) => area
                .draw(&Rectangle::new(
                    [(x0, y - 7), (x1, y + 7)],
                    ShapeStyle::from(&c).filled(),
                ))
                .d()?,
            Swatch::Tick(c) => area
                .draw(&PathElement::new(
                    vec![(21, y - 7), (21, y + 7)],
                    c.stroke_width(2),
                ))
                .d()?,
        }
        area.draw(&Text::new(label.clone(), (x1 + 8, y - 8), style.clone()))
            .d()?;
    }
    Ok(())
}

/// A linear chart on `area`; the mesh comes later ([`mesh`]) so that shading can go
/// beneath it.
pub fn chart<'a, 'b>(
    area: &'a Area<'b>,
    caption: &str,
    x: Range<f64>,
    y: Range<f64>,
) -> DResult<Chart<'a, 'b>> {
    // A degenerate or non-finite range (no data) becomes a unit one: plotters needs
    // a proper range, and the caller's panel then shows nothing.
    let fix = |r: Range<f64>| {
        if r.start.is_finite() && r.end.is_finite() && r.end > r.start {
            r
        } else if r.start.is_finite() {
            r.start - 0.5..r.start + 0.5
        } else {
            0.0..1.0
        }
    };
    let (x, y) = (fix(x), fix(y));
    ChartBuilder::on(area)
        .caption(caption, (FONT, 17))
        .margin(6)
        .margin_right(14)
        .x_label_area_size(44)
        .y_label_area_size(84)
        .build_cartesian_2d(x, y)
        .d()
}

/// Grid, axes, tick labels and axis titles.
pub fn mesh(
    c: &mut Chart,
    xdesc: &str,
    ydesc: &str,
    xfmt: &dyn Fn(&f64) -> String,
    yfmt: &dyn Fn(&f64) -> String,
) -> DResult<()> {
    let w = c.plotting_area().dim_in_pixel().0;
    c.configure_mesh()
        .x_desc(xdesc)
        .y_desc(ydesc)
        .x_label_formatter(xfmt)
        .y_label_formatter(yfmt)
        .x_labels((w / 75).clamp(2, 12) as usize)
        .y_labels(6)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(212, 212, 212))
        .draw()
        .d()
}

/// Plain number tick labels with `digits` decimals.
pub fn num(digits: usize) -> impl Fn(&f64) -> String {
    move |v: &f64| format!("{v:.digits$}")
}

/// Vertical bands over the whole y range.
/// The frame of the time panels of a figure: the time axis, its range and the
/// spans shaded behind the data (ROI, eclipse).
pub struct TimePanels<'x> {
    pub ax: &'x TimeAxis,
    pub x: Range<f64>,
    pub roi: &'x [(f64, f64)],
    pub ecl: &'x [(f64, f64)],
}

impl TimePanels<'_> {
    /// One panel: the chart, the ROI and eclipse shading, and the mesh with the
    /// time axis below and `ydesc` to the left.
    pub fn panel<'a, 'b>(
        &self,
        area: &'a Area<'b>,
        caption: &str,
        y: Range<f64>,
        ydesc: &str,
        yfmt: &dyn Fn(&f64) -> String,
    ) -> DResult<Chart<'a, 'b>> {
        let mut c = chart(area, caption, self.x.clone(), y)?;
        shade(&mut c, self.roi, ROI_SHADE)?;
        shade(&mut c, self.ecl, ECL_SHADE)?;
        mesh(&mut c, &self.ax.desc(), ydesc, &|x| self.ax.label(*x), yfmt)?;
        Ok(c)
    }
}

pub fn shade(c: &mut Chart, spans: &[(f64, f64)], color: RGBColor) -> DResult<()> {
    let y0 = c.y_range().start;
    span_bars(c, spans, y0, color)
}

/// Rectangles over the spans (cut to the x range) from `y0` to the top of the plot area.
fn span_bars(c: &mut Chart, spans: &[(f64, f64)], y0: f64, color: RGBColor) -> DResult<()> {
    let xr = c.x_range();
    let top = c.y_range().end;
    c.draw_series(
        spans
            .iter()
            .filter(|s| s.1 > xr.start && s.0 < xr.end)
            .map(|&(a, b)| {
                Rectangle::new(
                    [(a.max(xr.start), y0), (b.min(xr.end), top)],
                    color.filled(),
                )
            }),
    )
    .d()?;
    Ok(())
}

/// Umbra (simulator truth) colour: dark grey bars along the top of a panel.
pub const UMBRA: RGBColor = RGBColor(80, 80, 80);

/// Bars along the top 4 % of the plot area over the spans.
pub fn top_bars(c: &mut Chart, spans: &[(f64, f64)]) -> DResult<()> {
    let yr = c.y_range();
    span_bars(c, spans, yr.end - 0.04 * (yr.end - yr.start), UMBRA)
}

/// Dots of radius `r`, those outside the chart's ranges left out.
pub fn dots(c: &mut Chart, pts: &[(f64, f64)], r: i32, style: ShapeStyle) -> DResult<()> {
    let (xr, yr) = (c.x_range(), c.y_range());
    c.draw_series(
        pts.iter()
            .filter(|p| xr.contains(&p.0) && yr.contains(&p.1))
            .map(|&p| Circle::new(p, r, style)),
    )
    .d()?;
    Ok(())
}

/// The part of segment p–q inside the rectangle (Liang–Barsky), if any.
fn clip(
    p: (f64, f64),
    q: (f64, f64),
    xr: &Range<f64>,
    yr: &Range<f64>,
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (den, num) in [
        (-dx, p.0 - xr.start),
        (dx, xr.end - p.0),
        (-dy, p.1 - yr.start),
        (dy, yr.end - p.1),
    ] {
        if den == 0.0 {
            if num < 0.0 {
                return None;
            }
        } else {
            let r = num / den;
            if den < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then_some((
        (p.0 + t0 * dx, p.1 + t0 * dy),
        (p.0 + t1 * dx, p.1 + t1 * dy),
    ))
}

/// A polyline, broken at NaN values and where consecutive x differ by more than
/// `max_dx`, clipped to the chart's ranges.
pub fn line(c: &mut Chart, pts: &[(f64, f64)], max_dx: f64, style: ShapeStyle) -> DResult<()> {
    let (xr, yr) = (c.x_range(), c.y_range());
    let mut polys: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let ok = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    for w in pts.windows(2) {
        let (p, q) = (w[0], w[1]);
        let seg = if ok(&p) && ok(&q) && q.0 - p.0 <= max_dx {
            clip(p, q, &xr, &yr)
        } else {
            None
        };
        match seg {
            Some((a, b)) => {
                if cur.last() != Some(&a) {
                    if cur.len() >= 2 {
                        polys.push(std::mem::take(&mut cur));
                    }
                    cur.clear();
                    cur.push(a);
                }
                cur.push(b);
            }
            None => {
                if cur.len() >= 2 {
                    polys.push(std::mem::take(&mut cur));
                }
                cur.clear();
            }
        }
    }
    if cur.len() >= 2 {
        polys.push(cur);
    }
    c.draw_series(polys.into_iter().map(|p| PathElement::new(p, style)))
        .d()?;
    Ok(())
}

/// A centred note inside the plot area.
pub fn note(c: &Chart, text: &str) -> DResult<()> {
    let area = c.plotting_area().strip_coord_spec();
    let style = TextStyle::from((FONT, 18).into_font())
        .color(&RGBColor(70, 70, 70))
        .pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Center,
        ));
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        text.to_string(),
        (w as i32 / 2, h as i32 / 2),
        style,
    ))
    .d()
}

/// The panel record of a chart's plot area.
pub fn panel(c: &Chart, label: &str, empty: bool) -> Panel {
    let (x, y) = c.plotting_area().get_pixel_range();
    Panel {
        label: label.to_string(),
        x,
        y,
        empty,
    }
}

/// Time since midnight UTC of the first day shown, in days over three days or
/// more (ticks at dates), in hours below (ticks at round hours).
#[derive(Clone, Copy, Debug)]
pub struct TimeAxis {
    pub t0: i64,
    dates: bool,
    unit_ns: f64,
}

impl TimeAxis {
    /// The axis of [t, t_end).
    pub fn starting(t: i64, t_end: i64) -> Self {
        let t0 = Tt2000(t)
            .utc_date()
            .ok()
            .and_then(|d| Tt2000::from_date(d).ok())
            .map_or(t, |x| x.0);
        let dates = (t_end - t) as f64 >= 3.0 * 86_400e9;
        TimeAxis {
            t0,
            dates,
            unit_ns: if dates { 86_400e9 } else { 3_600e9 },
        }
    }
    pub fn x(&self, t: i64) -> f64 {
        (t - self.t0) as f64 / self.unit_ns
    }
    /// The axis length of `ns` nanoseconds.
    pub fn dx(&self, ns: f64) -> f64 {
        ns / self.unit_ns
    }
    /// `MM-DD HH:MM` at x; in date mode `MM-DD` at midnight and `HH:MM` between.
    pub fn label(&self, x: f64) -> String {
        let t = Tt2000(self.t0 + (x * self.unit_ns).round() as i64);
        let Ok(u) = t.to_utc() else {
            return format!("{x:.2}");
        };
        let midnight = u.format("%H:%M:%S").to_string() == "00:00:00";
        let f = match (self.dates, midnight) {
            (true, true) => "%m-%d",
            (true, false) => "%H:%M",
            _ => "%m-%d %H:%M",
        };
        u.format(f).to_string()
    }
    /// `MM-DD HH:MM` at t, whatever the tick format.
    pub fn stamp(&self, t: i64) -> String {
        Tt2000(t)
            .to_utc()
            .map(|u| u.format("%m-%d %H:%M").to_string())
            .unwrap_or_default()
    }
    /// The axis title.
    pub fn desc(&self) -> String {
        let d = Tt2000(self.t0)
            .to_utc()
            .map(|u| u.format("%Y").to_string())
            .unwrap_or_default();
        if self.dates {
            format!("time (UTC, {d}, MM-DD at 00:00, HH:MM between)")
        } else {
            format!("time (UTC, {d}, MM-DD HH:MM)")
        }
    }
}

/// Min and max of y in each of `n` columns of [x0, x1): a line plot of many samples
/// drawn as one vertical stroke per column.
pub fn minmax_columns(pts: &[(f64, f64)], x0: f64, x1: f64, n: usize) -> Vec<(f64, f64, f64)> {
    let n = n.max(1);
    let mut lo = vec![f64::INFINITY; n];
    let mut hi = vec![f64::NEG_INFINITY; n];
    for &(x, y) in pts {
        if !(x >= x0 && x < x1 && y.is_finite()) {
            continue;
        }
        let k = (((x - x0) / (x1 - x0)) * n as f64) as usize;
        let k = k.min(n - 1);
        lo[k] = lo[k].min(y);
        hi[k] = hi[k].max(y);
    }
    (0..n)
        .filter(|&k| lo[k].is_finite())
        .map(|k| (x0 + (k as f64 + 0.5) / n as f64 * (x1 - x0), lo[k], hi[k]))
        .collect()
}

/// The p and 1−p quantiles of the finite values, widened by `pad` of their spread
/// (at least `min_span`); (−1, 1) when there are none.
pub fn robust_range(v: impl Iterator<Item = f64>, p: f64, pad: f64, min_span: f64) -> (f64, f64) {
    let mut v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (-1.0, 1.0);
    }
    v.sort_by(f64::total_cmp);
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    let (mut a, mut b) = (q(p), q(1.0 - p));
    let mid = 0.5 * (a + b);
    if b - a < min_span {
        a = mid - 0.5 * min_span;
        b = mid + 0.5 * min_span;
    }
    let s = b - a;
    (a - pad * s, b + pad * s)
}
