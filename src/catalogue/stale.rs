//! `fgmcal stale`: the current products whose inputs, tables, parameters or
//! software have been superseded, with the reasons: the reprocessing plan.

use super::layout::Root;
use super::{Catalogue, CatalogueError, ProductRow, TableRow};
use crate::l1::{parse_l1_name, parse_prior_name, Archive};
use crate::provenance::{self, Software};
use crate::types::Version;
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub struct StaleOptions {
    /// Where the L1 inputs are re-hashed; default: the catalogue's newest run's.
    pub l1_root: Option<PathBuf>,
    /// The parameters a run would use now (`pipeline::Config` as JSON).
    pub parameters: serde_json::Value,
    /// The software a run would use now.
    pub software: Software,
}

#[derive(Clone, Debug, Serialize)]
pub struct Reason {
    /// `input`, `table`, `parameters` or `software`.
    pub rule: &'static str,
    pub detail: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct StaleProduct {
    #[serde(flatten)]
    pub product: ProductRow,
    pub reasons: Vec<Reason>,
}

#[derive(Clone, Debug, Serialize)]
pub struct StaleReport {
    /// Current products looked at.
    pub checked: usize,
    pub stale: Vec<StaleProduct>,
    pub notes: Vec<String>,
}

/// Leaf paths where two JSON values differ (at most `max`).
/// Leaf paths where two JSON values differ (at most `max`).
pub fn json_diff(a: &serde_json::Value, b: &serde_json::Value, max: usize) -> Vec<String> {
    let mut out = Vec::new();
    diff(a, b, "", &mut out, max);
    out
}

fn diff(a: &serde_json::Value, b: &serde_json::Value, at: &str, out: &mut Vec<String>, max: usize) {
    use serde_json::Value::Object;
    if out.len() >= max || a == b {
        return;
    }
    match (a, b) {
        (Object(x), Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let n = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => diff(p, q, &n, out, max),
                    _ => out.push(n),
                }
            }
        }
        _ => out.push(if at.is_empty() {
            "(all)".into()
        } else {
            at.to_string()
        }),
    }
}

/// What the checks of one catalogue share: the archive as a run would choose from
/// it now, and the hashes of the L1 files already read.
struct Check<'a> {
    cat: &'a Catalogue,
    opts: &'a StaleOptions,
    l1_root: Option<PathBuf>,
    archive: Option<Archive>,
    hashes: HashMap<PathBuf, Option<String>>,
}

/// The stale current products of the tree whose catalogue is `cat`.
pub fn stale(cat: &Catalogue, opts: &StaleOptions) -> Result<StaleReport, CatalogueError> {
    let mut notes = Vec::new();
    let l1_root = match &opts.l1_root {
        Some(r) => Some(r.clone()),
        None => cat.last_l1_root()?,
    };
    // The archive as a run would choose from it now: a newer L1 version or prior
    // supersedes the recorded one.
    let archive = match &l1_root {
        Some(r) => match Archive::scan(r) {
            Ok(a) => Some(a),
            Err(e) => {
                notes.push(format!(
                    "{}: cannot scan the L1 archive ({e}); inputs not checked",
                    r.display()
                ));
                None
            }
        },
        None => {
            notes.push("L1 root unknown (give --l1 ROOT): inputs not checked".into());
            None
        }
    };
    let mut check = Check {
        cat,
        opts,
        l1_root,
        archive,
        hashes: HashMap::new(),
    };
    let tables = cat.tables()?;
    let params_sha = provenance::parameters_sha256(&opts.parameters);
    let mut report = StaleReport {
        checked: 0,
        stale: vec![],
        notes,
    };
    let mut found: Vec<(ProductRow, Vec<Reason>)> = Vec::new();
    for (p, record_text) in cat.products()? {
        if !p.current {
            continue;
        }
        report.checked += 1;
        let mut reasons = Vec::new();
        check.input_reasons(&p, &mut reasons)?;
        check.table_reasons(&p, &tables, &mut reasons)?;
        check.run_reasons(&p, &record_text, &params_sha, &mut reasons);
        found.push((p, reasons));
    }
    check.parent_reasons(&mut found)?;
    report.stale = found
        .into_iter()
        .filter(|(_, r)| !r.is_empty())
        .map(|(product, reasons)| StaleProduct { product, reasons })
        .collect();
    Ok(report)
}

impl Check<'_> {
    /// The archive's path (relative to its root) of the file a run would choose now
    /// for the day or prior of `path`.
    fn chosen(&self, path: &str) -> Option<String> {
        let a = self.archive.as_ref()?;
        let name = path.rsplit('/').next()?;
        let p = if let Some(n) = parse_l1_name(name) {
            &a.days
                .get(&(n.spacecraft, n.instrument))?
                .get(&n.date)?
                .path
        } else {
            let (sc, inst, _) = parse_prior_name(name)?;
            &a.priors.get(&(sc, inst))?.path
        };
        super::layout::rel_string(p.strip_prefix(&a.root).ok()?)
    }

    /// The sha256 of an L1 file now (None: gone), read once per check.
    fn hash(&mut self, f: PathBuf) -> Option<String> {
        self.hashes
            .entry(f.clone())
            .or_insert_with(|| provenance::hash_file(&f).ok().map(|x| x.0))
            .clone()
    }

    /// The L1 inputs: gone, changed, or superseded in the archive.
    fn input_reasons(
        &mut self,
        p: &ProductRow,
        reasons: &mut Vec<Reason>,
    ) -> Result<(), CatalogueError> {
        let (Some(root), Some(_)) = (self.l1_root.clone(), &self.archive) else {
            return Ok(());
        };
        for i in self.cat.inputs_of(p.id)? {
            if i.root != Root::L1.as_str() {
                continue;
            }
            let f = root.join(&i.path);
            let h = self.hash(f);
            match h {
                None => reasons.push(Reason {
                    rule: "input",
                    detail: format!("{} is gone", i.path),
                }),
                Some(h) if h != i.sha256 => reasons.push(Reason {
                    rule: "input",
                    detail: format!(
                        "{} changed (sha256 {} recorded, {} now)",
                        i.path, i.sha256, h
                    ),
                }),
                Some(_) => {}
            }
            if let Some(c) = self.chosen(&i.path) {
                if c != i.path {
                    reasons.push(Reason {
                        rule: "input",
                        detail: format!("{} is superseded by {c}", i.path),
                    });
                }
            }
        }
        Ok(())
    }

    /// The tables: superseded by a newer version, or no longer in the tree.
    fn table_reasons(
        &self,
        p: &ProductRow,
        tables: &[TableRow],
        reasons: &mut Vec<Reason>,
    ) -> Result<(), CatalogueError> {
        for t in self.cat.tables_of(p.id)? {
            let v: Option<Version> = t.version.parse().ok();
            let newer = tables
                .iter()
                .filter(|x| x.present && x.table_id == t.table_id && x.kind == t.kind)
                .filter_map(|x| x.version.parse::<Version>().ok().map(|v| (v, x)))
                .filter(|(xv, _)| v.is_some_and(|v| *xv > v))
                .max_by_key(|(xv, _)| *xv);
            if let Some((nv, _)) = newer {
                reasons.push(Reason {
                    rule: "table",
                    detail: format!(
                        "{}@{} ({}) is superseded by {}@{nv}",
                        t.table_id, t.version, t.kind, t.table_id
                    ),
                });
            }
            if !t.present {
                reasons.push(Reason {
                    rule: "table",
                    detail: format!(
                        "{}@{} ({}) is no longer in the tree with the recorded sha256",
                        t.table_id, t.version, t.path
                    ),
                });
            }
        }
        Ok(())
    }

    /// The run: other parameters or other software.
    fn run_reasons(
        &self,
        p: &ProductRow,
        record_text: &str,
        params_sha: &str,
        reasons: &mut Vec<Reason>,
    ) {
        let opts = self.opts;
        if p.parameters_sha256 != params_sha {
            let recorded = serde_json::from_str::<serde_json::Value>(record_text)
                .ok()
                .map(|r| r["parameters"].clone())
                .unwrap_or_default();
            let mut d = Vec::new();
            diff(&recorded, &opts.parameters, "", &mut d, 6);
            reasons.push(Reason {
                rule: "parameters",
                detail: format!("differ from the current configuration at {}", d.join(", ")),
            });
        }
        if p.software_version != opts.software.version
            || p.software_revision != opts.software.revision
        {
            reasons.push(Reason {
                rule: "software",
                detail: format!(
                    "made by {} {} ({}), now {} ({})",
                    opts.software.name,
                    p.software_version,
                    p.software_revision,
                    opts.software.version,
                    opts.software.revision
                ),
            });
        }
    }

    /// A table whose parents are stale or changed would come out otherwise when
    /// made again, so the products made with it are stale too.
    fn parent_reasons(
        &mut self,
        found: &mut [(ProductRow, Vec<Reason>)],
    ) -> Result<(), CatalogueError> {
        let cat = self.cat;
        let by_path: HashMap<String, (String, bool)> = cat
            .products()?
            .into_iter()
            .map(|(p, _)| (p.path.clone(), (p.file_sha256.clone(), p.current)))
            .collect();
        let stale_paths: std::collections::HashSet<String> = found
            .iter()
            .filter(|(_, r)| !r.is_empty())
            .map(|(p, _)| p.path.clone())
            .collect();
        let mut table_reason: HashMap<i64, Option<String>> = HashMap::new();
        for (p, reasons) in found.iter_mut() {
            for t in cat.tables_of(p.id)? {
                if let std::collections::hash_map::Entry::Vacant(slot) = table_reason.entry(t.id) {
                    let why = self.parent_change(&by_path, &stale_paths, t.id)?;
                    slot.insert(why);
                }
                if let Some(Some(w)) = table_reason.get(&t.id) {
                    reasons.push(Reason {
                        rule: "table",
                        detail: format!("{}@{} ({}): {w}", t.table_id, t.version, t.kind),
                    });
                }
            }
        }
        Ok(())
    }

    /// Why a table's first changed parent makes it stale (None: none changed).
    fn parent_change(
        &mut self,
        by_path: &HashMap<String, (String, bool)>,
        stale_paths: &std::collections::HashSet<String>,
        table: i64,
    ) -> Result<Option<String>, CatalogueError> {
        let mut why = None;
        for par in self.cat.parents_of(table)? {
            let w = if par.root == Root::Out.as_str() {
                match by_path.get(&par.path) {
                    None => Some(format!("its parent {} is gone", par.path)),
                    Some((sha, _)) if *sha != par.sha256 => {
                        Some(format!("its parent {} has changed since", par.path))
                    }
                    Some(_) if stale_paths.contains(&par.path) => {
                        Some(format!("its parent {} is stale", par.path))
                    }
                    Some(_) => None,
                }
            } else if let Some(root) = self.l1_root.clone() {
                let f = root.join(&par.path);
                let h = self.hash(f);
                (h.as_deref() != Some(par.sha256.as_str()))
                    .then(|| format!("its parent {} has changed or is gone", par.path))
            } else {
                None
            };
            if w.is_some() {
                why = w;
                break;
            }
        }
        Ok(why)
    }
}

/// The stale products of `out`, after reconciling its catalogue with the tree.
pub fn stale_tree(out: &Path, opts: &StaleOptions) -> Result<StaleReport, CatalogueError> {
    let (cat, _) = super::refresh(out)?;
    stale(&cat, opts)
}
