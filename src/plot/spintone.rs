//! Spin-tone figure: amplitude spectrum of the despun (DMPA) spin-plane field about
//! the spin frequency, L2pre against L2, and against the simulator truth where given.

use super::data::DayField;
use super::data::{self, InstData};
use super::draw::*;
use super::{Figure, Kind, Panel, PlotError, PlotRequest};
use crate::io::truth::TruthDay;
use crate::products::Level;
use crate::time::Tt2000;
use plotters::prelude::{Color, PathElement};
use rustfft::{num_complex::Complex, FftPlanner};

/// Length of one spectral block, s (about 90 spins).
const BLOCK_S: f64 = 1800.0;

/// The series whose spectra are averaged.
const SERIES: [&str; 4] = ["L2pre", "L2", "L2pre − truth", "L2 − truth"];

/// Σ over blocks of the squared one-sided amplitude per bin, per series and axis.
struct Acc {
    n: usize,
    dt: f64,
    sum: [[Vec<f64>; 2]; 4],
    blocks: [usize; 4],
    fft: std::sync::Arc<dyn rustfft::Fft<f64>>,
    window: Vec<f64>,
}

impl Acc {
    fn new(n: usize, dt: f64) -> Self {
        let window: Vec<f64> = (0..n)
            .map(|k| 0.5 - 0.5 * (std::f64::consts::TAU * k as f64 / n as f64).cos())
            .collect();
        Acc {
            n,
            dt,
            sum: Default::default(),
            blocks: [0; 4],
            fft: FftPlanner::new().plan_fft_forward(n),
            window,
        }
    }

    /// Add one block of series `s`, axis `axis` (mean and linear trend removed).
    fn add(&mut self, s: usize, axis: usize, y: &[f64]) {
        let n = self.n;
        let xm = (n as f64 - 1.0) / 2.0;
        let ym = y.iter().sum::<f64>() / n as f64;
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for (k, v) in y.iter().enumerate() {
            let x = k as f64 - xm;
            sxy += x * (v - ym);
            sxx += x * x;
        }
        let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        let mut buf: Vec<Complex<f64>> = y
            .iter()
            .enumerate()
            .map(|(k, v)| Complex::new((v - ym - slope * (k as f64 - xm)) * self.window[k], 0.0))
            .collect();
        self.fft.process(&mut buf);
        let wsum: f64 = self.window.iter().sum();
        let acc = &mut self.sum[s][axis];
        if acc.is_empty() {
            *acc = vec![0.0; n / 2 + 1];
        }
        for (k, a) in acc.iter_mut().enumerate() {
            let amp = 2.0 * buf[k].norm() / wsum;
            *a += amp * amp;
        }
        if axis == 1 {
            self.blocks[s] += 1;
        }
    }

    /// RMS amplitude (pT) per bin of series `s` between f_lo and f_hi (Hz).
    fn spectrum(&self, s: usize, axis: usize, f_lo: f64, f_hi: f64) -> Vec<(f64, f64)> {
        let nb = self.blocks[s].max(1) as f64;
        let df = 1.0 / (self.n as f64 * self.dt);
        self.sum[s][axis]
            .iter()
            .enumerate()
            .map(|(k, a)| (k as f64 * df, (a / nb).sqrt() * 1e3))
            .filter(|p| p.0 >= f_lo && p.0 <= f_hi && p.1 > 0.0)
            .collect()
    }
}

/// Median spin period from the L1 sun pulses of the days in [t0, t1), s.
fn spin_period(d: &InstData, t0: i64, t1: i64) -> Option<f64> {
    let (a, b) = (Tt2000(t0).utc_date().ok()?, Tt2000(t1).utc_date().ok()?);
    let mut p = Vec::new();
    for f in d.days.range(a..=b).map(|x| x.1) {
        if let Ok(s) = crate::l1::read_sun(&f.path) {
            p.extend(
                s.windows(2)
                    .map(|w| (w[1] - w[0]) as f64 * 1e-9)
                    .filter(|&x| x > 5.0 && x < 60.0),
            );
        }
    }
    if p.is_empty() {
        return None;
    }
    p.sort_by(f64::total_cmp);
    Some(p[p.len() / 2])
}

/// The spectra of the span, and what the products held.
struct Spectra {
    acc: Option<Acc>,
    /// Table versions of the L2pre and the L2.
    versions: [Option<String>; 2],
    have_l2: bool,
    have_truth: bool,
}

pub fn spintone(req: &PlotRequest, d: &InstData) -> Result<Figure, PlotError> {
    let kind = Kind::Spintone;
    let orbits = d.orbit_numbers(req.orbits.as_deref())?;
    let (t0, t1) = d.span_of(&orbits);
    let period = spin_period(d, t0, t1)
        .ok_or_else(|| PlotError::NoData("no sun pulses in the span".into()))?;
    let fs = 1.0 / period;
    let mut notes = d.notes.clone();
    let Spectra {
        acc,
        versions,
        have_l2,
        have_truth,
    } = spectra(req, d, (t0, t1))?;
    let acc = acc.ok_or_else(|| {
        PlotError::NoData(format!(
            "{} {}: no {BLOCK_S:.0}-s block of good low-range ROI samples in the L2pre products",
            d.sc, d.inst
        ))
    })?;
    if !have_l2 {
        notes.push(format!(
            "{} {}: no L2 made from this instrument",
            d.sc, d.inst
        ));
    }
    let (f_lo, f_hi) = (0.3 * fs, 2.3 * fs);
    let path = req.out_dir.join(format!(
        "{}_{}_spintone_orbits{}-{}.png",
        d.sc,
        d.inst,
        orbits.first().copied().unwrap_or(0),
        orbits.last().copied().unwrap_or(0)
    ));
    let v = |x: &Option<String>| x.as_ref().map_or("–".to_string(), |v| format!("v{v}"));
    let line1 = format!(
        "{} {} — spin tone of the despun field (DMPA), orbits {}–{}",
        d.sc,
        d.inst,
        orbits.first().copied().unwrap_or(0),
        orbits.last().copied().unwrap_or(0)
    );
    let line2 = format!(
        "L2pre table {}, L2 table {}; {} blocks of {:.0} min in the ROI, low range, unflagged; f_s = {:.2} mHz (spin {:.2} s); Hann window",
        v(&versions[0]),
        v(&versions[1]),
        acc.blocks[0],
        BLOCK_S / 60.0,
        fs * 1e3,
        period
    );
    let panels = render(&path, kind.size(), req.png_style(), |root| {
        let body = titled(root, &line1, &line2)?;
        let areas = body.split_evenly((2, 1));
        let mut panels = Vec::new();
        for (axis, area) in areas.iter().enumerate() {
            panels.push(axis_panel(area, axis, &acc, fs, (f_lo, f_hi))?);
        }
        Ok(panels)
    })?;
    if req.truth.is_some() && !have_truth {
        notes.push("no truth file matches the products' samples".into());
    }
    Ok(super::kinds::figure(kind, path, panels, notes))
}

/// The averaged spectra of every day's L2pre (and L2 and truth where they match it
/// sample for sample) in [t0, t1).
fn spectra(req: &PlotRequest, d: &InstData, (t0, t1): (i64, i64)) -> Result<Spectra, PlotError> {
    let pre_files = data::product_files(req.products, d.sc, d.inst.as_str(), Level::L2pre);
    let l2_files = data::product_files(req.products, d.sc, "fgm", Level::L2);
    let mut versions: [Option<String>; 2] = [None, None];
    let mut acc: Option<Acc> = None;
    let mut have_l2 = false;
    let mut have_truth = false;
    let tag = format!("{}_{}_", d.sc, d.inst);
    for (date, pre_path) in &pre_files {
        let (Ok(a), Some(Ok(b))) = (
            Tt2000::from_date(*date),
            date.succ_opt().map(Tt2000::from_date),
        ) else {
            continue;
        };
        if b.0 <= t0 || a.0 >= t1 {
            continue;
        }
        let pre = data::read_field(pre_path, &format!("{}_{}", d.sc, d.inst), "l2pre")?;
        versions[0] = versions[0].take().or(pre.table_version.clone());
        // L2 only where it was made from this instrument, sample for sample.
        let l2 = match l2_files.iter().find(|(x, _)| x == date) {
            Some((_, p)) => {
                let f = data::read_field(p, &format!("{}_fgm", d.sc), "l2")?;
                (f.inputs.iter().any(|i| i.contains(&tag)) && f.epoch == pre.epoch).then_some(f)
            }
            None => None,
        };
        if let Some(f) = &l2 {
            versions[1] = versions[1].take().or(f.table_version.clone());
            have_l2 = true;
        }
        let truth = req
            .truth
            .and_then(|r| data::truth_day(r, d.sc, d.inst, *date))
            .filter(|t| t.epoch == pre.epoch && t.b_dmpa.len() == t.epoch.len());
        have_truth |= truth.is_some();
        let ep = &pre.epoch;
        let good = |k: usize| -> bool {
            let t = ep[k];
            let ok_pre = pre.flag[k] == 0
                && pre.hirange[k] == 0
                && pre.b_dmpa[k][0].is_finite()
                && pre.b_dmpa[k][0].abs() < 1e5
                && pre.b_dmpa[k][1].abs() < 1e5;
            let ok_l2 = l2.as_ref().is_none_or(|f| {
                f.flag[k] == 0 && f.b_dmpa[k][0].abs() < 1e5 && f.b_dmpa[k][1].abs() < 1e5
            });
            ok_pre && ok_l2 && t >= t0 && t < t1 && d.roi.iter().any(|s| t >= s.0 && t < s.1)
        };
        add_blocks(&mut acc, &pre, l2.as_ref(), truth.as_ref(), &good);
    }
    Ok(Spectra {
        acc,
        versions,
        have_l2,
        have_truth,
    })
}

/// Adds the blocks of `BLOCK_S` of consecutive good samples at one cadence of one
/// day: L2pre, L2, and each against the truth.
fn add_blocks(
    acc: &mut Option<Acc>,
    pre: &DayField,
    l2: Option<&DayField>,
    truth: Option<&TruthDay>,
    good: &dyn Fn(usize) -> bool,
) {
    let ep = &pre.epoch;
    // Blocks of BLOCK_S of consecutive good samples at one cadence.
    let need = (BLOCK_S * 1e9) as i64;
    let mut s = 0usize;
    let mut k = 0usize;
    while k < ep.len() {
        let cad_ok = k == s
            || k == s + 1
            || (ep[k] - ep[k - 1] - (ep[s + 1] - ep[s])).abs() * 100 <= ep[s + 1] - ep[s];
        if !good(k) {
            s = k + 1;
            k += 1;
            continue;
        }
        if !cad_ok {
            s = k - 1;
            continue;
        }
        if ep[k] - ep[s] + (ep[s + 1] - ep[s]) >= need && k > s {
            let n = k + 1 - s;
            let dt = (ep[s + 1] - ep[s]) as f64 * 1e-9;
            let a = acc.get_or_insert_with(|| Acc::new(n, dt));
            if a.n == n && (a.dt - dt).abs() < 1e-6 * dt {
                for axis in 0..2 {
                    let y: Vec<f64> = (s..=k).map(|i| pre.b_dmpa[i][axis] as f64).collect();
                    a.add(0, axis, &y);
                    if let Some(f) = l2 {
                        let y: Vec<f64> = (s..=k).map(|i| f.b_dmpa[i][axis] as f64).collect();
                        a.add(1, axis, &y);
                    }
                    if let Some(t) = truth {
                        let y: Vec<f64> = (s..=k)
                            .map(|i| pre.b_dmpa[i][axis] as f64 - t.b_dmpa[i][axis] as f64)
                            .collect();
                        a.add(2, axis, &y);
                        if let Some(f) = l2 {
                            let y: Vec<f64> = (s..=k)
                                .map(|i| f.b_dmpa[i][axis] as f64 - t.b_dmpa[i][axis] as f64)
                                .collect();
                            a.add(3, axis, &y);
                        }
                    }
                }
            }
            s = k + 1;
        }
        k += 1;
    }
}

/// The spectra of one DMPA axis about f_s, with f_s and 2 f_s marked.
fn axis_panel(
    area: &Area,
    axis: usize,
    acc: &Acc,
    fs: f64,
    (f_lo, f_hi): (f64, f64),
) -> DResult<Panel> {
    let colours = [BLUE, RED, PURPLE, ORANGE];
    let (ca, la) = split_legend(area, LEGEND_W + 40);
    let specs: Vec<(usize, Vec<(f64, f64)>)> = (0..4)
        .filter(|&s| acc.blocks[s] > 0)
        .map(|s| (s, acc.spectrum(s, axis, f_lo, f_hi)))
        .collect();
    let ylog = |v: f64| v.max(1e-3).log10();
    let (lo, hi) = robust_range(
        specs.iter().flat_map(|s| s.1.iter().map(|p| ylog(p.1))),
        0.0,
        0.05,
        1.0,
    );
    // The amplitude at the bin nearest f_s, per series.
    let at_fs: Vec<String> = specs
        .iter()
        .filter_map(|(s, sp)| {
            let p = sp
                .iter()
                .min_by(|a, b| (a.0 - fs).abs().total_cmp(&(b.0 - fs).abs()))?;
            Some(format!("{} {:.1}", SERIES[*s], p.1))
        })
        .collect();
    let cap = format!(
        "DMPA B{}: amplitude at f_s (pT): {}",
        ["x", "y"][axis],
        at_fs.join(", ")
    );
    let mut c = chart(&ca, &cap, f_lo * 1e3..f_hi * 1e3, lo..hi)?;
    mesh(
        &mut c,
        "frequency (mHz)",
        "amplitude (pT, log scale)",
        &num(0),
        &|v| {
            let a = 10f64.powf(*v);
            if a >= 10.0 {
                format!("{a:.0}")
            } else if a >= 1.0 {
                format!("{a:.1}")
            } else {
                format!("{a:.2}")
            }
        },
    )?;
    for m in [1.0, 2.0] {
        c.draw_series(std::iter::once(PathElement::new(
            vec![(m * fs * 1e3, lo), (m * fs * 1e3, hi)],
            GREY.stroke_width(1),
        )))
        .d()?;
    }
    for (s, sp) in &specs {
        let p: Vec<(f64, f64)> = sp.iter().map(|p| (p.0 * 1e3, ylog(p.1))).collect();
        // L2pre wider beneath L2, so both show where they coincide.
        let w = if s % 2 == 0 { 5 } else { 2 };
        line(&mut c, &p, f64::INFINITY, colours[*s].stroke_width(w))?;
    }
    let p = panel(&c, &cap, false);
    let mut lg: Vec<(Swatch, String)> = specs
        .iter()
        .map(|(s, _)| (Swatch::Line(colours[*s]), SERIES[*s].to_string()))
        .collect();
    lg.push((Swatch::Line(GREY), "f_s and 2 f_s".into()));
    legend(&la, &lg)?;
    Ok(p)
}
