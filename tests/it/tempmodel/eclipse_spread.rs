//! Issue 31, item 2: each eclipse's own response amplitude, shrunk toward the one the
//! window's eclipses share (`tempmodel.eclipse_spread_nt`, the prior σ of the
//! spread). On a synthetic history
//! whose eclipses respond 15 % more or less than T explains, and with one eclipse
//! (and the 6 h after it) left without good intervals:
//! - where an eclipse has data the model follows its own amplitude, closer to the
//!   truth than one shared amplitude;
//! - the eclipse without data keeps the shared response, and σ there says how far
//!   the eclipses may spread: its 2σ covers much more of the error than one shared
//!   amplitude's σ does.
//!
//! With the spread at 0 both checks fail (the two fits are then one).
use fgmcal::tempmodel::synth::{SynthConfig, SynthHistory};
use fgmcal::tempmodel::{TempModel, TempModelConfig};

const H: i64 = 3_600_000_000_000;
/// The eclipse left without data (index in time order).
const BLIND: usize = 3;
/// The default prior σ of each eclipse's own amplitude, nT.
const SPREAD: f64 = 0.02;

fn history() -> SynthHistory {
    let mut h = SynthHistory::generate(SynthConfig {
        seed: 3,
        e_scale: vec![1.0, 1.15, 0.85, 1.12, 0.88, 1.0],
        ..SynthConfig::default()
    });
    let (a, b) = h.eclipse_spans()[BLIND];
    for s in &mut h.samples {
        if s.t_end > a && s.t_start < b + 6 * H {
            s.good = false;
        }
    }
    h
}

fn model(h: &SynthHistory, spread: f64) -> TempModel {
    let cfg = TempModelConfig {
        eclipse_spread_nt: spread,
        ..TempModelConfig::default()
    };
    super::synthetic::model_with(h, &cfg)
}

/// Per eclipse (from its start to 3 h after its end, every 60 s): rms of o − truth
/// over both axes, and the fraction of values within 2σ.
fn per_eclipse(h: &SynthHistory, m: &TempModel) -> Vec<(f64, f64)> {
    h.eclipse_spans()
        .iter()
        .map(|&(a, b)| {
            let t: Vec<i64> = (a..b + 3 * H).step_by(60_000_000_000).collect();
            let o = m.eval(&t);
            let s = m.eval_sigma(&t);
            let (mut se, mut n, mut ok) = (0.0, 0usize, 0usize);
            for (k, &x) in t.iter().enumerate() {
                let tr = h.true_offset(x);
                for ax in 0..2 {
                    let e = o[ax][k] - tr[ax];
                    if e.is_finite() && s[ax][k].is_finite() {
                        se += e * e;
                        n += 1;
                        ok += usize::from(e.abs() <= 2.0 * s[ax][k]);
                    }
                }
            }
            ((se / n.max(1) as f64).sqrt(), ok as f64 / n.max(1) as f64)
        })
        .collect()
}

#[test]
fn each_eclipse_follows_its_own_data_and_a_blind_one_says_so() {
    let h = history();
    let shared = per_eclipse(&h, &model(&h, 0.0));
    let own = per_eclipse(&h, &model(&h, SPREAD));
    for (k, (a, b)) in shared.iter().zip(&own).enumerate() {
        println!(
            "eclipse {k}: shared rms {:.1} pT (2σ {:.0} %), own {:.1} pT (2σ {:.0} %)",
            a.0 * 1e3,
            a.1 * 100.0,
            b.0 * 1e3,
            b.1 * 100.0
        );
    }
    let seen: Vec<usize> = (0..own.len()).filter(|&k| k != BLIND).collect();
    let rms = |v: &[(f64, f64)]| {
        (seen.iter().map(|&k| v[k].0 * v[k].0).sum::<f64>() / seen.len() as f64).sqrt()
    };
    let (rs, ro) = (rms(&shared), rms(&own));
    println!(
        "eclipses with data: shared {:.1} pT, own {:.1} pT",
        rs * 1e3,
        ro * 1e3
    );
    assert!(ro < 0.8 * rs, "own amplitudes {ro} against shared {rs}");
    // The default prior (20 pT at full drive) is below this history's spread (12–15 %
    // of a 0.35–0.5 nT response): the blind eclipse is covered better, not wholly.
    let (b_own, b_shared) = (own[BLIND].1, shared[BLIND].1);
    assert!(
        b_own >= 0.7 && b_own > b_shared + 0.15,
        "blind eclipse 2σ {b_own:.3}, shared {b_shared:.3}"
    );
}
