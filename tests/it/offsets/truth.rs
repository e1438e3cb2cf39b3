//! Dynamic offsets and the original method against the simulator's truth on the
//! committed 1x test archive (mms1 AFG, 8 orbits).

use crate::support;

use fgmcal::l1::Archive;
use fgmcal::pipeline::offsets_instrument::run_offsets;
use fgmcal::pipeline::Config;
use fgmcal::types::{Instrument, Spacecraft};
use support::truth::{self, percentile};

#[test]
fn dynamic_offsets_and_original_method_against_truth() {
    let root = truth::testdata();
    let archive = Archive::scan(&root.join("l1")).unwrap();
    let out = support::tmpdir("offsets-truth");
    let sc = Spacecraft::new(1).unwrap();
    let run = run_offsets(
        &archive,
        sc,
        Instrument::Afg,
        &out,
        &Config::default(),
        None,
        &|_, _| {},
    )
    .unwrap();
    let t = truth::load(&root, "mms1", "afg");
    let rows: Vec<_> = run.orbits.iter().flat_map(|o| o.rows.iter()).collect();
    assert!(run.orbits.len() >= 8, "orbits: {}", run.orbits.len());

    // Per-interval error of good intervals in quiet conditions.
    let mut err = Vec::new();
    // Signed error per sensor axis: a bias hides in the median of |error|.
    let mut bias = [0.0f64; 2];
    let (mut in1, mut in2, mut n) = (0usize, 0usize, 0usize);
    for r in rows
        .iter()
        .filter(|r| r.good && t.active_fraction(r.t_start, r.t_end) == 0.0)
    {
        let o = t.apparent_offsets(r.t_start, r.t_end);
        for (a, ((est, tru), sig)) in r.o.iter().zip(o).zip(r.sigma).enumerate() {
            let e = est - tru;
            bias[a] += e;
            err.push(e.abs());
            n += 1;
            in1 += usize::from(e.abs() <= sig);
            in2 += usize::from(e.abs() <= 2.0 * sig);
        }
    }
    let bias = bias.map(|b| b / (n / 2) as f64 * 1e3);
    println!(
        "mean signed error: O1 {:+.2} pT, O2 {:+.2} pT",
        bias[0], bias[1]
    );
    let med = percentile(&mut err.clone(), 0.5) * 1e3;
    let p95 = percentile(&mut err, 0.95) * 1e3;
    let (f1, f2) = (in1 as f64 / n as f64, in2 as f64 / n as f64);
    println!("quiet good intervals: {} components, |error| median {med:.2} pT, 95th percentile {p95:.2} pT", n);
    println!(
        "sigma calibration: {:.1} % within 1 sigma, {:.1} % within 2 sigma",
        100.0 * f1,
        100.0 * f2
    );
    // About 1.5x the measured median 5.21 pT and 95th percentile 15.36 pT (against
    // the apparent offsets: the true ones plus the prior's spin-axis leak).
    assert!(n >= 1000, "only {n} quiet good interval components");
    assert!(med <= 8.0, "median {med} pT");
    // Measured -0.11 and +0.14 pT (standard error about 0.3 pT): a bias of a
    // fraction of the 10 pT goal fails, where the median bound lets 7 pT through.
    assert!(
        bias.iter().all(|b| b.abs() <= 0.6),
        "mean signed error {bias:?} pT"
    );
    assert!(p95 <= 23.0, "95th percentile {p95} pT");
    assert!(
        (0.55..=0.82).contains(&f1) && (0.88..=0.99).contains(&f2),
        "{f1} {f2}"
    );

    // Active intervals are the ones rejected for their error.
    let low: Vec<_> = rows
        .iter()
        .filter(|r| r.range == 0 && r.reason != 3)
        .collect();
    let active: Vec<_> = low
        .iter()
        .filter(|r| t.active_fraction(r.t_start, r.t_end) > 0.5)
        .collect();
    let quiet: Vec<_> = low
        .iter()
        .filter(|r| t.active_fraction(r.t_start, r.t_end) == 0.0)
        .collect();
    let act_rej = active.iter().filter(|r| r.reason == 12).count();
    let quiet_rej = quiet.iter().filter(|r| r.reason == 12).count();
    println!(
        "active intervals rejected for sigma: {act_rej}/{}; quiet intervals rejected for sigma: {quiet_rej}/{}",
        active.len(),
        quiet.len()
    );
    assert!(
        active.len() >= 20 && quiet.len() >= 200,
        "{} active, {} quiet intervals",
        active.len(),
        quiet.len()
    );
    assert!(act_rej as f64 >= 0.9 * active.len() as f64);
    assert!(quiet_rej as f64 <= 0.05 * quiet.len() as f64);

    // The original method: orbit-constant offsets against truth in the ROI, from
    // eclipse entry to 6 h after its exit, and elsewhere.
    let after = |tc: i64| {
        t.events
            .eclipses
            .iter()
            .any(|e| tc >= e.start_tt2000 && tc < e.end_tt2000 + 6 * 3_600_000_000_000)
    };
    let (mut post, mut rest) = (Vec::new(), Vec::new());
    println!("orbit  O1 (nT)   O2 (nT)   RMS error in ROI, eclipse to 6 h after / elsewhere (pT)");
    for v in &run.prelim_values {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for r in rows
            .iter()
            .filter(|r| r.orbit == v.orbit && r.good && r.roi)
        {
            let o = t.apparent_offsets(r.t_start, r.t_end);
            let e = ((v.o[0] - o[0]).powi(2) + (v.o[1] - o[1]).powi(2)).sqrt();
            if after(r.t_center) {
                a.push(e)
            } else {
                b.push(e)
            }
        }
        let rms =
            |x: &[f64]| (x.iter().map(|e| e * e).sum::<f64>() / x.len().max(1) as f64).sqrt() * 1e3;
        println!(
            "{:5} {:+9.4} {:+9.4}   {:8.1} / {:8.1}",
            v.orbit,
            v.o[0],
            v.o[1],
            rms(&a),
            rms(&b)
        );
        post.extend(a);
        rest.extend(b);
    }
    let rms =
        |x: &[f64]| (x.iter().map(|e| e * e).sum::<f64>() / x.len().max(1) as f64).sqrt() * 1e3;
    println!(
        "original method: RMS {:.1} pT from eclipse entry to 6 h after exit, {:.1} pT elsewhere",
        rms(&post),
        rms(&rest)
    );
    assert!(
        post.len() >= 50 && rest.len() >= 50,
        "{} and {} intervals",
        post.len(),
        rest.len()
    );
    // Measured 436.3 against 337.9 pT (1.29x). The hard archive's eclipses of up to
    // 3.5 h recover for up to 12 h, past the 6 h, so "elsewhere" is not quiet either.
    assert!(
        rms(&post) > 1.15 * rms(&rest),
        "the baseline error should grow after eclipses"
    );
}
