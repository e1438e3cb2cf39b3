use fgmcal::table::compress::{compress, CompressConfig};
use fgmcal::tempmodel::synth::{SynthConfig, SynthHistory};
use fgmcal::tempmodel::{fit, TempModelConfig};
fn per_orbit(h: &SynthHistory, k: &[fgmcal::table::compress::Knot]) -> Vec<usize> {
    h.orbits
        .iter()
        .map(|o| k.iter().filter(|x| x.t >= o.1 && x.t < o.2).count())
        .collect()
}
fn main() {
    let h = SynthHistory::generate(SynthConfig {
        seed: 1,
        ..SynthConfig::default()
    });
    let cfg = TempModelConfig::default();
    let m = fit(&h.samples, &h.hk_t, &h.hk_temp, &h.orbits, &cfg).unwrap();
    let t0 = h.orbits[0].1;
    let t1 = h.orbits.last().unwrap().2;
    let st: Vec<i64> = (0..)
        .map(|i| t0 + i * 1_000_000_000)
        .take_while(|&t| t < t1)
        .collect();
    let cc = CompressConfig::default();
    // truth
    let (mut a1, mut a2) = (vec![], vec![]);
    for &t in &st {
        let o = h.true_offset(t);
        a1.push(o[0]);
        a2.push(o[1]);
    }
    let c = compress(&st, &a1, &a2, &h.true_breaks(), &cc).unwrap();
    println!("truth     {:?}", per_orbit(&h, &c.knots));
    // model with true T and true branch (window 7 only, i.e. single window, no blending)
    let w = &m.windows[7];
    let (mut b1, mut b2) = (vec![], vec![]);
    for &t in &st {
        let (tt, _, e) = h.true_temp(t);
        let mut v = [0.0; 2];
        for a in 0..2 {
            v[a] = w.a[a].eval(tt)
                + if e {
                    w.e[a].as_ref().map_or(0.0, |p| p.eval(tt))
                } else {
                    0.0
                };
        }
        b1.push(v[0]);
        b2.push(v[1]);
    }
    let c = compress(&st, &b1, &b2, &h.true_breaks(), &cc).unwrap();
    println!("win7 trueT {:?}", per_orbit(&h, &c.knots));
    // truth shape with smoothed T
    let (ts, _) = m.smoothed.eval(&st);
    let (mut c1, mut c2) = (vec![], vec![]);
    for (i, &t) in st.iter().enumerate() {
        let (_, _, e) = h.true_temp(t);
        let tt = ts[i];
        let mut v = [0.0; 2];
        for a in 0..2 {
            v[a] = SynthHistory::true_a(a, tt) + if e { h.true_delta(a, tt) } else { 0.0 };
        }
        c1.push(v[0]);
        c2.push(v[1]);
    }
    let c = compress(&st, &c1, &c2, &h.true_breaks(), &cc).unwrap();
    println!("truth T_s {:?}", per_orbit(&h, &c.knots));
    let [o1, o2] = m.eval(&st);
    let c = compress(&st, &o1, &o2, &m.breaks(), &cc).unwrap();
    println!("model     {:?}", per_orbit(&h, &c.knots));
    let c = compress(&st, &o1, &vec![0.0; st.len()], &m.breaks(), &cc).unwrap();
    println!("model o1  {:?}", per_orbit(&h, &c.knots));
    let c = compress(&st, &vec![0.0; st.len()], &o2, &m.breaks(), &cc).unwrap();
    println!("model o2  {:?}", per_orbit(&h, &c.knots));
    for k in &c.knots {
        if k.t >= h.orbits[12].1 && k.t < h.orbits[12].2 {
            println!(
                "  {:.4} {:.4}",
                (k.t - h.orbits[12].1) as f64 / 86040e9,
                k.o[1]
            );
        }
    }
    println!("win7 A1 knots {:?} coef {:?}", w.a[1].knots, w.a[1].coef);
}
