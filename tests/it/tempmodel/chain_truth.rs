//! The whole chain on the committed 1x test archive against the simulator's
//! truth: the final table's offsets, the original method's, and the despun L2
//! field's residual spin tone in the ROI.

use crate::support;

use fgmcal::io::dataset::{read_nc, PData};
use fgmcal::pipeline::products_instrument::run_products;
use fgmcal::products::Level;
use fgmcal::table::TableEval;
use fgmcal::time::Tt2000;
use fgmcal::types::{FieldRange, Instrument, Spacecraft};
use support::truth::{self, percentile, rms};

/// Fewest sample components (ROI, low range) and 15-min blocks the bounds may rest
/// on: about half of what the committed archive gives (printed with --nocapture).
/// Measured: 902080, 545108 and 432.
const MIN_ROI: usize = 450_000;
const MIN_ROI_DISTURBED: usize = 250_000;
const MIN_TONE_BLOCKS: usize = 200;
/// Bounds about 1.5x the figures measured on the committed (hard) archive; the
/// targets of issue 18 are 10 pT RMS and 30 pT p99 in the sunlit ROI and 20 pT for
/// the largest spin tone of an ROI hour.
/// Final table − truth in the ROI, nT: measured RMS 6.3 pT, p99 14.2 pT (blocks of 2
/// days, with the cooling-rate terms of the eclipse drive; 6.1 and 14.6 pT without
/// them; one fit of the whole archive gave 6.5 and 15.3 pT).
const FINAL_RMS: f64 = 0.0098;
const FINAL_P99: f64 = 0.023;
/// 95th percentile of the residual spin tone of L2, nT: measured 10.6 pT (10.8 without
/// the cooling-rate terms, 10.9 in one piece).
const TONE_P95: f64 = 0.0165;
/// Found − true jump size per axis, nT: measured at most 3.2 pT (3.0, 3.4).
const JUMP_SIZE: f64 = 0.0051;

#[test]
fn final_table_and_l2_against_truth() {
    let chain = truth::chain();
    let models = truth::block_models(chain);
    let truth::Chain {
        archive,
        out,
        cfg,
        off,
        tab,
        truth: t,
        ..
    } = chain;
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);

    // Jumps: every injected jump found within one interval (~908 s) and JUMP_SIZE per
    // axis, and none where the simulator put none.
    assert!(
        t.events.jumps.len() >= 3,
        "{} true jumps",
        t.events.jumps.len()
    );
    for j in &t.events.jumps {
        let m = tab
            .model
            .jumps
            .iter()
            .min_by_key(|m| (m.t - j.tt2000).abs())
            .unwrap_or_else(|| panic!("jump {} not found", j.time));
        println!(
            "  jump {} ({:?}): found {} dt {:+.0} s, dO {:+.4} {:+.4} nT (true {:+.4} {:+.4})",
            j.time,
            j.cause,
            fgmcal::time::Tt2000(m.t),
            (m.t - j.tt2000) as f64 * 1e-9,
            m.d[0],
            m.d[1],
            j.d_o1,
            j.d_o2
        );
        assert!(
            (m.t - j.tt2000).abs() <= 910_000_000_000,
            "jump {} time",
            j.time
        );
        assert!(
            (m.d[0] - j.d_o1).abs() <= JUMP_SIZE && (m.d[1] - j.d_o2).abs() <= JUMP_SIZE,
            "jump {} size",
            j.time
        );
    }
    assert_eq!(
        tab.model.jumps.len(),
        t.events.jumps.len(),
        "spurious jumps"
    );

    // Offsets of both tables at every low-range ROI sample, against truth.
    let fin = TableEval::new(&tab.tables.assembled()).unwrap();
    let pre = TableEval::new(&off.preliminary.assembled()).unwrap();
    let in_roi = |x: i64| {
        t.events
            .roi
            .iter()
            .any(|r| x >= r.start_tt2000 && x < r.end_tt2000)
    };
    let disturbed = |x: i64| {
        t.events
            .eclipses
            .iter()
            .any(|e| x >= e.start_tt2000 && x < e.end_tt2000 + 6 * 3_600_000_000_000)
    };
    let (mut ef, mut ep, mut ef_d, mut ep_d) = (vec![], vec![], vec![], vec![]);
    for i in 0..t.epoch.len() {
        let x = t.epoch[i];
        if t.range[i] != 0 || !in_roi(x) {
            continue;
        }
        let (Some(a), Some(b)) = (
            fin.at(FieldRange::Low, Tt2000(x)),
            pre.at(FieldRange::Low, Tt2000(x)),
        ) else {
            continue;
        };
        for k in 0..2 {
            let o = t.offsets[i][k] as f64;
            ef.push(a.o[k] - o);
            ep.push(b.o[k] - o);
            if disturbed(x) {
                ef_d.push(a.o[k] - o);
                ep_d.push(b.o[k] - o);
            }
        }
    }
    // Every selection below feeds a bound: an empty or nearly empty one fails.
    assert!(
        ef.len() >= MIN_ROI && ef_d.len() >= MIN_ROI_DISTURBED,
        "{} ROI and {} disturbed ROI sample components",
        ef.len(),
        ef_d.len()
    );
    let p99 = percentile(&mut ef.iter().map(|e| e.abs()).collect::<Vec<_>>(), 0.99);
    let (ef, ep_d, ef_d) = (ef, ep_d, ef_d);
    println!(
        "spin-plane offset error in the ROI ({} sample components, {} of them from eclipse entry to 6 h after exit)",
        ef.len(),
        ef_d.len()
    );
    println!(
        "  final table:     RMS {:7.1} pT, 99th percentile {:7.1} pT",
        rms(&ef) * 1e3,
        p99 * 1e3
    );
    println!("  original method: RMS {:7.1} pT", rms(&ep) * 1e3);
    println!(
        "  eclipse entry to 6 h after exit: final RMS {:.1} pT, original RMS {:.1} pT (x{:.1})",
        rms(&ef_d) * 1e3,
        rms(&ep_d) * 1e3,
        rms(&ep_d) / rms(&ef_d)
    );
    let rows: Vec<usize> = tab.per_orbit.iter().map(|o| o.rows).collect();
    println!(
        "  rows per orbit: mean {:.1}, max {}",
        rows.iter().sum::<usize>() as f64 / rows.len() as f64,
        rows.iter().max().unwrap()
    );
    // The true offsets are continuous at eclipse edges, and so is each block's model
    // (seams) at the edges in its days.
    let mut edge_step: f64 = 0.0;
    let mut stretches = 0;
    for (lo, hi, m) in models.in_force() {
        for s in m
            .smoothed
            .stretches
            .iter()
            .filter(|s| s.0 >= lo && s.0 < hi)
        {
            stretches += 1;
            for tb in [s.0, s.1] {
                let [a, b] = m.eval(&[tb - 1, tb]);
                edge_step = edge_step.max((a[1] - a[0]).abs()).max((b[1] - b[0]).abs());
            }
        }
    }
    println!(
        "  largest step of o(t) at an eclipse edge: {:.3} pT ({stretches} stretches)",
        edge_step * 1e3,
    );
    assert!(stretches > 0 && edge_step < 1e-4);

    // L2 with the final table: residual spin tone of the despun field in the ROI.
    let job = fgmcal::pipeline::InstrumentJob::new(archive, sc, inst, out, cfg);
    let lj = fgmcal::pipeline::products_instrument::LevelJob {
        level: Level::L2,
        table: &tab.tables,
        table_parents: &[],
    };
    run_products(&job, &lj, &[], &|_, _| {}).unwrap();
    let mut tones = Vec::new();
    for f in walk(&out.join("mms1/fgm/srvy/l2")) {
        let p = read_nc(&f).unwrap();
        let (Some(PData::Tt2000(ep)), Some(PData::F32(b)), Some(PData::U32(fl))) = (
            p.var("Epoch").map(|v| v.data.clone()),
            p.var("mms1_fgm_b_dmpa_srvy_l2").map(|v| v.data.clone()),
            p.var("mms1_fgm_flag_srvy_l2").map(|v| v.data.clone()),
        ) else {
            panic!("{}: missing variables", f.display());
        };
        // 15-min blocks in the ROI in low range without flags.
        let mut i = 0;
        while i < ep.len() {
            let j = ep.partition_point(|&x| x < ep[i] + 900_000_000_000);
            let ok = (i..j).all(|k| {
                let ti = t.epoch.partition_point(|&x| x < ep[k]);
                fl[k] == 0
                    && ti < t.epoch.len()
                    && t.epoch[ti] == ep[k]
                    && t.range[ti] == 0
                    && t.active[ti] == 0
                    && in_roi(ep[k])
            });
            if ok && j - i > 100 {
                // DFT of (L2 − truth) at the spin frequency from the sun pulses (≈ 1/20 s).
                let (mut re, mut im) = ([0.0f64; 2], [0.0f64; 2]);
                let w = 2.0 * std::f64::consts::PI / 20.0;
                for k in i..j {
                    let ti = t.epoch.partition_point(|&x| x < ep[k]);
                    let s = (ep[k] - ep[i]) as f64 * 1e-9;
                    for c in 0..2 {
                        let d = (b[4 * k + c] - t.b_dmpa[ti][c]) as f64;
                        re[c] += d * (w * s).cos();
                        im[c] += d * (w * s).sin();
                    }
                }
                let n = (j - i) as f64;
                let amp = (0..2)
                    .map(|c| 2.0 * (re[c] * re[c] + im[c] * im[c]).sqrt() / n)
                    .fold(0.0, f64::max);
                tones.push(amp);
            }
            i = j;
        }
    }
    assert!(
        tones.len() >= MIN_TONE_BLOCKS,
        "{} quiet ROI blocks",
        tones.len()
    );
    let med = percentile(&mut tones.clone(), 0.5);
    let p95 = percentile(&mut tones, 0.95);
    println!("residual spin tone of L2 DMPA minus truth in the ROI ({} blocks): median {:.1} pT, 95th percentile {:.1} pT", tones.len(), med * 1e3, p95 * 1e3);
    assert!(p95 <= TONE_P95, "spin tone {p95} nT");
    assert!(rms(&ef) <= FINAL_RMS, "final RMS {} nT", rms(&ef));
    assert!(p99 <= FINAL_P99, "final p99 {p99} nT");
    assert!(rms(&ep_d) >= 10.0 * rms(&ef_d));
    assert!(
        rms(&ef) * 10.0 <= rms(&ep),
        "the final table must beat the original method"
    );
}

fn walk(d: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut v = support::files_under(d);
    v.retain(|p| p.extension().is_some_and(|e| e == "nc"));
    v
}
