//! Candidate jump times from steps of the spin period in the sun pulses.
//!
//! A manoeuvre changes the spin rate; the offsets can step during it. The spin
//! period P_k = t_{k+1} − t_k is compared between the `half` spins before and after
//! each pulse (means of the periods within 20 % of the median, so a missing pulse
//! does not matter); where the
//! difference exceeds `min_rel`·P it is a step, placed at the pulse of the largest
//! difference (one per 2·`half` spins).

/// Pulse times (TT2000 ns) at which the spin period steps by more than
/// `min_rel` of itself, comparing the medians of `half` periods on each side.
pub fn spin_period_steps(sun: &[i64], half: usize, min_rel: f64) -> Vec<i64> {
    let half = half.max(2);
    if sun.len() < 2 * half + 2 {
        return Vec::new();
    }
    let p: Vec<f64> = sun
        .windows(2)
        .map(|w| (w[1] - w[0]) as f64 * 1e-9)
        .collect();
    let mut sorted = p.clone();
    sorted.sort_by(f64::total_cmp);
    let med = sorted[sorted.len() / 2];
    // Periods far from the median (gaps, missing pulses) are left out.
    let ok = |x: f64| x > 0.8 * med && x < 1.2 * med;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let mut d = vec![0.0; p.len()];
    for k in half..p.len().saturating_sub(half) {
        // A gap between pulses inside the comparison span: no comparison.
        let b: Vec<f64> = p[k - half..k].iter().copied().filter(|&x| ok(x)).collect();
        let a: Vec<f64> = p[k..k + half].iter().copied().filter(|&x| ok(x)).collect();
        if b.len() < half / 2 || a.len() < half / 2 {
            continue;
        }
        d[k] = mean(&a) - mean(&b);
    }
    let thr = min_rel * med;
    let mut out = Vec::new();
    let mut k = 0;
    while k < d.len() {
        if d[k].abs() < thr {
            k += 1;
            continue;
        }
        // The run above threshold: its largest difference.
        let mut j = k;
        let mut best = k;
        while j < d.len() && (d[j].abs() >= thr || j < k + half) {
            if d[j].abs() > d[best].abs() {
                best = j;
            }
            j += 1;
        }
        out.push(sun[best]);
        k = j + half;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_a_step_and_nothing_in_a_drift() {
        let mut t = vec![0i64];
        for k in 0..2000 {
            let p =
                20.0 * (1.0 + 1e-3 * (k as f64 / 2000.0)) + if k >= 1200 { -0.004 } else { 0.0 };
            t.push(t[k] + (p * 1e9) as i64);
        }
        let s = spin_period_steps(&t, 30, 1e-4);
        assert_eq!(s, vec![t[1200]]);
        let drift: Vec<i64> = (0..2000)
            .map(|k| (k as f64 * 20.0e9 * (1.0 + 1e-7 * k as f64)) as i64)
            .collect();
        assert!(spin_period_steps(&drift, 30, 1e-4).is_empty());
    }
}
