//! Where a table must hold: the runs of low-range samples. A final table is
//! bound to o(t) at every low-range sample time; the runs give those times
//! compactly (a handful per orbit instead of a million samples per day), so that
//! the tables stage constrains o(t) on whole runs without reading the samples.

use serde::{Deserialize, Serialize};

/// Consecutive samples of one range at one cadence: `n` samples from `first` to
/// `last` (TT2000 ns, inclusive), evenly spaced up to the jitter of the clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SampleRun {
    pub first: i64,
    pub last: i64,
    pub n: u64,
}

impl SampleRun {
    /// Samples of the run before `x`, counting them as evenly spaced.
    pub fn count_before(&self, x: i64) -> u64 {
        if x <= self.first {
            return 0;
        }
        if x > self.last {
            return self.n;
        }
        // first < x ≤ last, so n ≥ 2.
        let step = (self.last - self.first) as f64 / (self.n - 1) as f64;
        let k = ((x - self.first) as f64 / step).ceil() as u64;
        k.clamp(1, self.n - 1)
    }

    /// Samples of the run in [a, b).
    pub fn count_in(&self, a: i64, b: i64) -> u64 {
        if b <= a {
            return 0;
        }
        self.count_before(b) - self.count_before(a)
    }
}

/// A run ends where the range changes, or where the spacing departs from the
/// run's first spacing by more than this fraction (a rate change or a gap).
const CADENCE_TOLERANCE: f64 = 0.25;

/// The runs of samples in range `want` (0 low, 1 high) of a sorted series.
pub fn sample_runs(epoch: &[i64], range: &[u8], want: u8) -> Vec<SampleRun> {
    let mut out: Vec<SampleRun> = Vec::new();
    let mut cur: Option<(SampleRun, i64)> = None; // the run and its first spacing
    for (&t, &r) in epoch.iter().zip(range) {
        if r != want {
            out.extend(cur.take().map(|c| c.0));
            continue;
        }
        cur = match cur.take() {
            None => Some((
                SampleRun {
                    first: t,
                    last: t,
                    n: 1,
                },
                0,
            )),
            Some((mut run, step)) => {
                let d = t - run.last;
                let ok = if run.n == 1 {
                    d > 0
                } else {
                    ((d - step) as f64).abs() <= CADENCE_TOLERANCE * step as f64
                };
                if ok {
                    let step = if run.n == 1 { d } else { step };
                    run.last = t;
                    run.n += 1;
                    Some((run, step))
                } else {
                    out.push(run);
                    Some((
                        SampleRun {
                            first: t,
                            last: t,
                            n: 1,
                        },
                        0,
                    ))
                }
            }
        };
    }
    out.extend(cur.map(|c| c.0));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_split_at_range_rate_and_gaps() {
        // 8 S/s, then 16 S/s, a high-range sample, a gap, an isolated sample.
        let mut t: Vec<i64> = (0..10).map(|i| i * 125_000_000).collect();
        let t0 = t[9];
        t.extend((1..=8).map(|i| t0 + i * 62_500_000));
        let t1 = *t.last().unwrap();
        t.push(t1 + 62_500_000); // high range
        t.push(t1 + 200_000_000_000); // after a gap
        t.push(t1 + 200_062_500_000);
        t.push(t1 + 900_000_000_000);
        let mut r = vec![0u8; t.len()];
        let hi = 18;
        r[hi] = 1;
        let runs = sample_runs(&t, &r, 0);
        let n: Vec<u64> = runs.iter().map(|x| x.n).collect();
        assert_eq!(n, vec![10, 8, 2, 1]);
        assert_eq!(runs[0].first, 0);
        assert_eq!(runs[0].last, t[9]);
        assert_eq!(runs[1].first, t[10]);
        assert_eq!(runs.iter().map(|x| x.n).sum::<u64>() as usize, t.len() - 1);
        assert_eq!(sample_runs(&t, &r, 1).len(), 1);
        // Counting: every sample once, split anywhere.
        for run in &runs {
            let (a, b) = (run.first, run.last);
            for x in [a - 1, a, a + 1, (a + b) / 2, b, b + 1] {
                assert_eq!(run.count_in(i64::MIN, x) + run.count_in(x, i64::MAX), run.n);
            }
        }
        let exact = t[..10].iter().filter(|&&x| x < 500_000_000).count() as u64;
        assert_eq!(runs[0].count_before(500_000_000), exact);
    }
}
