//! What a day product leaves for the run report besides its files: |B| as a
//! min/max envelope per 10-s bin and range (the `week` figure), and its flag counts
//! per orbit (the report's orbit table), both taken while the day is in memory.

use serde::{Deserialize, Serialize};

/// 10 s: a 1200-column figure of 3.3 h or more draws no finer.
pub const BIN_NS: i64 = 10_000_000_000;

/// |B| of a day as its least and largest value per [`BIN_NS`] bin and range.
#[derive(Clone, Debug, Default)]
pub struct BEnvelope {
    /// Bin centres, in time order (a range change starts a new bin).
    pub t: Vec<i64>,
    pub lo: Vec<f32>,
    pub hi: Vec<f32>,
    pub hirange: Vec<u8>,
    /// The version of the table the day was calibrated with.
    pub table_version: Option<String>,
}

impl BEnvelope {
    /// From per-sample |B|, range and flags; samples flagged `skip` or without a
    /// positive |B| are left out.
    pub fn of(
        epoch: &[i64],
        bmag: impl Iterator<Item = f32>,
        hirange: &[u8],
        flags: &[u32],
        skip: u32,
    ) -> Self {
        let mut b = BEnvelope::default();
        let mut cur: Option<(i64, u8)> = None;
        for (k, bt) in bmag.enumerate() {
            let (Some(&t), Some(&r), Some(&f)) = (epoch.get(k), hirange.get(k), flags.get(k))
            else {
                break;
            };
            if !(bt.is_finite() && bt > 0.0) || f & skip != 0 {
                continue;
            }
            let key = (t.div_euclid(BIN_NS), r);
            if cur == Some(key) {
                let n = b.lo.len() - 1;
                b.lo[n] = b.lo[n].min(bt);
                b.hi[n] = b.hi[n].max(bt);
            } else {
                cur = Some(key);
                b.t.push(key.0 * BIN_NS + BIN_NS / 2);
                b.lo.push(bt);
                b.hi.push(bt);
                b.hirange.push(r);
            }
        }
        b
    }
}

/// A day's samples in one orbit.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct OrbitFlags {
    pub orbit: i64,
    pub samples: usize,
    /// With any flag bit.
    pub flagged: usize,
    /// With the `uncertain` bit.
    pub uncertain: usize,
}

/// Counts per orbit of `spans` ((number, start, end), in time order) of the samples
/// at `epoch` (sorted) with their `flags`.
pub fn orbit_flags(
    epoch: &[i64],
    flags: &[u32],
    spans: &[(i64, i64, i64)],
    uncertain: u32,
) -> Vec<OrbitFlags> {
    let mut out = Vec::new();
    for &(n, a, b) in spans {
        let i = epoch.partition_point(|&t| t < a);
        let j = epoch.partition_point(|&t| t < b);
        if j <= i {
            continue;
        }
        let f = &flags[i.min(flags.len())..j.min(flags.len())];
        out.push(OrbitFlags {
            orbit: n,
            samples: j - i,
            flagged: f.iter().filter(|&&x| x != 0).count(),
            uncertain: f.iter().filter(|&&x| x & uncertain != 0).count(),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_keeps_extremes_per_bin_and_range() {
        let s = 1_000_000_000i64;
        let epoch = [0, 2 * s, 4 * s, 11 * s, 12 * s, 13 * s];
        let b = [5.0f32, 7.0, 3.0, 9.0, f32::NAN, 8.0];
        let r = [0u8, 0, 0, 0, 0, 1];
        let fl = [0u32, 0, 1 << 8, 0, 0, 0];
        let e = BEnvelope::of(&epoch, b.into_iter(), &r, &fl, 1 << 8);
        assert_eq!(e.t, vec![5 * s, 15 * s, 15 * s]);
        assert_eq!(e.lo, vec![5.0, 9.0, 8.0]);
        assert_eq!(e.hi, vec![7.0, 9.0, 8.0]);
        assert_eq!(e.hirange, vec![0, 0, 1]);
    }

    #[test]
    fn flags_split_at_orbit_edges() {
        let epoch: Vec<i64> = (0..10).collect();
        let flags = [0, 1, 0, 4096, 0, 0, 4097, 0, 0, 0];
        let v = orbit_flags(&epoch, &flags, &[(7, -5, 4), (8, 4, 100)], 4096);
        assert_eq!(
            v,
            vec![
                OrbitFlags {
                    orbit: 7,
                    samples: 4,
                    flagged: 2,
                    uncertain: 1
                },
                OrbitFlags {
                    orbit: 8,
                    samples: 6,
                    flagged: 1,
                    uncertain: 1
                },
            ]
        );
    }
}
