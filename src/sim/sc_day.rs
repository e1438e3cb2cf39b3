//! The field along the orbit for one day: background, fluctuations and waves, in
//! DMPA, with |B| and the activity and sheath marks.

use super::attitude;
use super::context::Run;
use super::fluct::FluctState;
use super::geo::{self, Frames, RE_KM, V3};
use super::sc_plan::ScPlan;
use super::{DAY_NS, NS};
use rayon::prelude::*;

/// Per-sample spacecraft-level quantities of one day.
pub(super) struct ScDay {
    pub(super) b_dmpa: Vec<V3>,
    pub(super) bmag: Vec<f64>,
    pub(super) active: Vec<bool>,
    pub(super) sheath: Vec<bool>,
}

pub(super) fn sc_day(run: &Run, p: &ScPlan, ts: &[i64], fl: &mut FluctState) -> ScDay {
    struct G {
        b: V3,
        s: f64,
        z: V3,
    }
    let g: Vec<G> = ts
        .par_iter()
        .map(|&t| {
            let f = Frames::at(t, run.ut_offset);
            let r = geo::scale(f.gse.to_gse(p.orbit.pos_gei(t)), 1.0 / RE_KM);
            let (b, s) = run.field.background(t, &f, r);
            G {
                b,
                s,
                z: p.attitude.axis_gse(t, &f.gse),
            }
        })
        .collect();
    let n = ts.len();
    let mut out = ScDay {
        b_dmpa: Vec::with_capacity(n),
        bmag: Vec::with_capacity(n),
        active: Vec::with_capacity(n),
        sheath: Vec::with_capacity(n),
    };
    let acts = &run.actives;
    let mut a0 = 0;
    // Packets (sorted by centre) last at most 90 min.
    const HALF_MAX: i64 = 2_700 * NS;
    let mut w0 = 0;
    for (&t, g) in ts.iter().zip(&g) {
        while w0 < run.waves.len() && run.waves[w0].centre_tt2000 + HALF_MAX < t {
            w0 += 1;
        }
        while a0 < acts.len() && acts[a0].end_tt2000 < t - DAY_NS {
            a0 += 1;
        }
        let mut env = 0.0f64;
        let mut inside = false;
        for a in &acts[a0..] {
            if a.start_tt2000 > t {
                break;
            }
            if t <= a.end_tt2000 {
                inside = true;
                env = env.max(a.envelope(t));
            }
        }
        let mut d = fl.next(t, g.b, g.s, env);
        // Compressional wave packets: along the background field.
        let w: f64 = run.waves[w0..]
            .iter()
            .take_while(|w| w.centre_tt2000 - HALF_MAX <= t)
            .filter(|w| w.start() <= t && t < w.end())
            .map(|w| w.at(t))
            .sum();
        if w != 0.0 {
            d = geo::add(d, geo::scale(geo::unit(g.b), w));
        }
        let b = geo::add(g.b, d);
        let (x, y, z) = attitude::dmpa_axes(g.z);
        out.b_dmpa
            .push([geo::dot(b, x), geo::dot(b, y), geo::dot(b, z)]);
        out.bmag.push(geo::norm(b));
        out.active.push(inside);
        out.sheath.push(g.s > 0.5);
    }
    out
}
