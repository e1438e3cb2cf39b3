//! Accuracy of the final tables and of L2 against the simulator's truth on a simulated
//! week, for every instrument (`make accuracy`; not a test).
//!
//! `accuracy_week PHASE DAYS RATE_SLOW RATE_FAST OUTDIR [REALISM]`, e.g.
//! `1x 7 1 2 build/acc hard`. Per instrument: the final table − true O1, O2 at every
//! low-range sample (both components) in the sunlit ROI (rms, p99, max), in the 30 min
//! after each eclipse exit and the 30 min around each entry (the worst edge), inside
//! the eclipses; rows per orbit of the table beside the rows the true offsets need at
//! the same tolerance (breaks at the true jumps); the largest spin-tone amplitude of
//! L2 − true field (DMPA x, y) over the ROI hours; the jumps found; the eclipse edges
//! from the ephemeris against the simulator's. The goals of issue 18 are checked at the
//! end. ACC_REUSE=1 keeps an existing simulation; ACC_ONLY=mms3:dfg picks instruments;
//! ACC_TEMPMODEL (JSON) sets temperature-model parameters, ACC_SIGMA (JSON) the
//! storage of the table's σ (`compress.sigma`). Diagnostics of the rows:
//! ACC_ROWS=1 prints rows per orbit (table/truth), ACC_ROWS=ORBIT also that orbit's row
//! times, with ACC_DUMP=1 its rows and the table − truth every 10 min; ACC_SEAMS=1
//! prints how the blocks meet and the rows near each block edge.

use chrono::NaiveDate;
use fgmcal::io::dataset::{read_nc, Format, PData};
use fgmcal::l1::Archive;
use fgmcal::pipeline::offsets_instrument::run_offsets;
use fgmcal::pipeline::products_instrument::{run_products, LevelJob};
use fgmcal::pipeline::tables::run_tables;
use fgmcal::pipeline::{Config, InstrumentJob};
use fgmcal::products::Level;
use fgmcal::sim::score::{rms, Coverage, EdgeScore, COVERAGE_CLASSES};
use fgmcal::sim::{read_events, read_truth_day, simulate, Phase, Realism, SimConfig};
use fgmcal::table::compress::{compress, CompressConfig, Compressor, Knot, Pin};
use fgmcal::table::TableEval;
use fgmcal::time::Tt2000;
use fgmcal::types::FieldRange;
use std::path::{Path, PathBuf};

const MIN: i64 = 60_000_000_000;
const HOUR: i64 = 60 * MIN;

fn pct(x: &[f64], p: f64) -> f64 {
    let mut v: Vec<f64> = x.iter().map(|e| e.abs()).collect();
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(((v.len().max(1) - 1) as f64 * p) as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

fn walk(d: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir(d) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                v.extend(walk(&p, ext));
            } else if p.extension().is_some_and(|e| e == ext) {
                v.push(p);
            }
        }
    }
    v.sort();
    v
}

/// One instrument's figures (nT, rows per orbit).
#[derive(Default, serde::Serialize)]
struct Figures {
    instrument: String,
    sunlit_rms: f64,
    sunlit_p99: f64,
    sunlit_max: f64,
    /// Worst rms over the 30 min after one exit / the 30 min around one entry.
    after_exit_rms: f64,
    around_entry_rms: f64,
    eclipse_rms: f64,
    rows_per_orbit: f64,
    rows_max: usize,
    truth_rows_per_orbit: f64,
    /// The true offsets compressed in the table's blocks, each alone and pinned to
    /// the true value at its edges, as the stored table must be.
    truth_block_rows_per_orbit: f64,
    l2_tone_max: f64,
    /// The largest hourly L2 − truth line at f_s in DMPA z and at 2 f_s in x, y.
    l2_tone_z_max: f64,
    l2_tone2_max: f64,
    jumps_found: usize,
    jumps_true: usize,
    jump_dt_max_s: f64,
    edge_dt_max_s: f64,
    eclipses: usize,
    /// Fraction of low-range values with |table − truth| ≤ 2σ per class
    /// ([`COVERAGE_CLASSES`]; NaN: no value in the class).
    coverage: Vec<f64>,
    /// The largest mean |error|/σ over 30 min.
    worst_30min_sigma: f64,
    /// Fraction of L2 samples with flag bit 12 (σ above the threshold).
    l2_flagged_uncertain: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // RUST_LOG=fgmcal=debug shows, e.g., each jump placement's search.
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let a: Vec<String> = std::env::args().collect();
    let phase: Phase = a.get(1).map_or("1x", |s| s.as_str()).parse()?;
    let days: u32 = a.get(2).map_or(Ok(7), |s| s.parse())?;
    let slow: f64 = a.get(3).map_or(Ok(1.0), |s| s.parse())?;
    let fast: f64 = a.get(4).map_or(Ok(2.0), |s| s.parse())?;
    let dir = PathBuf::from(a.get(5).map_or("build/accuracy", |s| s.as_str()));
    let realism: Realism = a.get(6).map_or("hard", |s| s.as_str()).parse()?;
    let reuse = std::env::var("ACC_REUSE").is_ok() && dir.join("sim/l1").is_dir();
    let only = std::env::var("ACC_ONLY").ok();
    if !reuse {
        let _ = std::fs::remove_dir_all(&dir);
    }
    let mut sc = SimConfig::new(
        dir.join("sim"),
        phase,
        match std::env::var("ACC_START") {
            Ok(d) => NaiveDate::parse_from_str(&d, "%Y-%m-%d")?,
            Err(_) => NaiveDate::from_ymd_opt(2016, 7, 1).ok_or("date")?,
        },
        days,
    );
    sc.rate_slow = slow;
    sc.rate_fast = fast;
    sc.realism = realism;
    let t = std::time::Instant::now();
    if !reuse {
        simulate(&sc, &|_, _| {})?;
    }
    println!(
        "simulated {phase} {days} days at {slow}/{fast} S/s, realism {realism}, all 8 instruments, in {:.0} s",
        t.elapsed().as_secs_f64()
    );
    let archive = Archive::scan(&dir.join("sim/l1"))?;
    let mut cfg = Config::default();
    cfg.products.formats = vec![Format::Nc];
    // ACC_TEMPMODEL='{"cooling_hinges_degc_s": []}' changes temperature-model parameters.
    if let Ok(j) = std::env::var("ACC_TEMPMODEL") {
        cfg.tempmodel = serde_json::from_str(&j)?;
    }
    // ACC_SPINCAL='{"enabled": false}' changes the in-flight calibration.
    if let Ok(j) = std::env::var("ACC_SPINCAL") {
        cfg.spincal = serde_json::from_str(&j)?;
    }
    // ACC_SIGMA='{"rel": 1.0}' changes how the table's σ is stored (compress.sigma).
    if let Ok(j) = std::env::var("ACC_SIGMA") {
        cfg.compress.sigma = serde_json::from_str(&j)?;
    }
    let mut all: Vec<Figures> = Vec::new();
    for (&(s, i), days) in &archive.days {
        if only.as_ref().is_some_and(|o| *o != format!("{s}:{i}")) {
            continue;
        }
        let t0 = std::time::Instant::now();
        let out = dir.join(format!("out-{s}-{i}"));
        let _ = std::fs::remove_dir_all(&out);
        let off = run_offsets(&archive, s, i, &out, &cfg, None, &|_, _| {})?;
        let job = InstrumentJob::new(&archive, s, i, &out, &cfg);
        let tab = run_tables(
            &job,
            &off.plan,
            &off.orbits,
            &off.prior,
            std::slice::from_ref(&off.prior_ref),
        )?;
        let fin = TableEval::new(&tab.tables.assembled())?;
        let tdir = dir.join("sim/truth").join(s.to_string()).join(i.as_str());
        let ev = read_events(&tdir.join(format!("{s}_{i}_truth_events.json")))?;
        let roi = |x: i64| {
            ev.roi
                .iter()
                .any(|r| x >= r.start_tt2000 && x < r.end_tt2000)
        };
        let mut f = Figures {
            instrument: format!("{s} {i}"),
            eclipses: ev.eclipses.len(),
            ..Default::default()
        };
        // Per-sample truth, in time order.
        let (mut tt, mut to, mut tb, mut tr) = (vec![], vec![], vec![], vec![]);
        for p in walk(&tdir, "nc") {
            let d = read_truth_day(&p)?;
            for k in 0..d.epoch.len() {
                if tt.last().is_none_or(|&l| d.epoch[k] > l) {
                    tt.push(d.epoch[k]);
                    to.push([d.offsets[k][0] as f64, d.offsets[k][1] as f64]);
                    tb.push(d.b_dmpa[k]);
                    tr.push(d.range[k]);
                }
            }
        }
        let mut score = EdgeScore::new(&ev);
        let mut cov = Coverage::new(&ev);
        for k in 0..tt.len() {
            if tr[k] != 0 {
                continue;
            }
            let Some(c) = fin.at(FieldRange::Low, Tt2000(tt[k])) else {
                continue;
            };
            let e = [c.o[0] - to[k][0], c.o[1] - to[k][1]];
            score.add(tt[k], e);
            cov.add(tt[k], e, c.sigma);
        }
        f.coverage = (0..COVERAGE_CLASSES.len())
            .map(|c| cov.fraction(c))
            .collect();
        let (w30, w30_at) = cov.worst_30min();
        f.worst_30min_sigma = w30;
        println!(
            "   2σ coverage {} ({} values without σ); worst 30 min {:.2} σ from {}",
            COVERAGE_CLASSES
                .iter()
                .zip(&f.coverage)
                .map(|(n, v)| format!("{n} {:.1}%", v * 100.0))
                .collect::<Vec<_>>()
                .join(", "),
            cov.no_sigma,
            w30,
            Tt2000(w30_at)
        );
        if let Ok(p) = std::env::var("ACC_ERRORS") {
            // table − truth every 60 s of low range and the table's σ: t, e1, e2, σ1, σ2 (nT).
            use std::io::Write;
            let mut w = std::io::BufWriter::new(std::fs::File::create(format!("{p}-{s}-{i}.csv"))?);
            let mut next = i64::MIN;
            for k in 0..tt.len() {
                if tr[k] != 0 || tt[k] < next {
                    continue;
                }
                if let Some(c) = fin.at(FieldRange::Low, Tt2000(tt[k])) {
                    next = tt[k] + 60_000_000_000;
                    writeln!(
                        w,
                        "{},{},{},{},{}",
                        tt[k],
                        c.o[0] - to[k][0],
                        c.o[1] - to[k][1],
                        c.sigma[0],
                        c.sigma[1]
                    )?;
                }
            }
        }
        f.sunlit_rms = rms(&score.sunlit);
        f.sunlit_p99 = pct(&score.sunlit, 0.99);
        f.sunlit_max = pct(&score.sunlit, 1.0);
        f.eclipse_rms = rms(&score.eclipse);
        f.after_exit_rms = score.worst_exit().1;
        f.around_entry_rms = score.worst_entry().1;
        if ev.eclipses.is_empty() {
            // No eclipse: no edge or eclipse figure (NaN prints as such, and meets no goal test).
            (f.eclipse_rms, f.after_exit_rms, f.around_entry_rms) = (f64::NAN, f64::NAN, f64::NAN);
        }
        // Rows per orbit: the table's, and what the true offsets need at the same
        // tolerance (low-range samples, breaks at the true jumps).
        let rows: Vec<usize> = tab.per_orbit.iter().map(|o| o.rows).collect();
        let n_orb = rows.len().max(1) as f64;
        f.rows_per_orbit = rows.iter().sum::<usize>() as f64 / n_orb;
        f.rows_max = rows.iter().copied().max().unwrap_or(0);
        let (mut lt, mut l1, mut l2) = (vec![], vec![], vec![]);
        for k in 0..tt.len() {
            if tr[k] == 0 {
                lt.push(tt[k]);
                l1.push(to[k][0]);
                l2.push(to[k][1]);
            }
        }
        let jt: Vec<i64> = ev.jumps.iter().map(|j| j.tt2000).collect();
        let cc = CompressConfig::default();
        let truth_knots = compress(&lt, &l1, &l2, &jt, &cc)?.knots;
        f.truth_rows_per_orbit = truth_knots.len() as f64 / n_orb;
        f.truth_block_rows_per_orbit =
            truth_in_blocks(&tab.blocks, &lt, &l1, &l2, &jt, &cc)? as f64 / n_orb;
        if std::env::var("ACC_SEAMS").is_ok() {
            // How the blocks meet, and the rows within 2 h of each edge.
            for b in &tab.blocks {
                let near = |x: i64| (x - b.start).abs() < 7_200_000_000_000;
                let m = tab.knots.iter().filter(|k| near(k.t)).count();
                let t = truth_knots.iter().filter(|k| near(k.t)).count();
                println!(
                    "   block edge {}: {:?}; rows within 2 h: table {m}, truth (one piece) {t}",
                    Tt2000(b.start),
                    b.edges[0]
                );
            }
        }
        if std::env::var("ACC_ROWS").is_ok() {
            let per: Vec<String> = tab
                .per_orbit
                .iter()
                .map(|o| {
                    let (a, b) = off
                        .plan
                        .orbits
                        .iter()
                        .find(|x| x.number == o.orbit)
                        .map_or((i64::MIN, i64::MIN), |x| {
                            (x.start_tt2000_ns, x.end_tt2000_ns)
                        });
                    let nt = truth_knots.iter().filter(|k| k.t >= a && k.t < b).count();
                    format!("{}:{}/{}", o.orbit, o.rows, nt)
                })
                .collect();
            println!("   rows model/truth per orbit: {}", per.join(" "));
            if let Ok(o) = std::env::var("ACC_ROWS").map(|v| v.parse::<i64>().unwrap_or(0)) {
                if let Some(x) = off.plan.orbits.iter().find(|x| x.number == o) {
                    let (a, b) = (x.start_tt2000_ns, x.end_tt2000_ns);
                    let e0 = ev
                        .eclipses
                        .iter()
                        .find(|e| e.start_tt2000 >= a && e.start_tt2000 < b);
                    let rel = |t: i64| {
                        e0.map_or((t - a) as f64 / 3.6e12, |e| {
                            (t - e.start_tt2000) as f64 / 3.6e12
                        })
                    };
                    let m: Vec<String> = tab
                        .knots
                        .iter()
                        .filter(|k| k.t >= a && k.t < b)
                        .map(|k| format!("{:.2}", rel(k.t)))
                        .collect();
                    let trs: Vec<String> = truth_knots
                        .iter()
                        .filter(|k| k.t >= a && k.t < b)
                        .map(|k| format!("{:.2}", rel(k.t)))
                        .collect();
                    println!(
                        "   orbit {o} rows (h from eclipse start): model {}",
                        m.join(" ")
                    );
                    println!(
                        "   orbit {o} rows (h from eclipse start): truth {}",
                        trs.join(" ")
                    );
                    if std::env::var("ACC_DUMP").is_ok() {
                        dump_orbit(&tab.knots, &truth_knots, (a, b), &rel);
                        // The table − truth every 10 min of the orbit's low range, pT.
                        let mut next = a;
                        for k in 0..tt.len() {
                            if tr[k] != 0 || tt[k] < next || tt[k] >= b {
                                continue;
                            }
                            next = tt[k] + 600_000_000_000;
                            if let Some(c) = fin.at(FieldRange::Low, Tt2000(tt[k])) {
                                let e = |i: usize| (c.o[i] - to[k][i]) * 1e3;
                                println!(
                                    "    error {:7.3} h {:+6.1} {:+6.1} pT",
                                    rel(tt[k]),
                                    e(0),
                                    e(1)
                                );
                            }
                        }
                    }
                }
            }
        }
        // Jumps: matched within 910 s and 30 pT per axis.
        f.jumps_true = ev.jumps.len();
        for j in &ev.jumps {
            let best = tab
                .model
                .jumps
                .iter()
                .min_by_key(|m| (m.t - j.tt2000).abs());
            if let Some(m) = best {
                let dt = (m.t - j.tt2000) as f64 * 1e-9;
                let ok = dt.abs() <= 910.0
                    && (m.d[0] - j.d_o1).abs() <= 0.030
                    && (m.d[1] - j.d_o2).abs() <= 0.030;
                if ok {
                    f.jumps_found += 1;
                    // Only jumps in low range have a time that matters.
                    if j.range == 0 {
                        f.jump_dt_max_s = f.jump_dt_max_s.max(dt.abs());
                        println!(
                            "   low-range jump {} {:?} placed {:+.0} s",
                            j.time, j.cause, dt
                        );
                    }
                } else {
                    println!(
                        "   missed jump {} {:?} d {:+.4} {:+.4} (nearest found {} d {:+.4} {:+.4})",
                        j.time,
                        j.cause,
                        j.d_o1,
                        j.d_o2,
                        fgmcal::time::Tt2000(m.t),
                        m.d[0],
                        m.d[1]
                    );
                }
            }
        }
        if tab.model.jumps.len() > f.jumps_found {
            println!(
                "   {} found jumps without a true one",
                tab.model.jumps.len() - f.jumps_found
            );
        }
        // Eclipse edges: the model's (ephemeris) against the simulator's.
        for w in &ev.eclipses {
            let m = tab
                .model
                .eclipses
                .iter()
                .min_by_key(|e| (e.shadow.start - w.start_tt2000).abs());
            if let Some(m) = m {
                let d = ((m.shadow.start - w.start_tt2000).abs())
                    .max((m.shadow.end - w.end_tt2000).abs());
                f.edge_dt_max_s = f.edge_dt_max_s.max(d as f64 * 1e-9);
            }
        }
        // L2 with the final table: the spin tone of L2 − truth per ROI hour.
        let lj = LevelJob {
            level: Level::L2,
            table: &tab.tables,
            table_parents: &[],
        };
        run_products(&job, &lj, &[], &|_, _| {})?;
        let pulses: Vec<i64> = {
            let mut v = Vec::new();
            for d in days.values() {
                v.extend(fgmcal::l1::read_sun(&d.path)?);
            }
            v.sort_unstable();
            v.dedup();
            v
        };
        let phase_at = |x: i64| {
            let k = pulses.partition_point(|&p| p <= x);
            if k == 0 || k >= pulses.len() {
                return f64::NAN;
            }
            let (a, b) = (pulses[k - 1], pulses[k]);
            std::f64::consts::TAU * (x - a) as f64 / (b - a) as f64
        };
        let sname = s.to_string();
        let mut tone_hour = 0i64;
        let (mut n_l2, mut n_unc) = (0usize, 0usize);
        for p in walk(&out.join(&sname).join("fgm/srvy/l2"), "nc") {
            let prod = read_nc(&p)?;
            let (Some(PData::Tt2000(ep)), Some(PData::F32(b)), Some(PData::U32(fl))) = (
                prod.var("Epoch").map(|v| v.data.clone()),
                prod.var(&format!("{sname}_fgm_b_dmpa_srvy_l2"))
                    .map(|v| v.data.clone()),
                prod.var(&format!("{sname}_fgm_flag_srvy_l2"))
                    .map(|v| v.data.clone()),
            ) else {
                return Err(format!("{}: missing variables", p.display()).into());
            };
            n_l2 += fl.len();
            n_unc += fl
                .iter()
                .filter(|&&x| x & fgmcal::calibrate::flag::UNCERTAIN != 0)
                .count();
            let mut k = 0;
            while k < ep.len() {
                let h0 = ep[k] - ep[k].rem_euclid(HOUR);
                let k1 = ep.partition_point(|&x| x < h0 + HOUR);
                let (mut re, mut im, mut n) = ([0.0f64; 5], [0.0f64; 5], 0usize);
                for q in k..k1 {
                    let ti = tt.partition_point(|&x| x < ep[q]);
                    if fl[q] != 0 || ti >= tt.len() || tt[ti] != ep[q] || tr[ti] != 0 {
                        continue;
                    }
                    if !roi(ep[q]) {
                        continue;
                    }
                    let ph = phase_at(ep[q]);
                    if !ph.is_finite() {
                        continue;
                    }
                    // x, y and z at f_s; x, y at 2 f_s.
                    for c in 0..5 {
                        let (comp, h) = if c < 3 { (c, 1.0) } else { (c - 3, 2.0) };
                        let d = (b[4 * q + comp] - tb[ti][comp]) as f64;
                        re[c] += d * (h * ph).cos();
                        im[c] += d * (h * ph).sin();
                    }
                    n += 1;
                }
                if n > 600 {
                    for c in 0..5 {
                        let amp = 2.0 * re[c].hypot(im[c]) / n as f64;
                        match c {
                            0 | 1 if amp > f.l2_tone_max => {
                                f.l2_tone_max = amp;
                                tone_hour = h0;
                            }
                            2 => f.l2_tone_z_max = f.l2_tone_z_max.max(amp),
                            3 | 4 => f.l2_tone2_max = f.l2_tone2_max.max(amp),
                            _ => {}
                        }
                    }
                }
                k = k1;
            }
        }
        f.l2_flagged_uncertain = n_unc as f64 / n_l2.max(1) as f64;
        // The table's offset error over that hour (mean per axis, low range).
        let (mut e, mut ne) = ([0.0f64; 2], 0usize);
        let r0 = tt.partition_point(|&x| x < tone_hour);
        let r1 = tt.partition_point(|&x| x < tone_hour + HOUR);
        for k in r0..r1 {
            if tr[k] != 0 || !roi(tt[k]) {
                continue;
            }
            if let Some(c) = fin.at(FieldRange::Low, Tt2000(tt[k])) {
                e[0] += c.o[0] - to[k][0];
                e[1] += c.o[1] - to[k][1];
                ne += 1;
            }
        }
        let nf = ne.max(1) as f64;
        println!(
            "   largest L2 tone in the hour from {} (mean table − true offset there: {:+.1}, {:+.1} pT)",
            fgmcal::time::Tt2000(tone_hour),
            e[0] / nf * 1e3,
            e[1] / nf * 1e3
        );
        // The spin-axis coupling found against the prior's true dTheta error.
        let im = &ev.instrument_model;
        let truek: Vec<String> = (0..2)
            .map(|a| match im.prior_cal_low {
                Some(p) => format!(
                    "{:+.2e}",
                    im.cal_low.g[a]
                        * ((im.cal_low.dtheta[a]).to_radians().sin()
                            - (p.dtheta[a]).to_radians().sin())
                ),
                None => "0".into(),
            })
            .collect();
        println!("   spin-axis coupling κ: true {}, {}", truek[0], truek[1]);
        for b in &tab.blocks {
            println!(
                "   block {}: κ found {:+.2e} ± {:.1e}, {:+.2e} ± {:.1e}; τ {:.0} s, {:.0} s",
                b.first_day,
                b.coupling[0],
                b.coupling_sigma[0],
                b.coupling[1],
                b.coupling_sigma[1],
                b.tau_s[0],
                b.tau_s[1]
            );
        }
        println!(
            "{:9} sunlit rms {:5.1} p99 {:5.1} max {:5.1} | exit+30min {:5.1} entry±15min {:5.1} | eclipse {:5.1} pT | rows/orbit {:4.1} (max {:2}) truth {:4.1} (blocks {:4.1}) | L2 tone max {:5.1} pT (z {:4.1}, 2f_s {:4.1}) | jumps {}/{} (worst dt {:.0} s) | edges ±{:.1} s | 2σ {:.1}% worst30 {:.2}σ flagged {:.2}% | {:.0} s",
            f.instrument,
            f.sunlit_rms * 1e3,
            f.sunlit_p99 * 1e3,
            f.sunlit_max * 1e3,
            f.after_exit_rms * 1e3,
            f.around_entry_rms * 1e3,
            f.eclipse_rms * 1e3,
            f.rows_per_orbit,
            f.rows_max,
            f.truth_rows_per_orbit,
            f.truth_block_rows_per_orbit,
            f.l2_tone_max * 1e3,
            f.l2_tone_z_max * 1e3,
            f.l2_tone2_max * 1e3,
            f.jumps_found,
            f.jumps_true,
            f.jump_dt_max_s,
            f.edge_dt_max_s,
            f.coverage[0] * 100.0,
            f.worst_30min_sigma,
            f.l2_flagged_uncertain * 100.0,
            t0.elapsed().as_secs_f64()
        );
        all.push(f);
    }
    // Goals (issue 18), every instrument.
    let mut fails = Vec::new();
    for f in &all {
        let mut chk = |ok: bool, what: String| {
            if !ok {
                fails.push(format!("{}: {what}", f.instrument));
            }
        };
        chk(
            f.sunlit_rms <= 0.010,
            format!("sunlit rms {:.1} pT > 10", f.sunlit_rms * 1e3),
        );
        chk(
            f.sunlit_p99 <= 0.030,
            format!("sunlit p99 {:.1} pT > 30", f.sunlit_p99 * 1e3),
        );
        let edge = f.after_exit_rms.max(f.around_entry_rms);
        chk(
            edge.is_nan() || edge <= 0.020,
            format!("edge rms {:.1} pT > 20", edge * 1e3),
        );
        chk(
            f.eclipse_rms.is_nan() || f.eclipse_rms <= 0.030,
            format!("eclipse rms {:.1} pT > 30", f.eclipse_rms * 1e3),
        );
        chk(
            f.rows_per_orbit <= f.truth_block_rows_per_orbit + 1e-9,
            format!(
                "rows/orbit {:.1} > truth in the same blocks {:.1} (free {:.1})",
                f.rows_per_orbit, f.truth_block_rows_per_orbit, f.truth_rows_per_orbit
            ),
        );
        chk(
            f.l2_tone_max <= 0.020,
            format!("L2 tone {:.1} pT > 20", f.l2_tone_max * 1e3),
        );
        for (c, v) in f.coverage.iter().enumerate() {
            let (lo, hi) = if c == 0 { (0.90, 0.99) } else { (0.85, 0.995) };
            chk(
                v.is_nan() || (*v >= lo && *v <= hi),
                format!(
                    "2σ coverage {} {:.1}% outside [{:.1}, {:.1}]%",
                    COVERAGE_CLASSES[c],
                    v * 100.0,
                    lo * 100.0,
                    hi * 100.0
                ),
            );
        }
        chk(
            f.worst_30min_sigma <= 3.0,
            format!("worst 30 min {:.2} σ > 3", f.worst_30min_sigma),
        );
    }
    let json = serde_json::to_string_pretty(&all)?;
    std::fs::write(dir.join("accuracy.json"), json)?;
    if fails.is_empty() {
        println!("goals: all met for {} instruments", all.len());
    } else {
        println!("goals not met ({}):", fails.len());
        for x in &fails {
            println!("  {x}");
        }
    }
    Ok(())
}

/// The rows of the table and of the compressed truth in [a, b): time, hours from the
/// eclipse start (or the orbit start), O1, O2 in nT.
fn dump_orbit(table: &[Knot], truth: &[Knot], (a, b): (i64, i64), rel: &dyn Fn(i64) -> f64) {
    for (name, ks) in [("table", table), ("truth", truth)] {
        for k in ks.iter().filter(|k| k.t >= a && k.t < b) {
            println!(
                "    {name} row {} {:8.4} h {:+.5} {:+.5}",
                Tt2000(k.t),
                rel(k.t),
                k.o[0],
                k.o[1]
            );
        }
    }
}

/// Rows the true offsets need in the table's blocks: each block's low-range samples
/// compressed alone, with breaks at the true jumps, pinned at each edge it shares
/// with a neighbour to the true value there (linear between the samples around it),
/// the shared row counted once.
fn truth_in_blocks(
    blocks: &[fgmcal::pipeline::tables::BlockTable],
    t: &[i64],
    o1: &[f64],
    o2: &[f64],
    jumps: &[i64],
    cc: &CompressConfig,
) -> Result<usize, Box<dyn std::error::Error>> {
    let at = |x: i64| -> Option<[f64; 2]> {
        let k = t.partition_point(|&s| s < x);
        if k == 0 || k >= t.len() {
            return None;
        }
        let w = (x - t[k - 1]) as f64 / (t[k] - t[k - 1]) as f64;
        let f = |o: &[f64]| o[k - 1] + w * (o[k] - o[k - 1]);
        Some([f(o1), f(o2)])
    };
    let mut n = 0;
    for (i, b) in blocks.iter().enumerate() {
        let left = i > 0 && blocks[i - 1].end == b.start;
        let right = blocks.get(i + 1).is_some_and(|r| r.start == b.end);
        let mut pins = Vec::new();
        for (shared, tb) in [(left, b.start), (right, b.end)] {
            if let (true, Some(o)) = (shared, at(tb)) {
                pins.push(Pin { t: tb, o });
            }
        }
        let (i0, i1) = (
            t.partition_point(|&s| s < b.start),
            t.partition_point(|&s| s < b.end),
        );
        let mut c = Compressor::with_pins(jumps, &pins, cc)?;
        c.push(&t[i0..i1], &o1[i0..i1], &o2[i0..i1])?;
        let (knots, _) = c.finish();
        // The knot at a shared right edge is the next block's first.
        n += knots.iter().filter(|k| !(right && k.t == b.end)).count();
    }
    Ok(n)
}
