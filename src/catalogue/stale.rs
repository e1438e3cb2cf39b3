//! `fgmcal stale`: the current products whose inputs, tables, parameters or
//! software have been superseded, with the reasons: the reprocessing plan.

use super::layout::Root;
use super::{Catalogue, CatalogueError, ProductRow};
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
    let chosen = |path: &str| -> Option<String> {
        let a = archive.as_ref()?;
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
    };
    let mut hashes: HashMap<PathBuf, Option<String>> = HashMap::new();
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
        if let (Some(root), Some(_)) = (&l1_root, &archive) {
            for i in cat.inputs_of(p.id)? {
                if i.root != Root::L1.as_str() {
                    continue;
                }
                let f = root.join(&i.path);
                let h = hashes
                    .entry(f.clone())
                    .or_insert_with(|| provenance::hash_file(&f).ok().map(|x| x.0))
                    .clone();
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
                if let Some(c) = chosen(&i.path) {
                    if c != i.path {
                        reasons.push(Reason {
                            rule: "input",
                            detail: format!("{} is superseded by {c}", i.path),
                        });
                    }
                }
            }
        }
        for t in cat.tables_of(p.id)? {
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
        if p.parameters_sha256 != params_sha {
            let recorded = serde_json::from_str::<serde_json::Value>(&record_text)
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
        found.push((p, reasons));
    }
    // A table whose parents are stale or changed would come out otherwise when
    // made again, so the products made with it are stale too.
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
    for (p, reasons) in &mut found {
        for t in cat.tables_of(p.id)? {
            if let std::collections::hash_map::Entry::Vacant(slot) = table_reason.entry(t.id) {
                let mut why = None;
                for par in cat.parents_of(t.id)? {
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
                    } else if let Some(root) = &l1_root {
                        let f = root.join(&par.path);
                        let h = hashes
                            .entry(f.clone())
                            .or_insert_with(|| provenance::hash_file(&f).ok().map(|x| x.0))
                            .clone();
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
    report.stale = found
        .into_iter()
        .filter(|(_, r)| !r.is_empty())
        .map(|(product, reasons)| StaleProduct { product, reasons })
        .collect();
    Ok(report)
}

/// The stale products of `out`, after reconciling its catalogue with the tree.
pub fn stale_tree(out: &Path, opts: &StaleOptions) -> Result<StaleReport, CatalogueError> {
    let (cat, _) = super::refresh(out)?;
    stale(&cat, opts)
}
