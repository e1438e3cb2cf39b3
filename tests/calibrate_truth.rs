//! Calibrated with the true table (the prior's ten parameters, which the simulator
//! uses, and the true offsets at every sample), L2 DMPA equals the simulator's true
//! field to within the sensor noise and quantisation.

mod common;

use common::truth;
use fgmcal::calibrate::{self, CalibrateConfig};
use fgmcal::l1::{load_span, read_prior, Archive};
use fgmcal::table::{CalRow, CalTable, TableEval};
use fgmcal::time::Tt2000;
use fgmcal::types::{FieldRange, Instrument, Spacecraft};

#[test]
fn true_table_gives_the_true_field_within_noise() {
    let root = truth::testdata();
    let archive = Archive::scan(&root.join("l1")).unwrap();
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let prior = read_prior(&archive.priors[&(sc, inst)].path).unwrap();
    let t = truth::load(&root, "mms1", "afg");
    let days = &archive.days[&(sc, inst)];
    let (d0, _) = days.iter().nth(2).unwrap();
    let t0 = Tt2000::from_date(*d0).unwrap();
    let t1 = Tt2000::from_date(d0.succ_opt().unwrap()).unwrap();
    let span = load_span(days, t0, t1, 600.0).unwrap();
    // One row per sample with the true offsets, linear between: the truth at every sample.
    let mut rows = Vec::new();
    let r = t.span(t0.0, t1.0);
    for i in r.clone() {
        let range = FieldRange::from_code(t.range[i]).unwrap();
        let mut p = prior.row_at(range, Tt2000(t.epoch[i])).unwrap().params;
        p.o = [
            t.offsets[i][0] as f64,
            t.offsets[i][1] as f64,
            t.offsets[i][2] as f64,
        ];
        rows.push(CalRow {
            valid_from: Tt2000(t.epoch[i]),
            range,
            params: p,
        });
    }
    rows.sort_by_key(|r| (r.range, r.valid_from));
    let table = CalTable {
        header: vec![("offset_interpolation".into(), "linear".into())],
        rows,
    };
    let eval = TableEval::new(&table).unwrap();
    let f = calibrate::calibrate(
        &fgmcal::pipeline::calibrate_input(&span),
        &eval,
        &CalibrateConfig::default(),
    )
    .unwrap();
    assert_eq!(span.epoch, t.epoch[r.clone()].to_vec());
    let im = &t.events.instrument_model;
    let rate = 1.0; // the test archive's fast-survey rate; slow is 0.5 S/s
    let noise = (im.noise_asd_nt.powi(2) * rate / 2.0 + im.lsb_low_nt.powi(2) / 12.0).sqrt();
    let mut sq = [0.0f64; 3];
    let mut n = 0usize;
    for (k, i) in r.enumerate() {
        if f.flags[k] != 0 || t.range[i] != 0 {
            continue;
        }
        for (c, s) in sq.iter_mut().enumerate() {
            let d = f.dmpa[k][c] as f64 - t.b_dmpa[i][c] as f64;
            *s += d * d;
        }
        n += 1;
    }
    let rms: Vec<f64> = sq.iter().map(|s| (s / n as f64).sqrt()).collect();
    println!(
        "true table, low range, {n} samples: DMPA - truth RMS x {:.2} y {:.2} z {:.2} pT; noise + quantisation per component at most {:.2} pT",
        rms[0] * 1e3,
        rms[1] * 1e3,
        rms[2] * 1e3,
        noise * 1e3
    );
    for x in rms {
        assert!(x <= 1.5 * noise, "{x} nT against {noise} nT");
    }
}
