//! Same seed → byte-identical files whatever the thread count; another seed → other data.

use crate::support;

use fgmcal::sim::Phase;
use fgmcal::types::Instrument;
use std::collections::BTreeMap;
use std::path::Path;
use support::sim::*;

fn files(root: &Path) -> BTreeMap<String, Vec<u8>> {
    support::contents_under(root, |_| true)
        .into_iter()
        .map(|(k, v)| (k.display().to_string(), v))
        .collect()
}

#[test]
fn same_seed_same_bytes_any_thread_count() {
    let mut runs = Vec::new();
    for (threads, seed) in [(1usize, 7u64), (2, 7), (3, 7), (2, 8)] {
        let dir = tempfile::tempdir().unwrap();
        let mut c = cfg(
            dir.path(),
            Phase::P1x,
            "2016-07-01",
            2,
            &[1, 4],
            &[Instrument::Dfg],
        );
        c.seed = seed;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run(&c));
        runs.push((dir, files(&c.out)));
    }
    let (a, b, c, d) = (&runs[0].1, &runs[1].1, &runs[2].1, &runs[3].1);
    assert!(a.len() >= 2 * 2 * 2 + 2 + 2);
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, v) in a {
        assert!(b[k] == *v, "{k} differs between 1 and 2 threads");
        assert!(c[k] == *v, "{k} differs between 1 and 3 threads");
    }
    assert_eq!(a.keys().collect::<Vec<_>>(), d.keys().collect::<Vec<_>>());
    for (k, v) in a {
        assert!(d[k] != *v, "{k} is the same for seeds 7 and 8");
    }
}
