//! Two versions of a daily product: samples matched by `Epoch`, per vector and
//! component the max and rms difference, flags, the other variables and globals.

use super::{DiffError, Span, SpanAcc, Stat};
use crate::io::dataset::{PData, PVar, Product};
use crate::time::Tt2000;
use serde::Serialize;
use std::collections::BTreeSet;
use std::path::Path;

#[derive(Clone, Debug, Serialize)]
pub struct ProductDiff {
    pub old: String,
    pub new: String,
    pub old_data_version: Option<String>,
    pub new_data_version: Option<String>,
    /// Global attributes in both files with different values.
    pub globals_changed: Vec<String>,
    pub globals_only_old: Vec<String>,
    pub globals_only_new: Vec<String>,
    pub samples: SampleMatch,
    pub vectors: Vec<VectorDiff>,
    pub flag: Option<FlagDiff>,
    /// The other variables whose values differ.
    pub others_changed: Vec<OtherDiff>,
    pub variables_only_old: Vec<String>,
    pub variables_only_new: Vec<String>,
    pub data_differs: bool,
    pub metadata_differs: bool,
}

/// How the `Epoch` records of the two files pair up.
#[derive(Clone, Debug, Serialize)]
pub struct SampleMatch {
    pub old: u64,
    pub new: u64,
    /// Epochs in both files.
    pub matched: u64,
    pub only_old: u64,
    pub only_new: u64,
    /// First and last epoch only one file has.
    pub unmatched: Option<Span>,
}

#[derive(Clone, Debug, Serialize)]
pub struct VectorDiff {
    pub old_name: String,
    pub new_name: String,
    /// Samples compared (matched epochs).
    pub compared: u64,
    pub only_old: u64,
    pub only_new: u64,
    /// Samples fill (or NaN) in one file and not in the other.
    pub fill_changed: u64,
    /// Samples with any component different (fill changes included).
    pub differing: u64,
    /// x, y, z, total.
    pub components: Vec<ComponentDiff>,
    pub affected: Option<Span>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ComponentDiff {
    pub component: String,
    /// Samples where both values are valid.
    pub n: u64,
    /// max |NEW − OLD|, nT.
    pub max_abs_nt: f64,
    /// Epoch of the largest difference (None if nothing was compared).
    pub max_at: Option<String>,
    pub rms_nt: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct FlagDiff {
    pub old_name: String,
    pub new_name: String,
    pub compared: u64,
    pub changed: u64,
    pub affected: Option<Span>,
}

#[derive(Clone, Debug, Serialize)]
pub struct OtherDiff {
    pub old_name: String,
    pub new_name: String,
    /// Matched records that differ, for variables on `Epoch`; None for the others
    /// (compared whole).
    pub changed_records: Option<u64>,
}

const FRAMES: [&str; 4] = ["gse", "gsm", "dmpa", "bcs"];
const COMPONENTS: [&str; 4] = ["x", "y", "z", "total"];

/// What a variable is whatever the file's prefix and level: `mms1_afg_b_gse_srvy_l2pre`
/// and `mms1_fgm_b_gse_srvy_l2` are both `b_gse`; names without `_srvy_` are their own.
fn quantity(name: &str) -> &str {
    match name.split_once("_srvy_") {
        Some((head, _)) => head.splitn(3, '_').nth(2).unwrap_or(head),
        None => name,
    }
}

fn is_vector(name: &str) -> bool {
    quantity(name)
        .strip_prefix("b_")
        .is_some_and(|f| FRAMES.contains(&f) && name.contains("_srvy_"))
}

/// Pairs the variables of two products: by name, else by quantity (once each).
fn pair_vars<'a>(old: &'a Product, new: &'a Product) -> Vec<(&'a PVar, &'a PVar)> {
    let mut used = vec![false; new.vars.len()];
    let mut pairs = Vec::new();
    let mut pending = Vec::new();
    for a in &old.vars {
        match new.vars.iter().position(|b| b.name == a.name) {
            Some(j) if !used[j] => {
                used[j] = true;
                pairs.push((a, &new.vars[j]));
            }
            _ => pending.push(a),
        }
    }
    for a in pending {
        let q = quantity(&a.name);
        if let Some(j) = (0..new.vars.len()).find(|&j| !used[j] && quantity(&new.vars[j].name) == q)
        {
            used[j] = true;
            pairs.push((a, &new.vars[j]));
        }
    }
    pairs
}

fn fill_f32(v: &PVar) -> Option<f32> {
    use crate::io::cdf::CdfValues as C;
    match v.attr("FILLVAL")? {
        C::Real4(x) | C::Float(x) => x.first().copied(),
        C::Real8(x) | C::Double(x) => x.first().map(|&y| y as f32),
        _ => None,
    }
}

/// A global attribute's entries, as text where they are text.
fn global_value(p: &Product, name: &str) -> Option<Vec<String>> {
    p.global(name).map(|e| {
        e.iter()
            .map(|v| v.as_text().unwrap_or_else(|| v.format_all(usize::MAX)))
            .collect()
    })
}

/// Epoch indices (old, new) of the matched samples, in time order, and the times
/// only one file has.
fn match_epochs(a: &[i64], b: &[i64]) -> (Vec<(usize, usize)>, Vec<i64>, Vec<i64>) {
    let order = |x: &[i64]| {
        let mut ix: Vec<usize> = (0..x.len()).collect();
        ix.sort_by_key(|&i| x[i]);
        ix
    };
    let (ia, ib) = (order(a), order(b));
    let (mut i, mut j) = (0, 0);
    let (mut pairs, mut only_a, mut only_b) = (Vec::new(), Vec::new(), Vec::new());
    while i < ia.len() && j < ib.len() {
        let (ta, tb) = (a[ia[i]], b[ib[j]]);
        if ta == tb {
            pairs.push((ia[i], ib[j]));
            i += 1;
            j += 1;
        } else if ta < tb {
            only_a.push(ta);
            i += 1;
        } else {
            only_b.push(tb);
            j += 1;
        }
    }
    only_a.extend(ia[i..].iter().map(|&k| a[k]));
    only_b.extend(ib[j..].iter().map(|&k| b[k]));
    (pairs, only_a, only_b)
}

/// Record `i` of `a` and record `j` of `b` (each `inner` values) are equal; NaN
/// equals NaN, values of different types never do. (Strings are only in the
/// small label variables, so copying them here costs nothing.)
fn record_eq(a: &PData, i: usize, b: &PData, j: usize, inner: usize) -> bool {
    fn eq<T: PartialEq>(
        x: &[T],
        i: usize,
        y: &[T],
        j: usize,
        n: usize,
        nan: fn(&T) -> bool,
    ) -> bool {
        match (x.get(i * n..(i + 1) * n), y.get(j * n..(j + 1) * n)) {
            (Some(p), Some(q)) => p.iter().zip(q).all(|(u, v)| u == v || (nan(u) && nan(v))),
            _ => false,
        }
    }
    fn no<T>(_: &T) -> bool {
        false
    }
    match (a, b) {
        (PData::Tt2000(x), PData::Tt2000(y))
        | (PData::I64(x), PData::I64(y))
        | (PData::Tt2000(x), PData::I64(y))
        | (PData::I64(x), PData::Tt2000(y)) => eq(x, i, y, j, inner, no),
        (PData::F32(x), PData::F32(y)) => eq(x, i, y, j, inner, |v| v.is_nan()),
        (PData::F64(x), PData::F64(y)) => eq(x, i, y, j, inner, |v| v.is_nan()),
        (PData::U32(x), PData::U32(y)) => eq(x, i, y, j, inner, no),
        (PData::U8(x), PData::U8(y)) => eq(x, i, y, j, inner, no),
        // CDF stores strings at a fixed width, padded with blanks.
        (PData::Str(x), PData::Str(y)) => {
            let pad = |s: &String| s.trim_end_matches([' ', '\0']).to_string();
            let (x, y): (Vec<String>, Vec<String>) =
                (x.iter().map(pad).collect(), y.iter().map(pad).collect());
            eq(&x, i, &y, j, inner, no)
        }
        _ => false,
    }
}

fn epoch_of<'a>(p: &'a Product, role: &'static str, path: &Path) -> Result<&'a [i64], DiffError> {
    match p.var("Epoch").map(|v| &v.data) {
        Some(PData::Tt2000(x)) | Some(PData::I64(x)) => Ok(x),
        _ => Err(DiffError::Input {
            role,
            path: path.to_path_buf(),
            detail: format!(
                "{}: no Epoch variable of TT2000 times: not an L2pre or L2 product",
                path.display()
            ),
        }),
    }
}

/// Record-varying on `Epoch`: the values per record, when the data divide evenly.
fn per_epoch(v: &PVar, n_epoch: usize) -> Option<usize> {
    let on_epoch = v.record_varying
        && (v.dims.first().is_some_and(|d| d == "Epoch")
            || v.attr("DEPEND_0").and_then(|x| x.as_text()).as_deref() == Some("Epoch"));
    (on_epoch && n_epoch > 0 && v.data.len().is_multiple_of(n_epoch))
        .then(|| v.data.len() / n_epoch)
}

/// Compare two products; `old_path`, `new_path` are for the report and messages.
pub fn diff_products(
    old_path: &Path,
    old: &Product,
    new_path: &Path,
    new: &Product,
) -> Result<ProductDiff, DiffError> {
    let (ta, tb) = (
        epoch_of(old, "OLD", old_path)?,
        epoch_of(new, "NEW", new_path)?,
    );
    let (pairs, only_a, only_b) = match_epochs(ta, tb);
    let mut unmatched = SpanAcc::default();
    only_a.iter().chain(&only_b).for_each(|&t| unmatched.add(t));
    let samples = SampleMatch {
        old: ta.len() as u64,
        new: tb.len() as u64,
        matched: pairs.len() as u64,
        only_old: only_a.len() as u64,
        only_new: only_b.len() as u64,
        unmatched: unmatched.span(),
    };

    let names =
        |p: &Product| -> BTreeSet<String> { p.globals.iter().map(|(k, _)| k.clone()).collect() };
    let (ga, gb) = (names(old), names(new));
    let globals_changed: Vec<String> = ga
        .intersection(&gb)
        .filter(|k| global_value(old, k) != global_value(new, k))
        .cloned()
        .collect();

    let var_pairs = pair_vars(old, new);
    let bad = |role: &'static str, path: &Path, v: &PVar, what: String| DiffError::Input {
        role,
        path: path.to_path_buf(),
        detail: format!("{}: variable {}: {what}", path.display(), v.name),
    };
    let mut vectors = Vec::new();
    let mut flag = None;
    let mut others_changed = Vec::new();
    for &(va, vb) in &var_pairs {
        if va.name == "Epoch" {
            continue;
        }
        if is_vector(&va.name) {
            let mut vals: [&[f32]; 2] = [&[], &[]];
            for (k, (role, path, v, t)) in [("OLD", old_path, va, ta), ("NEW", new_path, vb, tb)]
                .into_iter()
                .enumerate()
            {
                let PData::F32(x) = &v.data else {
                    let what = format!("{}: a field vector is float32", v.data.type_name());
                    return Err(bad(role, path, v, what));
                };
                if x.len() != 4 * t.len() {
                    let what = format!(
                        "{} values for {} epochs; a field vector has 4 per epoch (x, y, z, total)",
                        x.len(),
                        t.len()
                    );
                    return Err(bad(role, path, v, what));
                }
                vals[k] = x;
            }
            let [xa, xb] = vals;
            vectors.push(vector_diff(va, xa, vb, xb, ta, &pairs, &samples));
            continue;
        }
        let (ia, ib) = (per_epoch(va, ta.len()), per_epoch(vb, tb.len()));
        if quantity(&va.name) == "flag" {
            if let (PData::U32(fa), PData::U32(fb), Some(1), Some(1)) = (&va.data, &vb.data, ia, ib)
            {
                let mut span = SpanAcc::default();
                let mut changed = 0;
                for &(i, j) in &pairs {
                    if fa[i] != fb[j] {
                        changed += 1;
                        span.add(ta[i]);
                    }
                }
                flag = Some(FlagDiff {
                    old_name: va.name.clone(),
                    new_name: vb.name.clone(),
                    compared: pairs.len() as u64,
                    changed,
                    affected: span.span(),
                });
                continue;
            }
        }
        // Some(c): the variable differs, in c records (None: compared whole).
        let changed_records = match (ia, ib) {
            (Some(na), Some(nb)) if na == nb => {
                let c = pairs
                    .iter()
                    .filter(|&&(i, j)| !record_eq(&va.data, i, &vb.data, j, na))
                    .count() as u64;
                (c > 0).then_some(Some(c))
            }
            _ => {
                let same = va.data.len() == vb.data.len()
                    && record_eq(&va.data, 0, &vb.data, 0, va.data.len());
                (!same).then_some(None)
            }
        };
        if let Some(c) = changed_records {
            others_changed.push(OtherDiff {
                old_name: va.name.clone(),
                new_name: vb.name.clone(),
                changed_records: c,
            });
        }
    }
    let paired_a: BTreeSet<&str> = var_pairs.iter().map(|(a, _)| a.name.as_str()).collect();
    let paired_b: BTreeSet<&str> = var_pairs.iter().map(|(_, b)| b.name.as_str()).collect();
    let variables_only_old: Vec<String> = old
        .vars
        .iter()
        .filter(|v| !paired_a.contains(v.name.as_str()))
        .map(|v| v.name.clone())
        .collect();
    let variables_only_new: Vec<String> = new
        .vars
        .iter()
        .filter(|v| !paired_b.contains(v.name.as_str()))
        .map(|v| v.name.clone())
        .collect();

    let mut d = ProductDiff {
        old: old_path.display().to_string(),
        new: new_path.display().to_string(),
        old_data_version: old.global_text("Data_version"),
        new_data_version: new.global_text("Data_version"),
        globals_changed,
        globals_only_old: ga.difference(&gb).cloned().collect(),
        globals_only_new: gb.difference(&ga).cloned().collect(),
        samples,
        vectors,
        flag,
        others_changed,
        variables_only_old,
        variables_only_new,
        data_differs: false,
        metadata_differs: false,
    };
    d.data_differs = d.samples.only_old > 0
        || d.samples.only_new > 0
        || d.vectors.iter().any(|v| v.differing > 0)
        || d.flag.as_ref().is_some_and(|f| f.changed > 0)
        || !d.others_changed.is_empty()
        || !d.variables_only_old.is_empty()
        || !d.variables_only_new.is_empty();
    d.metadata_differs = !d.globals_changed.is_empty()
        || !d.globals_only_old.is_empty()
        || !d.globals_only_new.is_empty();
    Ok(d)
}

fn vector_diff(
    va: &PVar,
    xa: &[f32],
    vb: &PVar,
    xb: &[f32],
    ta: &[i64],
    pairs: &[(usize, usize)],
    samples: &SampleMatch,
) -> VectorDiff {
    let (fa, fb) = (fill_f32(va), fill_f32(vb));
    let invalid = |x: f32, fill: Option<f32>| x.is_nan() || Some(x) == fill;
    let mut st = [Stat::default(); 4];
    let mut span = SpanAcc::default();
    let (mut fill_changed, mut differing) = (0u64, 0u64);
    for &(i, j) in pairs {
        let (ra, rb) = (&xa[4 * i..4 * i + 4], &xb[4 * j..4 * j + 4]);
        let mut fill = false;
        let mut differs = false;
        for c in 0..4 {
            match (invalid(ra[c], fa), invalid(rb[c], fb)) {
                (false, false) => {
                    let d = f64::from(rb[c]) - f64::from(ra[c]);
                    st[c].add(d, ta[i]);
                    differs |= d != 0.0;
                }
                (true, true) => {}
                _ => fill = true,
            }
        }
        if fill {
            fill_changed += 1;
        }
        if fill || differs {
            differing += 1;
            span.add(ta[i]);
        }
    }
    VectorDiff {
        old_name: va.name.clone(),
        new_name: vb.name.clone(),
        compared: pairs.len() as u64,
        only_old: samples.only_old,
        only_new: samples.only_new,
        fill_changed,
        differing,
        components: COMPONENTS
            .iter()
            .zip(&st)
            .map(|(c, s)| ComponentDiff {
                component: (*c).into(),
                n: s.n,
                max_abs_nt: s.max,
                max_at: s.max_at.map(|t| Tt2000(t).to_string()),
                rms_nt: s.rms(),
            })
            .collect(),
        affected: span.span(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantities_ignore_prefix_and_level() {
        assert_eq!(quantity("mms1_afg_b_gse_srvy_l2pre"), "b_gse");
        assert_eq!(quantity("mms1_fgm_b_gse_srvy_l2"), "b_gse");
        assert_eq!(quantity("mms1_fgm_flag_srvy_l2"), "flag");
        assert_eq!(quantity("Epoch"), "Epoch");
        assert!(is_vector("mms2_dfg_b_dmpa_srvy_l2pre"));
        assert!(!is_vector("mms1_fgm_r_gse_srvy_l2"));
        assert!(!is_vector("label_b_gse"));
    }

    #[test]
    fn epochs_pair_whatever_the_order() {
        let (p, a, b) = match_epochs(&[3, 1, 2, 5], &[2, 3, 4]);
        assert_eq!(p, vec![(2, 0), (0, 1)]);
        assert_eq!(a, vec![1, 5]);
        assert_eq!(b, vec![4]);
    }
}
