//! `fgmcal audit`: a product's lineage down to the L1 files and the prior, every
//! file of it that is present hashed again and compared with the record.

use super::layout::{classify, infer_out_root, rel_string, FileKind, Root};
use super::{Catalogue, CatalogueError};
use crate::l1::{parse_l1_name, parse_prior_name};
use crate::provenance::{self, InputRef, Record, RecordForm, TableRef};
use serde::Serialize;
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

/// Where recorded paths are resolved. Unset roots are inferred: the output root
/// from the audited file's place in the output layout, the L1 root from the
/// catalogue's newest run.
#[derive(Clone, Debug, Default)]
pub struct AuditOptions {
    pub l1_root: Option<PathBuf>,
    pub out_root: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Ok,
    /// Present, with another SHA-256 than recorded.
    Mismatch,
    /// Not found where the record says.
    Missing,
    /// Its archive root is unknown (give `--l1` / `--out`).
    Unresolved,
    /// No readable provenance record, or one that breaks the schema.
    BadRecord,
    /// Two records of the same file disagree.
    Inconsistent,
}

impl Status {
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Mismatch => "MISMATCH",
            Status::Missing => "MISSING",
            Status::Unresolved => "UNRESOLVED",
            Status::BadRecord => "BAD RECORD",
            Status::Inconsistent => "INCONSISTENT",
        }
    }
}

/// One file of a lineage tree.
#[derive(Clone, Debug, Serialize)]
pub struct Node {
    /// `l2pre`, `l2`, `offsets`, `table`, `l1`, `prior` or `file`.
    pub role: String,
    /// As recorded (relative to `root`), or as given on the command line.
    pub path: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub root: Option<Root>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recorded_sha256: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub found_sha256: Option<String>,
    pub status: Status,
    #[serde(skip_serializing_if = "String::is_empty")]
    pub detail: String,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub children: Vec<Node>,
}

/// A node that is not `ok`, named by the audited file it was found under.
#[derive(Clone, Debug, Serialize)]
pub struct Problem {
    pub audited: String,
    pub role: String,
    pub path: String,
    pub status: Status,
    pub detail: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct AuditReport {
    pub ok: bool,
    /// Files hashed (each once, however often it appears).
    pub files_hashed: usize,
    pub trees: Vec<Node>,
    pub problems: Vec<Problem>,
}

struct Auditor {
    opts: AuditOptions,
    hashes: HashMap<PathBuf, Result<String, String>>,
    catalogues: HashMap<PathBuf, Option<Catalogue>>,
}

fn node(role: &str, path: &str) -> Node {
    Node {
        role: role.to_string(),
        path: path.to_string(),
        root: None,
        file: None,
        recorded_sha256: None,
        found_sha256: None,
        status: Status::Ok,
        detail: String::new(),
        children: vec![],
    }
}

fn role_of(path: &str) -> &'static str {
    let name = path.rsplit('/').next().unwrap_or(path);
    if parse_l1_name(name).is_some() {
        "l1"
    } else if parse_prior_name(name).is_some() {
        "prior"
    } else {
        match classify(path).map(|f| f.kind) {
            Some(FileKind::Offsets { .. }) => "offsets",
            Some(FileKind::Table) => "table",
            Some(FileKind::Product { .. }) => "product",
            None => "file",
        }
    }
}

impl Auditor {
    fn hash(&mut self, p: &Path) -> Result<String, String> {
        self.hashes
            .entry(p.to_path_buf())
            .or_insert_with(|| {
                provenance::hash_file(p)
                    .map(|(h, _)| h)
                    .map_err(|e| e.to_string())
            })
            .clone()
    }

    fn catalogue(&mut self, out: &Path) -> Option<&Catalogue> {
        self.catalogues
            .entry(out.to_path_buf())
            .or_insert_with(|| Catalogue::open_existing(out).ok().flatten())
            .as_ref()
    }

    fn l1_root(&mut self, out: Option<&Path>) -> Option<PathBuf> {
        if let Some(r) = &self.opts.l1_root {
            return Some(r.clone());
        }
        self.catalogue(out?)?.last_l1_root().ok().flatten()
    }

    /// Resolve `path` under its root and compare its hash with `sha`.
    fn reference(&mut self, role: &str, path: &str, sha: &str, out: Option<&Path>) -> Node {
        let mut n = node(role, path);
        let root = Root::of(path);
        n.root = Some(root);
        n.recorded_sha256 = Some(sha.to_string());
        let base = match root {
            Root::L1 => self.l1_root(out),
            Root::Out => out.map(Path::to_path_buf),
        };
        let Some(base) = base else {
            n.status = Status::Unresolved;
            n.detail = match root {
                Root::L1 => "L1 root unknown: give --l1 ROOT (or audit under an output tree whose catalogue recorded it)".into(),
                Root::Out => "output root unknown: give --out ROOT".into(),
            };
            return n;
        };
        let mut file = base.join(path);
        // A superseded file of the output tree keeps its relative path under
        // `superseded/` (OUTPUT contract §1): an old product's parents are there.
        let moved = base.join("superseded").join(path);
        if root == Root::Out && !file.is_file() && moved.is_file() {
            file = moved;
        }
        n.file = Some(file.clone());
        if !file.is_file() {
            n.status = Status::Missing;
            n.detail = format!("not found: {}", file.display());
            return n;
        }
        match self.hash(&file) {
            Ok(h) if h == sha => n.found_sha256 = Some(h),
            Ok(h) => {
                n.status = Status::Mismatch;
                n.detail = format!("sha256 recorded {sha}, file has {h}");
                n.found_sha256 = Some(h);
            }
            Err(e) => {
                n.status = Status::Missing;
                n.detail = format!("{}: {e}", file.display());
            }
        }
        n
    }

    /// The parent nodes of a record: its L1 inputs, prior and tables.
    fn record_children(&mut self, r: &Record, out: Option<&Path>) -> Vec<Node> {
        let mut v: Vec<Node> = r.inputs.iter().map(|i| self.input(i, out)).collect();
        if let Some(p) = &r.prior {
            v.push(self.input(p, out));
        }
        for t in &r.tables {
            v.push(self.table(t, out));
        }
        v
    }

    fn input(&mut self, i: &InputRef, out: Option<&Path>) -> Node {
        let role = role_of(&i.path);
        let mut n = self.reference(role, &i.path, &i.sha256, out);
        if role == "offsets" && n.status != Status::Missing && n.status != Status::Unresolved {
            if let Some(f) = n.file.clone() {
                match provenance::read_record(&f) {
                    Ok(r) => n.children = self.record_children(&r, out),
                    Err(e) => {
                        let mut b = node("offsets", &i.path);
                        b.status = Status::BadRecord;
                        b.detail = e.to_string();
                        n.children.push(b);
                    }
                }
            }
        }
        n
    }

    /// A table: its own hash, then its parents (the record's, or the table
    /// header's where the record names none; both must agree).
    fn table(&mut self, t: &TableRef, out: Option<&Path>) -> Node {
        let mut n = self.reference("table", &t.path, &t.sha256, out);
        n.detail = if n.detail.is_empty() {
            format!("{} {}", t.id, t.kind)
        } else {
            format!("{} {}: {}", t.id, t.kind, n.detail)
        };
        let header = match (&n.status, &n.file) {
            (Status::Ok | Status::Mismatch, Some(f)) => table_header_parents(f),
            _ => None,
        };
        let parents: Vec<InputRef> = match (&header, t.parents.is_empty()) {
            (Some(Ok(h)), false) => {
                let a: BTreeSet<(String, String)> = h.iter().cloned().collect();
                let b: BTreeSet<(String, String)> = t
                    .parents
                    .iter()
                    .map(|p| (p.path.clone(), p.sha256.clone()))
                    .collect();
                if a != b && n.status == Status::Ok {
                    n.status = Status::Inconsistent;
                    n.detail = format!(
                        "{}: the product's record and the table header name different parents",
                        t.id
                    );
                }
                t.parents.clone()
            }
            (Some(Ok(h)), true) => h
                .iter()
                .map(|(p, s)| InputRef {
                    path: p.clone(),
                    size: 0,
                    sha256: s.clone(),
                    data_version: String::new(),
                })
                .collect(),
            (Some(Err(e)), _) => {
                if n.status == Status::Ok {
                    n.status = Status::BadRecord;
                    n.detail = format!("{}: {e}", t.id);
                }
                t.parents.clone()
            }
            (None, _) => t.parents.clone(),
        };
        n.children = parents.iter().map(|p| self.input(p, out)).collect();
        n
    }

    fn audit(&mut self, file: &Path) -> Node {
        let shown = file.display().to_string();
        let inferred = infer_out_root(file);
        let out = self
            .opts
            .out_root
            .clone()
            .or_else(|| inferred.as_ref().map(|(r, _)| r.clone()));
        let rel = out.as_ref().and_then(|o| {
            let a = std::path::absolute(file).ok()?;
            let o = std::path::absolute(o).ok()?;
            rel_string(a.strip_prefix(o).ok()?)
        });
        let kind = rel.as_deref().and_then(classify).map(|f| f.kind);
        if let Some(FileKind::Table) = kind {
            // A table audited on its own: its header is its record.
            let rel = rel.unwrap_or_default();
            let sha = self.hash(file).unwrap_or_default();
            let name = file
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let t = TableRef {
                id: name.trim_end_matches(".csv").replace("_v", "@"),
                version: String::new(),
                kind: String::new(),
                path: rel,
                sha256: sha,
                parents: vec![],
                rows_sha256: None,
            };
            let mut n = self.table(&t, out.as_deref());
            n.path = shown;
            return n;
        }
        let record = match provenance::read_record(file) {
            Ok(r) => r,
            Err(e) => {
                let mut n = node("file", &shown);
                n.status = Status::BadRecord;
                n.detail = e.to_string();
                return n;
            }
        };
        let role = match (&kind, record.form()) {
            (Some(FileKind::Product { level, .. }), _) => level.clone(),
            (_, RecordForm::Offsets) => "offsets".into(),
            _ => "product".into(),
        };
        let mut n = node(&role, &shown);
        n.file = Some(file.to_path_buf());
        n.root = out.as_ref().map(|_| Root::Out);
        // The file itself: its data against the record (NetCDF-4 is read back into
        // the product model), and its bytes against the catalogue's row.
        if record.form() == RecordForm::Product && file.extension().is_some_and(|e| e == "nc") {
            match crate::io::dataset::read_nc(file) {
                Ok(p) => {
                    let h = provenance::data_hash(&p);
                    if h != record.data_sha256 {
                        n.status = Status::Mismatch;
                        n.detail = format!(
                            "data variables hash to {h}, the record says data_sha256 {}",
                            record.data_sha256
                        );
                    }
                }
                Err(e) => {
                    n.status = Status::BadRecord;
                    n.detail = format!("cannot read the data back: {e}");
                }
            }
        }
        if let (Some(o), Some(rel)) = (out.clone(), rel) {
            let row = self
                .catalogue(&o)
                .and_then(|c| c.product(&rel).ok().flatten());
            if let Some((row, _)) = row {
                n.recorded_sha256 = Some(row.file_sha256.clone());
                let h = self.hash(file);
                if let Ok(h) = &h {
                    n.found_sha256 = Some(h.clone());
                }
                if h.as_ref().ok() != Some(&row.file_sha256) && n.status == Status::Ok {
                    n.status = Status::Mismatch;
                    n.detail = format!(
                        "file sha256 differs from the catalogue's ({}), registered when it was written",
                        row.file_sha256
                    );
                }
            }
        }
        n.children = self.record_children(&record, out.as_deref());
        n
    }
}

/// A table file's header parents (None if the file cannot be read).
fn table_header_parents(f: &Path) -> Option<Result<Vec<(String, String)>, String>> {
    let text = std::fs::read_to_string(f).ok()?;
    let v = crate::io::calcsv::header(&text)
        .into_iter()
        .find(|(k, _)| k == "parents")
        .map(|(_, v)| v)
        .unwrap_or_default();
    Some(provenance::table_parents(&v).map_err(|e| e.in_file(f).to_string()))
}

fn collect(audited: &str, n: &Node, out: &mut Vec<Problem>) {
    // A file met again in one tree (an L1 day read directly and through the
    // offsets) is reported once.
    let seen = out
        .iter()
        .any(|p| p.audited == audited && p.path == n.path && p.detail == n.detail);
    if n.status != Status::Ok && !seen {
        out.push(Problem {
            audited: audited.to_string(),
            role: n.role.clone(),
            path: n.path.clone(),
            status: n.status,
            detail: n.detail.clone(),
        });
    }
    for c in &n.children {
        collect(audited, c, out);
    }
}

/// Audit each file: its lineage tree and every problem found in it.
pub fn audit_files(files: &[PathBuf], opts: &AuditOptions) -> AuditReport {
    let mut a = Auditor {
        opts: opts.clone(),
        hashes: HashMap::new(),
        catalogues: HashMap::new(),
    };
    let trees: Vec<Node> = files.iter().map(|f| a.audit(f)).collect();
    let mut problems = Vec::new();
    for t in &trees {
        collect(&t.path, t, &mut problems);
    }
    AuditReport {
        ok: problems.is_empty(),
        files_hashed: a.hashes.len(),
        trees,
        problems,
    }
}

/// Products made with table `spec` (`<sc>_<inst>_cal_<YYYYMMDD>@X.Y.Z`, a block; or
/// `<sc>_<inst>_cal@X.Y.Z`, a whole-span table of an older tree), from the catalogue.
pub fn products_with_table(
    out: &Path,
    spec: &str,
) -> Result<Vec<super::ProductRow>, CatalogueError> {
    let (id, version) = spec.split_once('@').ok_or_else(|| CatalogueError::File {
        path: PathBuf::from(spec),
        what: "not a table id: expected <sc>_<inst>_cal_<YYYYMMDD>@X.Y.Z (a block, named by its first day), e.g. mms1_afg_cal_20160702@1.2.0".into(),
    })?;
    let cat = Catalogue::open_existing(out)?.ok_or_else(|| CatalogueError::File {
        path: out.join(super::FILE_NAME),
        what:
            "no catalogue; fix: `fgmcal catalogue rebuild --out <out>` makes one from the products"
                .into(),
    })?;
    cat.products_with_table(id, version)
}
