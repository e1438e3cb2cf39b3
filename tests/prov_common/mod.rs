//! A small copy of the committed test archive (its first days) and a reprocessed
//! output tree beside it, for the provenance and catalogue tests.
#![allow(dead_code)]

use fgmcal::catalogue::Catalogue;
use fgmcal::io::dataset::Format;
use fgmcal::l1::Archive;
use fgmcal::pipeline::reprocess::reprocess;
use fgmcal::pipeline::Config;
use std::path::{Path, PathBuf};

/// Days of testdata/sim1x copied: enough for three orbits and both tables.
pub const DAYS: [u32; 4] = [1, 2, 3, 4];

pub struct Tree {
    pub dir: PathBuf,
    pub l1: PathBuf,
    pub out: PathBuf,
    pub cfg: Config,
}

pub fn testdata() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/sim1x/l1")
}

/// Copy the first days and the prior into `<tmp>/<tag>/l1`, reprocess into
/// `<tmp>/<tag>/out` (NetCDF-4 only, to keep it small).
pub fn tree(tag: &str) -> Tree {
    let dir = std::env::temp_dir().join(format!("fgmcal-prov-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (l1, out) = (dir.join("l1"), dir.join("out"));
    let src = testdata().join("mms1/afg");
    let day_dir = l1.join("mms1/afg/srvy/l1/2016/07");
    std::fs::create_dir_all(&day_dir).unwrap();
    std::fs::create_dir_all(l1.join("mms1/afg/cal")).unwrap();
    std::fs::copy(
        src.join("cal/mms1_afg_prior_cal_v1.0.0.csv"),
        l1.join("mms1/afg/cal/mms1_afg_prior_cal_v1.0.0.csv"),
    )
    .unwrap();
    for d in DAYS {
        let name = format!("mms1_afg_srvy_l1_201607{d:02}_v1.0.0.nc");
        std::fs::copy(src.join("srvy/l1/2016/07").join(&name), day_dir.join(&name)).unwrap();
    }
    let mut cfg = Config::default();
    cfg.products.formats = vec![Format::Nc];
    let t = Tree { dir, l1, out, cfg };
    t.run();
    t
}

impl Tree {
    pub fn run(&self) {
        self.run_with(&self.cfg);
    }

    pub fn run_with(&self, cfg: &Config) {
        let archive = Archive::scan(&self.l1).unwrap();
        let r = reprocess(&archive, &self.out, &|_, _| true, cfg, &|_, _, _| {}).unwrap();
        assert!(r.errors.is_empty(), "{:?}", r.errors);
    }

    pub fn catalogue(&self) -> Catalogue {
        Catalogue::open_existing(&self.out)
            .unwrap()
            .expect("catalogue")
    }

    /// Every file under `out` whose relative path contains `pat`, sorted.
    pub fn find(&self, pat: &str) -> Vec<PathBuf> {
        fn walk(d: &Path, v: &mut Vec<PathBuf>) {
            for e in std::fs::read_dir(d).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    walk(&p, v);
                } else {
                    v.push(p);
                }
            }
        }
        let mut v = Vec::new();
        walk(&self.out, &mut v);
        v.retain(|p| p.to_string_lossy().contains(pat));
        v.sort();
        v
    }
}

impl Drop for Tree {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Flip one byte of a file in the middle; returns the original bytes.
pub fn flip_byte(p: &Path) -> Vec<u8> {
    let orig = std::fs::read(p).unwrap();
    let mut b = orig.clone();
    let i = b.len() / 2;
    b[i] ^= 0x01;
    std::fs::write(p, &b).unwrap();
    orig
}
