//! Simulator truth of the committed test archive, lined up with the pipeline.
#![allow(dead_code)]

use fgmcal::sim::{read_events, read_truth_day, TruthEvents};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

pub fn testdata() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/sim1x")
}

/// Per-sample truth of the whole archive, concatenated in time order.
pub struct Truth {
    pub epoch: Vec<i64>,
    pub offsets: Vec<[f32; 3]>,
    pub b_dmpa: Vec<[f32; 3]>,
    pub range: Vec<u8>,
    pub active: Vec<u8>,
    pub eclipse: Vec<u8>,
    /// The true low-range dTheta1, dTheta2 and G1, G2 at each sample (from the truth's
    /// hk-cadence `cal_low`, the nearest hk time before the sample).
    pub low_dtheta_g: Vec<[f64; 4]>,
    pub events: TruthEvents,
}

pub fn load(root: &Path, sc: &str, inst: &str) -> Truth {
    let dir = root.join("truth").join(sc).join(inst);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "nc"))
        .collect();
    files.sort();
    let mut t = Truth {
        epoch: vec![],
        offsets: vec![],
        b_dmpa: vec![],
        range: vec![],
        active: vec![],
        eclipse: vec![],
        low_dtheta_g: vec![],
        events: read_events(&dir.join(format!("{sc}_{inst}_truth_events.json"))).unwrap(),
    };
    for f in files {
        let d = read_truth_day(&f).unwrap();
        assert_eq!(
            d.cal_low.len(),
            d.hk_epoch.len(),
            "{}: no cal_low",
            f.display()
        );
        t.low_dtheta_g.extend(d.epoch.iter().map(|&x| {
            let k = d.hk_epoch.partition_point(|&h| h <= x).max(1) - 1;
            let c = d.cal_low[k];
            [c[3], c[4], c[0], c[1]]
        }));
        t.epoch.extend(d.epoch);
        t.offsets.extend(d.offsets);
        t.b_dmpa.extend(d.b_dmpa);
        t.range.extend(d.range);
        t.active.extend(d.active);
        t.eclipse.extend(d.eclipse);
    }
    t
}

impl Truth {
    /// Sample index range of [t0, t1).
    pub fn span(&self, t0: i64, t1: i64) -> std::ops::Range<usize> {
        self.epoch.partition_point(|&t| t < t0)..self.epoch.partition_point(|&t| t < t1)
    }
    /// Mean true O1, O2 over [t0, t1).
    pub fn mean_offsets(&self, t0: i64, t1: i64) -> [f64; 2] {
        let r = self.span(t0, t1);
        assert!(!r.is_empty(), "no truth samples in [{t0}, {t1})");
        let n = r.len() as f64;
        let s = self.offsets[r]
            .iter()
            .fold([0.0; 2], |a, o| [a[0] + o[0] as f64, a[1] + o[1] as f64]);
        [s[0] / n, s[1] / n]
    }
    /// The offsets the spin-tone estimator sees with the archive's prior in [t0, t1):
    /// the true O1, O2 plus the mean spin-axis leak κ_i·B_z of the prior's dTheta
    /// error, κ_i = G_i (sin θ_i − sin θ_i,prior) with the true G_i, θ_i at each sample
    /// (they drift with `param_drift`).
    pub fn apparent_offsets(&self, t0: i64, t1: i64) -> [f64; 2] {
        let o = self.mean_offsets(t0, t1);
        let im = &self.events.instrument_model;
        let p = im.prior_cal_low.unwrap_or(im.cal_low);
        let r = self.span(t0, t1);
        let n = r.len() as f64;
        let leak = |a: usize| {
            let prior = p.dtheta[a].to_radians().sin();
            r.clone()
                .map(|k| {
                    let c = self.low_dtheta_g[k];
                    c[2 + a] * (c[a].to_radians().sin() - prior) * self.b_dmpa[k][2] as f64
                })
                .sum::<f64>()
                / n
        };
        [o[0] + leak(0), o[1] + leak(1)]
    }
    /// Fraction of [t0, t1) in active conditions; NaN where the span holds no
    /// sample, so that such an interval counts as neither quiet (== 0) nor active.
    pub fn active_fraction(&self, t0: i64, t1: i64) -> f64 {
        let r = self.span(t0, t1);
        if r.is_empty() {
            return f64::NAN;
        }
        let n = r.len() as f64;
        self.active[r].iter().filter(|&&a| a != 0).count() as f64 / n
    }
}

/// The p-quantile of a selection; an empty selection is a failed test, not a
/// bound passed by default.
pub fn percentile(v: &mut [f64], p: f64) -> f64 {
    assert!(!v.is_empty(), "percentile of an empty selection");
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// RMS of a selection; an empty selection fails (its RMS would be 0 ≤ any bound).
pub fn rms(x: &[f64]) -> f64 {
    assert!(!x.is_empty(), "RMS of an empty selection");
    (x.iter().map(|e| e * e).sum::<f64>() / x.len() as f64).sqrt()
}

/// Offsets and tables of the committed archive (mms1 AFG), with its truth.
pub struct Chain {
    pub root: PathBuf,
    pub archive: fgmcal::l1::Archive,
    pub out: PathBuf,
    pub cfg: fgmcal::pipeline::Config,
    pub off: fgmcal::pipeline::offsets_instrument::OffsetsRun,
    pub tab: fgmcal::pipeline::tables::TablesRun,
    pub truth: Truth,
    /// [`block_models`], refitted once.
    models: OnceLock<fgmcal::pipeline::tables::BlockModels>,
}

/// The chain on the committed test archive, run once per test binary: the tests
/// that take it only read it (and write products under its `out`).
pub fn chain() -> &'static Chain {
    static C: OnceLock<Chain> = OnceLock::new();
    C.get_or_init(|| run_chain_at(testdata(), "chain"))
}

/// The chain on [`hard_archive`], simulated and run once per test binary (as
/// [`chain`]).
pub fn hard_chain() -> &'static Chain {
    static C: OnceLock<Chain> = OnceLock::new();
    C.get_or_init(|| run_chain_at(hard_archive("hard"), "hard-out"))
}

/// A small hard-realism archive (every item of `--realism hard`): 1x, 3 days from
/// 2016-07-01, mms1 afg only, 0.5/1 S/s, seed 7 — three eclipses with penumbrae, long
/// ones, prior errors, pulse jitter, waves. Simulated once per test binary under a
/// temporary folder by [`hard_chain`].
pub fn hard_archive(tag: &str) -> PathBuf {
    use fgmcal::sim::{simulate, Phase, Realism, SimConfig};
    use fgmcal::types::{Instrument, Spacecraft};
    let root = super::tmpdir(tag).join("sim");
    let mut sc = SimConfig::new(
        root.clone(),
        Phase::P1x,
        chrono::NaiveDate::from_ymd_opt(2016, 7, 1).unwrap(),
        3,
    );
    sc.spacecraft = vec![Spacecraft::new(1).unwrap()];
    sc.instruments = vec![Instrument::Afg];
    sc.seed = 7;
    sc.rate_slow = 0.5;
    sc.rate_fast = 1.0;
    sc.realism = Realism::HARD;
    simulate(&sc, &|_, _| {}).unwrap();
    root
}

/// The offsets and tables stages of mms1 afg on the archive at `root` (its `l1/` and
/// `truth/`).
pub fn run_chain_at(root: PathBuf, tag: &str) -> Chain {
    use fgmcal::types::{Instrument, Spacecraft};
    let archive = fgmcal::l1::Archive::scan(&root.join("l1")).unwrap();
    let out = super::tmpdir(tag);
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let mut cfg = fgmcal::pipeline::Config::default();
    cfg.products.formats = vec![fgmcal::io::dataset::Format::Nc];
    let off = fgmcal::pipeline::offsets_instrument::run_offsets(
        &archive,
        sc,
        inst,
        &out,
        &cfg,
        None,
        &|_, _| {},
    )
    .unwrap();
    let job = fgmcal::pipeline::InstrumentJob::new(&archive, sc, inst, &out, &cfg);
    let tab = fgmcal::pipeline::tables::run_tables(
        &job,
        &off.plan,
        &off.orbits,
        &off.prior,
        std::slice::from_ref(&off.prior_ref),
    )
    .unwrap();
    let truth = load(&root, "mms1", "afg");
    Chain {
        root,
        archive,
        out,
        cfg,
        off,
        tab,
        truth,
        models: OnceLock::new(),
    }
}

/// The block models of the chain's final table (refitted once per chain: the tables
/// stage keeps none; the fit is deterministic).
pub fn block_models(c: &Chain) -> &fgmcal::pipeline::tables::BlockModels {
    use fgmcal::types::{Instrument, Spacecraft};
    c.models.get_or_init(|| {
        let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
        let job = fgmcal::pipeline::InstrumentJob::new(&c.archive, sc, inst, &c.out, &c.cfg);
        let opts = fgmcal::pipeline::tables::TablesOptions::default();
        let (plan, orbits, prior) = (&c.off.plan, &c.off.orbits, &c.off.prior);
        fgmcal::pipeline::tables::fit_blocks(&job, plan, orbits, prior, &opts).unwrap()
    })
}
