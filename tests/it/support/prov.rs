//! A small copy of the committed test archive (its first days) and a reprocessed
//! output tree beside it, for the provenance and catalogue tests.

use fgmcal::catalogue::Catalogue;
use fgmcal::io::dataset::Format;
use fgmcal::l1::Archive;
use fgmcal::pipeline::reprocess::reprocess;
use fgmcal::pipeline::Config;
use std::path::{Path, PathBuf};

pub struct Tree {
    pub dir: PathBuf,
    pub l1: PathBuf,
    pub out: PathBuf,
    pub cfg: Config,
}

/// `super::four_days` under `<tmp>/prov-<tag>`, reprocessed into its `out`
/// (NetCDF-4 only, to keep it small).
pub fn tree(tag: &str) -> Tree {
    let dir = super::tmpdir(&format!("prov-{tag}"));
    let (l1, out) = (super::four_days(&dir), dir.join("out"));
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

    /// Every file under `out` whose path contains `pat`, sorted.
    pub fn find(&self, pat: &str) -> Vec<PathBuf> {
        let mut v = super::files_under(&self.out);
        v.retain(|p| p.to_string_lossy().contains(pat));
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
