//! Which blocks are taken as stored and which are fitted again.

use super::blocks::BlockLayout;
use super::header::{
    block_key, edges_text, has_key_lines, key_sha256, FitEdges, EDGES_KEY, FIT_EDGES_KEY,
};
use super::seam::join;
use super::BlockEdge;
use crate::io::calstore::{self, StoredTable};
use crate::pipeline::{InstrumentJob, PipelineError};
use crate::provenance::InputRef;
use crate::table::compress;
use chrono::NaiveDate;

/// A block as [`plan_blocks`] decides it.
pub(crate) struct PlannedBlock {
    /// Its key lines ([`block_key`]).
    pub(crate) key: Vec<(String, String)>,
    /// The stored block taken instead of a fit, and what its fit gave at its edges;
    /// None: the block is fitted.
    pub(crate) stored: Option<(StoredTable, FitEdges)>,
}

/// Whether each block of `want` (indices into `layout`'s blocks) is taken as stored
/// or fitted, as [`run_tables_with`] decides for all of them and a fits task of
/// the cluster for its own: with `reuse`, the newest stored final block with the
/// block's key lines is its match; every block without a match, and its neighbours,
/// are fitted ([`decide`]). A block's decision takes the matches of the blocks up to
/// two away only, so only those are looked for.
pub(crate) fn plan_blocks(
    job: &InstrumentJob,
    layout: &BlockLayout,
    parents: &[InputRef],
    reuse: bool,
    want: std::ops::Range<usize>,
) -> Result<Vec<PlannedBlock>, PipelineError> {
    let (sc, inst, cfg) = (job.sc, job.inst, job.cfg);
    let n = layout.len();
    let want = want.start.min(n)..want.end.min(n);
    let w = want.start.saturating_sub(2)..(want.end + 2).min(n);
    let spans = &layout.spans[w.clone()];
    let keys: Vec<Vec<(String, String)>> = spans
        .iter()
        .map(|s| block_key(parents, s, &layout.orbits, layout.limit, cfg))
        .collect();
    // The stored blocks with these key lines, newest first, and their fits' edges:
    // every stored table read for all blocks (as `reprocess` always did), those of
    // the window's days only for a window.
    let stored_all = if reuse {
        let every = w == (0..n);
        let firsts: Vec<NaiveDate> = spans.iter().map(|s| s.first_day).collect();
        calstore::list_where(&calstore::cal_dir(job.out, sc, inst), sc, inst, |d| {
            every || d.is_some_and(|d| firsts.binary_search(&d).is_ok())
        })?
    } else {
        Vec::new()
    };
    // A match: the header's key lines are the block's, or a fit under the block's
    // key lines gave the stored rows (the catalogue's memo, with that fit's edges).
    let found: Vec<Option<(StoredTable, FitEdges, Option<String>)>> = spans
        .iter()
        .zip(&keys)
        .map(|(s, key)| {
            let key_sha = key_sha256(key);
            stored_all.iter().rev().find_map(|t| {
                let h = |k: &str| t.table.header_value(k);
                if t.block != Some(s.first_day)
                    || h("kind") != Some(crate::types::TableKind::Final.as_str())
                {
                    return None;
                }
                if has_key_lines(&t.table, key) {
                    let e = FitEdges::parse(h(FIT_EDGES_KEY)?)?;
                    return Some((t.clone(), e, h(EDGES_KEY).map(String::from)));
                }
                let (fe, edges) = job.known?.block_fit(job.out, &t.path, &key_sha)?;
                Some((t.clone(), FitEdges::parse(fe)?, Some(edges.to_string())))
            })
        })
        .collect();
    drop(stored_all);
    let bounds: Vec<(i64, i64)> = spans.iter().map(|s| (s.start, s.end)).collect();
    let lines: Vec<Option<(Option<&str>, FitEdges)>> = found
        .iter()
        .map(|f| f.as_ref().map(|(_, e, l)| (l.as_deref(), *e)))
        .collect();
    let refit = decide(&bounds, &lines, &cfg.compress);
    drop(lines);
    Ok(keys
        .into_iter()
        .zip(found)
        .zip(refit)
        .skip(want.start - w.start)
        .take(want.len())
        .map(|((key, stored), refit)| PlannedBlock {
            key,
            stored: if refit {
                None
            } else {
                stored.map(|(t, e, _)| (t, e))
            },
        })
        .collect())
}

/// Which blocks are fitted, given each block's stored match (its `edges` header line
/// and its fit's edges; `bounds`: each block's [start, end)): every block without a
/// match and its neighbours. A match is kept only if its edges are what its
/// neighbours' matches give now (it may have been stored beside another fit of a
/// neighbour); otherwise it is fitted too, and so are its neighbours.
///
/// A match is checked only while it and both neighbours have one, and those do not
/// change before it is dropped, so a block's decision depends on the matches of
/// the blocks up to two away: any window holding those gives it.
fn decide(
    bounds: &[(i64, i64)],
    found: &[Option<(Option<&str>, FitEdges)>],
    cc: &compress::CompressConfig,
) -> Vec<bool> {
    let n = found.len();
    let mut have: Vec<bool> = found.iter().map(Option::is_some).collect();
    loop {
        let mut refit = vec![false; n];
        for k in (0..n).filter(|&k| !have[k]) {
            for r in &mut refit[k.saturating_sub(1)..(k + 2).min(n)] {
                *r = true;
            }
        }
        let stale: Vec<usize> = (0..n)
            .filter(|&k| !refit[k])
            .filter(|&k| {
                let Some((line, own)) = &found[k] else {
                    return false;
                };
                let side = |j: Option<usize>, left: bool| -> BlockEdge {
                    let Some((j, (_, other))) = j
                        .filter(|&j| have[j])
                        .and_then(|j| found[j].as_ref().map(|x| (j, x)))
                    else {
                        return BlockEdge::Open;
                    };
                    if left {
                        join((bounds[j].1, other), (bounds[k].0, own), cc)
                    } else {
                        join((bounds[k].1, own), (bounds[j].0, other), cc)
                    }
                };
                let now = [
                    side(k.checked_sub(1), true),
                    side((k + 1 < n).then_some(k + 1), false),
                ];
                *line != Some(edges_text(&now).as_str())
            })
            .collect();
        if stale.is_empty() {
            return refit;
        }
        for k in stale {
            have[k] = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    /// A block's reuse decision from a window of blocks up to two away on each side
    /// is the decision over all blocks: random stored matches (some missing, some
    /// whose edges line no longer fits their neighbours), every window.
    #[test]
    fn a_window_of_blocks_decides_as_all_of_them() {
        let cc = compress::CompressConfig::default();
        let day = 86_400 * S;
        let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut rnd = |m: u64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed % m
        };
        let levels = [0.0, 0.004, 0.05, f64::NAN];
        let mut fitted_somewhere = 0;
        let mut reused_somewhere = 0;
        for _ in 0..300 {
            let n = 3 + rnd(10) as usize;
            // Contiguous blocks, with now and then a gap of a day.
            let mut bounds = Vec::new();
            let mut t = 0;
            for _ in 0..n {
                if rnd(8) == 0 {
                    t += day;
                }
                bounds.push((t, t + 2 * day));
                t += 2 * day;
            }
            let edges: Vec<FitEdges> = (0..n)
                .map(|_| {
                    let mut v = || [levels[rnd(4) as usize], levels[rnd(3) as usize]];
                    FitEdges {
                        at_start: v(),
                        before_end: v(),
                        at_end: v(),
                        break_at: [rnd(6) == 0, rnd(6) == 0],
                    }
                })
                .collect();
            let has: Vec<bool> = (0..n).map(|_| rnd(5) != 0).collect();
            // The edges line each stored block holds: as its neighbours' give it now,
            // or (stored beside another fit of a neighbour) another.
            let lines: Vec<String> = (0..n)
                .map(|k| {
                    let side = |j: Option<usize>, left: bool| match j {
                        Some(j) if has[j] && left => {
                            join((bounds[j].1, &edges[j]), (bounds[k].0, &edges[k]), &cc)
                        }
                        Some(j) if has[j] => {
                            join((bounds[k].1, &edges[k]), (bounds[j].0, &edges[j]), &cc)
                        }
                        _ => BlockEdge::Open,
                    };
                    let mut e = [
                        side(k.checked_sub(1), true),
                        side((k + 1 < n).then_some(k + 1), false),
                    ];
                    if rnd(4) == 0 {
                        e[rnd(2) as usize] = BlockEdge::Step { seam_nt: 0.5 };
                    }
                    edges_text(&e)
                })
                .collect();
            let found: Vec<Option<(Option<&str>, FitEdges)>> = (0..n)
                .map(|k| has[k].then(|| (Some(lines[k].as_str()), edges[k])))
                .collect();
            let all = decide(&bounds, &found, &cc);
            fitted_somewhere += all.iter().filter(|&&r| r).count();
            reused_somewhere += all.iter().filter(|&&r| !r).count();
            for a in 0..n {
                for b in a + 1..(a + 4).min(n + 1) {
                    let w = a.saturating_sub(2)..(b + 2).min(n);
                    let part = decide(&bounds[w.clone()], &found[w.clone()], &cc);
                    assert_eq!(
                        &part[a - w.start..b - w.start],
                        &all[a..b],
                        "blocks {a}..{b} of {n}: {has:?} {lines:?}"
                    );
                }
            }
        }
        assert!(fitted_somewhere > 300 && reused_somewhere > 300);
    }
}
