//! Issue 31: a final table that knows its own error.
//!
//! One archive made to be thin where the issue found a silent nanotesla (sim
//! scenario `thin-ends`, docs/simulator.md): eclipses growing to the archive's end, the
//! last one the longest, with wave activity from inside it to the end of the data, a
//! storm over the first eclipse's exit and one over a middle eclipse (no good interval
//! in it), and a perigee jump in the last orbit. On it:
//! - nothing large is silent: wherever the final table is off by more than twice the
//!   flag's threshold, its σ is above the threshold (the L2 is flagged, bit 12);
//! - the table is never worse than the data: in no orbit is it further from the truth
//!   than the original method's table (the plain average of the orbit's good
//!   intervals), by more than the compression tolerance;
//! - σ is calibrated: 2σ coverage and the worst 30 min within the bands, and
//!   the same check fails with σ scaled by 0.5 or by 3.

use crate::support;

use fgmcal::sim::score::{Coverage, COVERAGE_CLASSES};
use fgmcal::sim::{simulate, Phase, Realism, Scenario, SimConfig};
use fgmcal::table::TableEval;
use fgmcal::time::Tt2000;
use fgmcal::types::{FieldRange, Instrument, Spacecraft};
use std::sync::OnceLock;
use support::truth::Truth;

const DAYS: u32 = 5;

struct Run {
    chain: support::truth::Chain,
    /// Per low-range sample: t, table − truth, the table's σ.
    err: Vec<(i64, [f64; 2], [f64; 2])>,
}

fn run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let root = support::tmpdir("sigma-thin").join("sim");
        let mut sc = SimConfig::new(
            root.clone(),
            Phase::P1x,
            chrono::NaiveDate::from_ymd_opt(2016, 7, 1).unwrap(),
            DAYS,
        );
        sc.spacecraft = vec![Spacecraft::new(1).unwrap()];
        sc.instruments = vec![Instrument::Afg];
        sc.seed = 1;
        sc.rate_slow = 0.5;
        sc.rate_fast = 1.0;
        sc.realism = Realism::HARD;
        sc.scenario = Scenario::thin_ends(DAYS);
        simulate(&sc, &|_, _| {}).unwrap();
        let chain = support::truth::run_chain_at(root, "sigma-thin-out");
        let eval = TableEval::new(&chain.tab.tables.assembled()).unwrap();
        let t = &chain.truth;
        let err = (0..t.epoch.len())
            .filter(|&k| t.range[k] == 0)
            .filter_map(|k| {
                let c = eval.at(FieldRange::Low, Tt2000(t.epoch[k]))?;
                let e = [
                    c.o[0] - f64::from(t.offsets[k][0]),
                    c.o[1] - f64::from(t.offsets[k][1]),
                ];
                Some((t.epoch[k], e, c.sigma))
            })
            .collect();
        Run { chain, err }
    })
}

/// The bands: 2σ coverage in [90, 99] % over all and at least 85 % in every
/// class that has values; no 30 min above 3σ on average. The failures, as text. (The
/// issue's per-class upper bound, 99.5 %, is printed, not asserted: on this archive the
/// small classes `ends` and `jumps` lie wholly where σ is large and are covered whole;
/// docs/temperature-model.md §12.)
fn calibration_failures(
    truth: &Truth,
    err: &[(i64, [f64; 2], [f64; 2])],
    scale: f64,
) -> Vec<String> {
    let mut cov = Coverage::new(&truth.events);
    for &(t, e, s) in err {
        cov.add(t, e, [s[0] * scale, s[1] * scale]);
    }
    let mut bad = Vec::new();
    let all = cov.fraction(0);
    if !(0.90..=0.99).contains(&all) {
        bad.push(format!("all {:.1} %", all * 100.0));
    }
    for (c, name) in COVERAGE_CLASSES.iter().enumerate().skip(1) {
        let f = cov.fraction(c);
        if f.is_finite() && f < 0.85 {
            bad.push(format!("{name} {:.1} %", f * 100.0));
        }
    }
    let (w, at) = cov.worst_30min();
    if w > 3.0 {
        bad.push(format!("worst 30 min {w:.2} σ from {}", Tt2000(at)));
    }
    println!(
        "σ × {scale}: {} (worst 30 min {w:.2} σ, {} values without σ) -> {:?}",
        COVERAGE_CLASSES
            .iter()
            .enumerate()
            .map(|(c, n)| format!("{n} {:.1} %", cov.fraction(c) * 100.0))
            .collect::<Vec<_>>()
            .join(", "),
        cov.no_sigma,
        bad
    );
    bad
}

#[test]
fn sigma_is_calibrated_and_the_check_sees_a_wrong_scale() {
    let r = run();
    assert!(r.err.len() > 150_000, "{} low-range samples", r.err.len());
    let no_sigma = r
        .err
        .iter()
        .filter(|x| !(x.2[0].is_finite() && x.2[1].is_finite()))
        .count();
    assert_eq!(no_sigma, 0, "final-table samples without σ");
    let truth = &r.chain.truth;
    let ok = calibration_failures(truth, &r.err, 1.0);
    assert!(ok.is_empty(), "σ as stored: {ok:?}");
    for scale in [0.5, 3.0] {
        let bad = calibration_failures(truth, &r.err, scale);
        assert!(!bad.is_empty(), "σ × {scale} passes the calibration check");
    }
}

#[test]
fn nothing_large_is_silent() {
    let r = run();
    let thr = r.chain.cfg.calibrate.sigma_flag_nt;
    let (mut large, mut silent, mut worst) = (0usize, 0usize, (0.0f64, 0i64, 0.0f64));
    let mut flagged = 0usize;
    for &(t, e, s) in &r.err {
        let sig = s[0].max(s[1]);
        flagged += usize::from(sig > thr);
        let m = e[0].abs().max(e[1].abs());
        if m > 2.0 * thr {
            large += 1;
            if sig <= thr {
                silent += 1;
                if m > worst.0 {
                    worst = (m, t, sig);
                }
            }
        }
    }
    let max_e = r
        .err
        .iter()
        .map(|x| x.1[0].abs().max(x.1[1].abs()))
        .fold(0.0, f64::max);
    println!(
        "{} low-range samples: largest |error| {:.1} pT, {large} above {:.0} pT, {silent} of them unflagged; {:.2} % flagged",
        r.err.len(),
        max_e * 1e3,
        2e3 * thr,
        100.0 * flagged as f64 / r.err.len() as f64
    );
    // The last eclipse's response is the window's simplest where its own data are
    // missing (tempmodel::fit_auto): 138.5 pT at worst, measured; the full drive
    // extrapolated it to 1.6 nT.
    assert!(max_e < 0.2, "largest |table − truth| {:.1} pT", max_e * 1e3);
    assert_eq!(
        silent,
        0,
        "{silent} samples off by > {} pT with σ <= {} pT; worst {:.1} pT at {} (σ {:.1} pT)",
        2e3 * thr,
        1e3 * thr,
        worst.0 * 1e3,
        Tt2000(worst.1),
        worst.2 * 1e3
    );
}

/// "Never worse than the data": in no orbit is the final table further from the truth
/// (rms over its low-range samples) than the preliminary table, the original method's
/// plain average of the orbit's good intervals, by more than the compression's own
/// tolerance.
#[test]
fn no_orbit_is_worse_than_the_original_method() {
    let r = run();
    let c = &r.chain;
    let pre = TableEval::new(&c.off.preliminary.assembled()).unwrap();
    let tol = c.cfg.compress.tolerance_nt;
    let t = &c.truth;
    let mut worse = Vec::new();
    // Orbits from perigee to perigee, with the partial ones at both ends.
    let mut bounds: Vec<i64> = t.events.perigees.iter().map(|p| p.tt2000).collect();
    bounds.sort_unstable();
    bounds.insert(0, i64::MIN);
    bounds.push(i64::MAX);
    for (j, w) in bounds.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let lo = r.err.partition_point(|x| x.0 < a);
        let hi = r.err.partition_point(|x| x.0 < b);
        let (mut f2, mut p2, mut n) = (0.0, 0.0, 0usize);
        for &(x, e, _) in &r.err[lo..hi] {
            let k = t.epoch.partition_point(|&y| y < x);
            let Some(p) = pre.at(FieldRange::Low, Tt2000(x)) else {
                continue;
            };
            for (ax, ea) in e.iter().enumerate() {
                let ep = p.o[ax] - f64::from(t.offsets[k][ax]);
                f2 += ea * ea;
                p2 += ep * ep;
            }
            n += 2;
        }
        if n < 2000 {
            continue;
        }
        let (fr, pr) = ((f2 / n as f64).sqrt(), (p2 / n as f64).sqrt());
        println!(
            "orbit {j} of the run: final {:.1} pT rms, preliminary {:.1} pT ({} values)",
            fr * 1e3,
            pr * 1e3,
            n
        );
        if fr > pr + tol {
            worse.push(format!(
                "orbit {j} of the run: final {:.1} pT > preliminary {:.1} pT",
                fr * 1e3,
                pr * 1e3
            ));
        }
    }
    assert!(worse.is_empty(), "{worse:?}");
}
