//! The dynamic-offset product: one NetCDF-4 file per instrument and orbit, one
//! record per interval (`schemas/offsets.json`).

use crate::io::nc::{self, Attr, Column};
use crate::io::IoError;
use crate::schema;
use crate::table::coverage::SampleRun;
use crate::types::{Instrument, Spacecraft};
use std::path::{Path, PathBuf};

/// The interval rows are the offsets stage's result; this product stores them.
pub use crate::offsets::IntervalRow;
use crate::offsets::SpinHarmonics;

/// The intervals of one orbit of one instrument.
#[derive(Clone, Debug, PartialEq)]
pub struct OrbitOffsets {
    pub spacecraft: Spacecraft,
    pub instrument: Instrument,
    pub orbit: i64,
    pub orbit_start: i64,
    pub orbit_end: i64,
    /// `code=name` pairs separated by `;`.
    pub reason_codes: String,
    pub provenance: String,
    pub rows: Vec<IntervalRow>,
    /// The runs of low-range samples in the orbit (None: a product written before
    /// they were recorded).
    pub low_runs: Option<Vec<SampleRun>>,
}

impl OrbitOffsets {
    pub fn file_name(&self, version: &str) -> String {
        file_name(self.spacecraft, self.instrument, self.orbit, version)
    }
}

/// `<sc>_<inst>_offsets_orbit<NNNNN>_v<version>.nc`.
pub fn file_name(sc: Spacecraft, inst: Instrument, orbit: i64, version: &str) -> String {
    format!("{sc}_{inst}_offsets_orbit{orbit:05}_v{version}.nc")
}

/// The version slot of one orbit's product: `<sc>_<inst>_offsets_orbit<NNNNN>`
/// under [`dir`], every version live or superseded.
pub fn slot(out: &Path, sc: Spacecraft, inst: Instrument, orbit: i64) -> crate::io::versions::Slot {
    crate::io::versions::Slot::new(
        out,
        &dir(out, sc, inst),
        &format!("{sc}_{inst}_offsets_orbit{orbit:05}"),
        "nc",
    )
}

/// The version in a product's file name (`…_v<X>.<Y>.<Z>.nc`).
pub fn version_of(path: &Path) -> Option<crate::types::Version> {
    let name = path.file_name()?.to_str()?;
    name.strip_suffix(".nc")?.rsplit_once("_v")?.1.parse().ok()
}

/// The live (newest) product of one orbit, if there is one.
pub fn live_path(out: &Path, sc: Spacecraft, inst: Instrument, orbit: i64) -> Option<PathBuf> {
    slot(out, sc, inst, orbit).newest_live().map(|(_, p)| p)
}

/// `<out>/<sc>/<inst>/offsets/`.
pub fn dir(out: &Path, sc: Spacecraft, inst: Instrument) -> PathBuf {
    out.join(sc.to_string()).join(inst.as_str()).join("offsets")
}

pub fn write(path: &Path, o: &OrbitOffsets) -> Result<(), IoError> {
    let r = &o.rows;
    let i64s = |f: fn(&IntervalRow) -> i64| r.iter().map(f).collect::<Vec<_>>();
    let f64s = |f: fn(&IntervalRow) -> f64| r.iter().map(f).collect::<Vec<_>>();
    let u8s = |f: fn(&IntervalRow) -> u8| r.iter().map(f).collect::<Vec<_>>();
    let u32s = |f: fn(&IntervalRow) -> u32| r.iter().map(f).collect::<Vec<_>>();
    let runs = o.low_runs.as_deref().unwrap_or(&[]);
    let cols_i = [
        ("t_center", i64s(|x| x.t_center)),
        ("t_start", i64s(|x| x.t_start)),
        ("t_end", i64s(|x| x.t_end)),
        ("orbit", i64s(|x| x.orbit)),
        ("low_run_first", runs.iter().map(|r| r.first).collect()),
        ("low_run_last", runs.iter().map(|r| r.last).collect()),
        ("low_run_n", runs.iter().map(|r| r.n as i64).collect()),
    ];
    let cols_f = [
        ("o1", f64s(|x| x.o[0])),
        ("o2", f64s(|x| x.o[1])),
        ("sigma1", f64s(|x| x.sigma[0])),
        ("sigma2", f64s(|x| x.sigma[1])),
        ("temp_sensor", f64s(|x| x.temp_sensor)),
        ("dtemp_dt", f64s(|x| x.dtemp_dt)),
        ("harm_s1", harm(r, |h| h.s[0])),
        ("harm_s2", harm(r, |h| h.s[1])),
        ("harm_s_sigma", harm(r, |h| h.s_sigma[0])),
        ("harm_e31", harm(r, |h| h.ez[0])),
        ("harm_e32", harm(r, |h| h.ez[1])),
        ("harm_e31_sigma", harm(r, |h| h.ez_sigma[0])),
        ("harm_e32_sigma", harm(r, |h| h.ez_sigma[1])),
        ("harm_bperp", harm(r, |h| h.bperp_nt)),
    ];
    let cols_u8 = [
        ("good", u8s(|x| u8::from(x.good))),
        ("reason", u8s(|x| x.reason)),
        ("roi", u8s(|x| u8::from(x.roi))),
        ("range", u8s(|x| x.range)),
    ];
    let cols_u32 = [
        ("n_samples", u32s(|x| x.n_samples)),
        ("n_spins", u32s(|x| x.n_spins)),
    ];
    let column = |name: &str| -> Option<Column<'_>> {
        if let Some((_, v)) = cols_i.iter().find(|(k, _)| *k == name) {
            return Some(Column::I64(v));
        }
        if let Some((_, v)) = cols_f.iter().find(|(k, _)| *k == name) {
            return Some(Column::F64(v));
        }
        if let Some((_, v)) = cols_u8.iter().find(|(k, _)| *k == name) {
            return Some(Column::U8(v));
        }
        cols_u32
            .iter()
            .find(|(k, _)| *k == name)
            .map(|(_, v)| Column::U32(v))
    };
    let fmt = |t: i64| crate::time::Tt2000(t).to_string();
    let globals = [
        ("spacecraft", Attr::Str(o.spacecraft.to_string())),
        ("instrument", Attr::Str(o.instrument.to_string())),
        ("orbit", Attr::I64(o.orbit)),
        ("orbit_start", Attr::Str(fmt(o.orbit_start))),
        ("orbit_end", Attr::Str(fmt(o.orbit_end))),
        ("reason_codes", Attr::Str(o.reason_codes.clone())),
        ("fgmcal_provenance", Attr::Str(o.provenance.clone())),
    ];
    nc::write_file(path, schema::offsets(), &globals, &column, Some(1))
}

pub fn read(path: &Path) -> Result<OrbitOffsets, IoError> {
    let f = nc::read_file(path, schema::offsets())?;
    let bad = |what: &str| IoError::Schema(format!("{}: {what}", path.display()));
    let sc = f
        .text("spacecraft")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad("no valid 'spacecraft' attribute"))?;
    let inst = f
        .text("instrument")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad("no valid 'instrument' attribute"))?;
    let orbit = match f.globals.get("orbit") {
        Some(Attr::I64(x)) => *x,
        _ => return Err(bad("no 'orbit' attribute")),
    };
    let time = |k: &str| -> Result<i64, IoError> {
        f.text(k)
            .and_then(|s| crate::time::Tt2000::parse_utc(s).ok())
            .map(|t| t.0)
            .ok_or_else(|| bad(&format!("no valid '{k}' attribute")))
    };
    let col = |k: &str| bad(&format!("variable {k} missing or mistyped"));
    let tc = f.i64("t_center").ok_or_else(|| col("t_center"))?;
    let n = tc.len();
    let get_i = |k: &str| f.i64(k).filter(|v| v.len() == n).ok_or_else(|| col(k));
    let get_f = |k: &str| f.f64(k).filter(|v| v.len() == n).ok_or_else(|| col(k));
    let get_u8 = |k: &str| f.u8(k).filter(|v| v.len() == n).ok_or_else(|| col(k));
    let get_u32 = |k: &str| f.u32(k).filter(|v| v.len() == n).ok_or_else(|| col(k));
    let (ts, te, ob) = (get_i("t_start")?, get_i("t_end")?, get_i("orbit")?);
    let (o1, o2, s1, s2) = (
        get_f("o1")?,
        get_f("o2")?,
        get_f("sigma1")?,
        get_f("sigma2")?,
    );
    let (tt, dt) = (get_f("temp_sensor")?, get_f("dtemp_dt")?);
    let (good, reason, roi, range) = (
        get_u8("good")?,
        get_u8("reason")?,
        get_u8("roi")?,
        get_u8("range")?,
    );
    let (ns, nsp) = (get_u32("n_samples")?, get_u32("n_spins")?);
    let harmonics = read_harmonics(&f, n, nsp).map_err(col)?;
    let low_runs = match (
        f.i64("low_run_first"),
        f.i64("low_run_last"),
        f.i64("low_run_n"),
    ) {
        (None, None, None) => None,
        (Some(a), Some(b), Some(c)) if a.len() == b.len() && a.len() == c.len() => Some(
            a.iter()
                .zip(b)
                .zip(c)
                .map(|((&first, &last), &n)| SampleRun {
                    first,
                    last,
                    n: n.max(0) as u64,
                })
                .collect(),
        ),
        _ => {
            return Err(bad(
                "low_run_first, low_run_last and low_run_n must come together, of one length",
            ))
        }
    };
    let rows = (0..n)
        .map(|i| IntervalRow {
            t_center: tc[i],
            t_start: ts[i],
            t_end: te[i],
            o: [o1[i], o2[i]],
            sigma: [s1[i], s2[i]],
            good: good[i] != 0,
            reason: reason[i],
            temp_sensor: tt[i],
            dtemp_dt: dt[i],
            orbit: ob[i],
            roi: roi[i] != 0,
            range: range[i],
            n_samples: ns[i],
            n_spins: nsp[i],
            harmonics: harmonics[i],
        })
        .collect();
    Ok(OrbitOffsets {
        spacecraft: sc,
        instrument: inst,
        orbit,
        orbit_start: time("orbit_start")?,
        orbit_end: time("orbit_end")?,
        reason_codes: f.text("reason_codes").unwrap_or("").to_string(),
        provenance: f.text("fgmcal_provenance").unwrap_or("").to_string(),
        rows,
        low_runs,
    })
}

/// One harmonic value per interval, NaN where the interval has none.
fn harm(r: &[IntervalRow], f: fn(&SpinHarmonics) -> f64) -> Vec<f64> {
    r.iter()
        .map(|x| x.harmonics.as_ref().map_or(f64::NAN, f))
        .collect()
}

/// The harmonics of every interval: all None in a product of schema 1.1.0 or older
/// (no `harm_*` variables); Err names a variable missing beside the others.
fn read_harmonics(
    f: &nc::SchemaFile,
    n: usize,
    spins: &[u32],
) -> Result<Vec<Option<SpinHarmonics>>, &'static str> {
    const NAMES: [&str; 8] = [
        "harm_s1",
        "harm_s2",
        "harm_s_sigma",
        "harm_e31",
        "harm_e32",
        "harm_e31_sigma",
        "harm_e32_sigma",
        "harm_bperp",
    ];
    let cols: Vec<Option<&[f64]>> = NAMES
        .iter()
        .map(|k| f.f64(k).filter(|v| v.len() == n))
        .collect();
    if cols.iter().all(|c| c.is_none()) {
        return Ok(vec![None; n]);
    }
    let mut v: Vec<&[f64]> = Vec::with_capacity(NAMES.len());
    for (k, c) in NAMES.iter().zip(&cols) {
        v.push(c.ok_or(*k)?);
    }
    Ok((0..n)
        .map(|i| {
            v[0][i].is_finite().then(|| SpinHarmonics {
                s: [v[0][i], v[1][i]],
                s_sigma: [v[2][i], v[2][i]],
                ez: [v[3][i], v[4][i]],
                ez_sigma: [v[5][i], v[6][i]],
                bperp_nt: v[7][i],
                n_spins: spins[i] as usize,
            })
        })
        .collect())
}
