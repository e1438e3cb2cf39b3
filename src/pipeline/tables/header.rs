//! The lines of a final block's header: the key lines that decide whether a stored
//! block is what fitting again would give, and the figures, jumps, eclipses, edges and
//! σ the block states; read back for the run's summaries.

use super::blocks::{context_orbits, own_parents, parent_of, BlockSpan, BLOCK_EPOCH};
use super::{BlockEdge, OrbitTableStats};
use crate::io::calstore;
use crate::orbit::Orbit;
use crate::pipeline::spincal_orbit::OrbitSpan;
use crate::pipeline::Config;
use crate::provenance::InputRef;
use crate::table::{CalRow, CalTable};
use crate::tempmodel::{self, Jump};
use crate::time::Tt2000;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One eclipse as the tables stage reports it (the table's `eclipses` header line,
/// `reprocess --json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EclipseReport {
    /// First loss of sunlight and full sunlight again (penumbra entry and exit), UTC.
    pub start: String,
    pub end: String,
    pub start_tt2000: i64,
    pub end_tt2000: i64,
    /// From first to last loss of light, in the umbra, in the penumbra (both sides), s.
    pub duration_s: f64,
    pub umbra_s: f64,
    pub penumbra_s: f64,
    /// Least illuminated fraction (0 with an umbra).
    pub min_illumination: f64,
    /// An ephemeris gap or end cuts it.
    pub truncated: bool,
    /// A dT_S/dt stretch overlaps it, so it drives the model's eclipse response.
    pub thermal: bool,
    /// The dT_S/dt stretch's start − the half-light entry and its end − the
    /// half-light exit, s (None without a stretch).
    pub stretch_entry_s: Option<f64>,
    pub stretch_exit_s: Option<f64>,
}

impl EclipseReport {
    pub fn of(e: &tempmodel::ModelEclipse) -> Self {
        let s = &e.shadow;
        let sec = |d: i64| d as f64 * 1e-9;
        EclipseReport {
            start: Tt2000(s.start).to_string(),
            end: Tt2000(s.end).to_string(),
            start_tt2000: s.start,
            end_tt2000: s.end,
            duration_s: s.duration_s(),
            umbra_s: s.umbra_s(),
            penumbra_s: s.penumbra_s(),
            min_illumination: s.min_illumination,
            truncated: s.truncated,
            thermal: e.thermal,
            stretch_entry_s: e.stretch.map(|st| sec(st.0 - s.half_light_entry())),
            stretch_exit_s: e.stretch.map(|st| sec(st.1 - s.half_light_exit())),
        }
    }
}

/// Header key of the eclipse list (JSON of [`EclipseReport`]s).
pub(super) const ECLIPSES_KEY: &str = "eclipses";

pub(super) fn jumps_text(j: &[Jump]) -> String {
    let v: Vec<String> = j
        .iter()
        .map(|x| {
            format!(
                "{} orbit {}->{} dO1 {:+.4}±{:.4} dO2 {:+.4}±{:.4} nT",
                Tt2000(x.t),
                x.orbit_before,
                x.orbit_after,
                x.d[0],
                x.sigma[0],
                x.d[1],
                x.sigma[1]
            )
        })
        .collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join("; ")
    }
}

/// Header keys whose values decide a final block: its inputs (the prior and the
/// dynamic offsets products of the orbits it is fitted on, whose own records carry
/// the L1 hashes), the parameters, the software, and the span modelled. A stored
/// block with equal values is what fitting again would give ([`run_tables_with`]
/// takes it with `reuse`).
pub(super) fn block_key(
    parents: &[InputRef],
    span: &BlockSpan,
    orbits: &[Orbit],
    limit: Option<(i64, i64)>,
    cfg: &Config,
) -> Vec<(String, String)> {
    let sel = &orbits[span.sel.clone()];
    let parents_text: Vec<String> = own_parents(parents, span, orbits)
        .map(|p| format!("{} sha256:{}", p.path, p.sha256))
        .collect();
    // The fitted orbits with their extents: a partial orbit at an archive end has no
    // product, so its extent stands for it.
    let fitted: Vec<String> = sel
        .iter()
        .map(|o| {
            if parent_of(parents, o.number).is_some() {
                o.number.to_string()
            } else {
                format!("{} [{}, {})", o.number, o.start_tt2000_ns, o.end_tt2000_ns)
            }
        })
        .collect();
    let mut span_text = format!(
        "block {} ({} days), orbits {}",
        span.first_day,
        span.days,
        fitted.join(" ")
    );
    if let Some((a, b)) = limit {
        span_text.push_str(&format!(", samples in [{}, {})", Tt2000(a), Tt2000(b)));
    }
    vec![
        ("parents".into(), parents_text.join(" ")),
        (
            "parameters".into(),
            serde_json::json!({"tempmodel": cfg.tempmodel, "compress": cfg.compress, "tables": cfg.tables, "spincal": cfg.spincal}).to_string(),
        ),
        ("span".into(), span_text),
        (
            "software".into(),
            format!(
                "fgmcal {} {}",
                env!("CARGO_PKG_VERSION"),
                env!("FGMCAL_SOURCE_REVISION")
            ),
        ),
    ]
}

/// Whether a stored block's header holds exactly these key lines.
pub(super) fn has_key_lines(t: &CalTable, key: &[(String, String)]) -> bool {
    key.iter()
        .all(|(k, v)| t.header_value(k) == Some(v.as_str()))
}

/// SHA-256 of a block's key lines, as the catalogue's memo of a fit names them.
pub(crate) fn key_sha256(key: &[(String, String)]) -> String {
    let text: String = key.iter().map(|(k, v)| format!("{k}: {v}\n")).collect();
    crate::io::hash::sha256_hex(text.as_bytes())
}

/// Header key of the per-orbit figures of a block's parts (JSON of [`PartStats`]).
pub const ORBIT_STATS_KEY: &str = "orbit_stats";

/// Header key of what a block's own fit gives at its edges ([`FitEdges`]), which a
/// neighbour's pin takes when the block is not fitted again.
pub(super) const FIT_EDGES_KEY: &str = "fit_edges";

/// Header key of how the block meets its neighbours.
pub(super) const EDGES_KEY: &str = "edges";

/// Header key of the block fit's response time constants and coupling.
pub(super) const RESPONSE_KEY: &str = "response";

/// Figures of the part of one orbit inside one block, as its header keeps them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartStats {
    pub orbit: i64,
    /// [from, to): the orbit's part in the block.
    pub from: i64,
    pub to: i64,
    pub rows: usize,
    pub max_deviation_nt: f64,
    pub jumps: usize,
    pub samples: u64,
    pub eclipse_samples: u64,
}

/// The per-orbit figures of the blocks' parts, orbit by orbit.
pub(super) fn merge_parts<'a>(
    parts: impl IntoIterator<Item = &'a PartStats>,
) -> Vec<OrbitTableStats> {
    let mut by: BTreeMap<i64, (usize, f64, usize, u64, u64)> = BTreeMap::new();
    for p in parts {
        let e = by.entry(p.orbit).or_default();
        e.0 += p.rows;
        e.1 = e.1.max(p.max_deviation_nt);
        e.2 += p.jumps;
        e.3 += p.samples;
        e.4 += p.eclipse_samples;
    }
    by.into_iter()
        .map(|(orbit, (rows, dev, jumps, ns, ne))| OrbitTableStats {
            orbit,
            rows,
            max_deviation_nt: dev,
            jumps,
            eclipse_fraction: if ns > 0 { ne as f64 / ns as f64 } else { 0.0 },
        })
        .collect()
}

/// A block's own fit at its edges: o(t) at the start, 1 ns before the end and at
/// the end, and whether a forced break falls at the start, at the end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct FitEdges {
    pub(crate) at_start: [f64; 2],
    pub(crate) before_end: [f64; 2],
    pub(crate) at_end: [f64; 2],
    pub(crate) break_at: [bool; 2],
}

impl FitEdges {
    /// `a b; a b; a b; s e`: f64 in their shortest exact form (NaN as `NaN`).
    pub(super) fn text(&self) -> String {
        let p = |v: [f64; 2]| format!("{} {}", v[0], v[1]);
        format!(
            "{}; {}; {}; {} {}",
            p(self.at_start),
            p(self.before_end),
            p(self.at_end),
            u8::from(self.break_at[0]),
            u8::from(self.break_at[1])
        )
    }

    pub(super) fn parse(v: &str) -> Option<FitEdges> {
        let parts: Vec<&str> = v.split(';').map(str::trim).collect();
        let pair = |s: &str| -> Option<[f64; 2]> {
            let mut it = s.split_whitespace().map(|x| x.parse::<f64>());
            let v = [it.next()?.ok()?, it.next()?.ok()?];
            it.next().is_none().then_some(v)
        };
        let [a, b, c, d] = parts.as_slice() else {
            return None;
        };
        let flags = pair(d)?;
        Some(FitEdges {
            at_start: pair(a)?,
            before_end: pair(b)?,
            at_end: pair(c)?,
            break_at: [flags[0] != 0.0, flags[1] != 0.0],
        })
    }
}

/// The eclipses a final table's header lists (empty for tables written before the list).
pub fn eclipses_of(table: &CalTable) -> Vec<EclipseReport> {
    table
        .header_value(ECLIPSES_KEY)
        .and_then(|v| serde_json::from_str::<Vec<EclipseReport>>(v).ok())
        .unwrap_or_default()
}

/// The eclipses of every block of a final table set, in time order.
pub fn eclipses_of_set(set: &calstore::TableSet) -> Vec<EclipseReport> {
    let mut v: Vec<EclipseReport> = set
        .tables
        .iter()
        .flat_map(|t| eclipses_of(&t.table))
        .collect();
    v.sort_by_key(|e| e.start_tt2000);
    v.dedup();
    v
}

/// The jumps and per-orbit figures of a final table set, from its blocks' headers.
pub fn summary_of_set(set: &calstore::TableSet) -> (usize, Vec<OrbitTableStats>) {
    let mut parts: Vec<PartStats> = Vec::new();
    let mut jumps = 0;
    for t in &set.tables {
        jumps += match t.table.header_value("jumps") {
            None | Some("none") => 0,
            Some(v) => v.split("; ").count(),
        };
        if let Some(p) = t
            .table
            .header_value(ORBIT_STATS_KEY)
            .and_then(|v| serde_json::from_str::<Vec<PartStats>>(v).ok())
        {
            parts.extend(p);
        }
    }
    (jumps, merge_parts(&parts))
}

/// How a block meets its neighbours, as its header states it.
pub(super) fn edges_text(e: &[BlockEdge; 2]) -> String {
    let one = |e: &BlockEdge| match e {
        BlockEdge::Open => "open".to_string(),
        BlockEdge::Pinned { o, seam_nt } => format!("pinned {} {} seam {}", o[0], o[1], seam_nt),
        BlockEdge::Step { seam_nt } => format!("step seam {seam_nt}"),
    };
    format!("{}; {}", one(&e[0]), one(&e[1]))
}

/// The header key stating what O1_sigma, O2_sigma hold.
pub(crate) const SIGMA_KEY: &str = "sigma";

/// The `sigma` line of a final block's header: what the columns hold, the model's
/// terms, the bound of the stored σ and the block's largest σ per axis.
pub(super) fn sigma_text(cfg: &Config, rows: &[CalRow]) -> String {
    let (m, b) = (&cfg.tempmodel.sigma, &cfg.compress.sigma);
    let max = |a: usize| {
        rows.iter()
            .filter_map(|r| r.sigma.map(|s| s[a]))
            .fold(0.0f64, f64::max)
    };
    format!(
        "1-sigma of O1 O2 in nT, linear between rows like O; model: the fit's covariance x {} \
         (scaled by the residual scatter), windows' spread x {}, local misfit of the good \
         intervals (+-{} s), whole jumps inside their open time spans (>= {} s), coupling \
         sigma_kappa*|B_z| x {}; stored: an envelope >= the model's sigma and <= \
         (1 + {})*sigma + {} nT or {} nT, plus {} x the rms of the table's deviation from \
         the model over each row's two segments, in quadrature; max {:.4} {:.4} nT",
        m.stat_scale,
        m.window_spread,
        m.misfit_half_s,
        m.jump_span_min_s,
        m.coupling_scale,
        b.rel,
        b.abs_nt,
        b.free_nt,
        b.dev_scale,
        max(0),
        max(1)
    )
}

/// The `method` line of a final block's header, from the parameters it was made with.
/// Which parameters the final table determines in flight and which it takes from
/// the prior (docs/spin-harmonics.md §6).
pub(super) const PARAMETERS_KEY: &str = "determined";
pub const IN_FLIGHT_KEY: &str = "in_flight";

pub(super) fn parameters_text(cfg: &Config) -> String {
    let sc = &cfg.spincal;
    let harmonics = if sc.enabled {
        format!(
            "low range G2/G1 (G1, G2), orthogonality (dPhi1, dPhi2), U3a, U3b from the spin \
             harmonics over {} orbits{}, where they differ from the prior by more than {} \
             sigma; a new row where a value would move from its row's by more than the \
             larger of its sigma and the step that leaves {} nT of field error at the \
             intervals' spin-plane field (in_flight line); ",
            sc.window_orbits,
            if sc.thermal {
                format!(
                    " as a line in T_S (slopes over {} orbits where they differ from 0 by \
                     more than {} sigma)",
                    sc.slope_window_orbits, sc.slope_nsigma
                )
            } else {
                String::new()
            },
            sc.nsigma,
            sc.row_tolerance_nt
        )
    } else {
        String::new()
    };
    format!(
        "in flight: O1 O2 (temperature model); {harmonics}dTheta1 dTheta2 as the prior's \
         plus the spin-axis coupling; from the prior: G3, O3, sqrt(G1*G2), dPhi1 + dPhi2{}, \
         and every parameter of the high range",
        if sc.enabled {
            ""
        } else {
            ", G2/G1, dPhi2 - dPhi1, U3a, U3b"
        }
    )
}

/// One orbit's entry of a final table's `in_flight` line: the low-range values in
/// force (None: the prior's) at `t_ref_degc`, their slope along T_S and their σ
/// (G2/G1, orthogonality °, U3a, U3b; docs/spin-harmonics.md §6).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InFlightEntry {
    pub from: String,
    pub to: String,
    pub values: Option<[f64; 4]>,
    pub sigma: [Option<f64>; 4],
    #[serde(default)]
    pub t_ref_degc: Option<f64>,
    #[serde(default)]
    pub slope_per_degc: Option<[f64; 4]>,
    /// The 1σ of the slopes as estimated (a slope within `spincal.slope_nsigma` of
    /// them is 0 in `slope_per_degc`).
    #[serde(default)]
    pub slope_sigma_per_degc: [Option<f64>; 4],
    /// The prior's values the estimate started from.
    #[serde(default)]
    pub prior: Option<[f64; 4]>,
}

impl InFlightEntry {
    /// [from, to) as TT2000 (None where a time does not parse).
    pub fn span(&self) -> Option<(Tt2000, Tt2000)> {
        Some((
            Tt2000::parse_utc(&self.from).ok()?,
            Tt2000::parse_utc(&self.to).ok()?,
        ))
    }
}

/// The entries of a final table's `in_flight` header line (none without one).
pub fn in_flight_of(table: &crate::table::CalTable) -> serde_json::Result<Vec<InFlightEntry>> {
    match table.header_value(IN_FLIGHT_KEY) {
        Some(v) => serde_json::from_str(v),
        None => Ok(Vec::new()),
    }
}

/// The `in_flight` entries of every block of a final table, in time order, each
/// orbit once (neighbouring blocks both list the orbits across their edge: the
/// first block's), and one message per block whose line does not parse.
pub fn in_flight_of_set(set: &calstore::TableSet) -> (Vec<InFlightEntry>, Vec<String>) {
    let (mut entries, mut errors) = (Vec::new(), Vec::new());
    for t in &set.tables {
        match in_flight_of(&t.table) {
            Ok(v) => entries.extend(v),
            Err(e) => errors.push(format!(
                "{}: header line {IN_FLIGHT_KEY}: {e}",
                t.path.display()
            )),
        }
    }
    // A stable sort keeps the first block's entry of an orbit first.
    entries.sort_by_key(|e| e.span().map(|s| s.0 .0));
    entries.dedup_by(|b, a| a.from == b.from);
    (entries, errors)
}

/// The in-flight values and their σ of the orbits reaching [start, end), JSON.
pub(super) fn in_flight_text(
    in_flight: &[OrbitSpan],
    start: i64,
    end: i64,
) -> serde_json::Result<String> {
    let fin = |x: f64| x.is_finite().then_some(x);
    let v: Vec<InFlightEntry> = in_flight
        .iter()
        .filter(|o| o.end > start && o.start < end)
        .map(|o| InFlightEntry {
            from: Tt2000(o.start).to_string(),
            to: Tt2000(o.end).to_string(),
            values: o.low.map(|v| v.values()),
            sigma: o.sigma.map(fin),
            t_ref_degc: fin(o.t_ref),
            slope_per_degc: o.low.map(|_| o.slope),
            slope_sigma_per_degc: o.slope_sigma.map(fin),
            prior: o.prior.iter().all(|x| x.is_finite()).then_some(o.prior),
        })
        .collect();
    serde_json::to_string(&v)
}

pub(super) fn method_text(cfg: &Config) -> String {
    let tm = &cfg.tempmodel;
    let hinges = if tm.cooling_hinges_degc_s.is_empty() {
        ""
    } else {
        ", the sunlit cooling hinges"
    };
    let coupling = if tm.coupling {
        " and the spin-axis coupling"
    } else {
        ""
    };
    format!(
        "temperature model: o^A(T_S) ({} degC bins) plus the lagged eclipse response \
         ({} temperature and {} cooling-rate drive terms; eclipses from the ephemeris, cut \
         at the dT_S/dt stretches){hinges}{coupling}, on {}-orbit \
         windows, jumps normalised (in-orbit ones placed to a spin), mapped through \
         T_S(t), compressed to connected linear segments within {} nT, widened where the \
         model's own sigma is large (by {}*sigma in quadrature, at most {}x); one block of {} UTC days (from \
         {BLOCK_EPOCH}), fitted on its orbits and {} more on each side, compressed alone, \
         pinned to the mean of both fits at the edges it shares",
        tm.a_bin_width,
        tm.response_terms,
        tm.response_rate_terms,
        tm.block_orbits,
        cfg.compress.tolerance_nt,
        cfg.compress.sigma.widen,
        1.0 + cfg.compress.sigma.widen_max,
        cfg.tables.block_days,
        context_orbits(cfg)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::Config;

    /// The in_flight line reads back as written (NaN as none), and the run
    /// report's summary takes each orbit once across the blocks that list it.
    #[test]
    fn in_flight_entries_read_back_and_sum_up() {
        let h = 3_600_000_000_000i64;
        let prior = [1.001, 90.3, 1.2e-3, 6.1e-3];
        let with = OrbitSpan {
            start: 0,
            end: 24 * h,
            low: Some(crate::spincal::Observed {
                gain_ratio: 1.001 + 1e-4,
                orthogonality_deg: 90.3 - 0.02,
                u3: [1.2e-3 + 3e-5, 6.1e-3],
            }),
            sigma: [6e-6, 4e-4, 9e-6, 9e-6],
            t_ref: 21.5,
            slope: [1.2e-5, 0.0, -8e-6, 0.0],
            slope_sigma: [1e-6, 5e-5, 2e-6, 2e-6],
            prior,
        };
        let without = OrbitSpan {
            start: 24 * h,
            end: 48 * h,
            low: None,
            sigma: [8e-6, f64::NAN, 1e-5, 1e-5],
            t_ref: f64::NAN,
            slope: [0.0; 4],
            slope_sigma: [f64::NAN; 4],
            prior,
        };
        let spans = [with, without];
        let block = |a: i64, b: i64| calstore::StoredTable {
            path: "x.csv".into(),
            version: crate::types::Version(1, 0, 0),
            sha256: String::new(),
            table: CalTable {
                header: vec![(
                    IN_FLIGHT_KEY.to_string(),
                    in_flight_text(&spans, a, b).unwrap(),
                )],
                rows: vec![],
            },
            block: None,
        };
        // Both blocks reach the second orbit.
        let set = calstore::TableSet {
            tables: vec![block(0, 30 * h), block(30 * h, 48 * h)],
        };
        let e = in_flight_of(&set.tables[0].table).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].span(), Some((Tt2000(0), Tt2000(24 * h))));
        assert_eq!(e[0].slope_per_degc, Some(with.slope));
        assert_eq!(e[0].t_ref_degc, Some(21.5));
        assert_eq!(e[1].values, None);
        assert_eq!(e[1].sigma[1], None);
        assert_eq!(e[1].slope_per_degc, None);
        let sum = in_flight_summary_of_set(&set);
        assert_eq!(sum.len(), 4);
        assert_eq!((sum[0].orbits_in_flight, sum[0].orbits), (1, 2));
        assert!((sum[0].change_min.unwrap() - 1e-4).abs() < 1e-12);
        assert!((sum[1].change_max.unwrap() + 0.02).abs() < 1e-9);
        assert_eq!(sum[2].slope_max_abs, 8e-6);
        assert_eq!(sum[1].sigma_median, Some(4e-4));
        let line = in_flight_line(&sum).unwrap();
        assert!(line.starts_with("in flight in 1/2 orbits"), "{line}");
        assert!(
            line.contains("G2/G1 +1.0e-4…+1.0e-4 (σ 8.0e-6, slope ≤ 1.2e-5/°C)"),
            "{line}"
        );
        assert!(line.contains("U3b +0.0e0…+0.0e0"), "{line}");
    }

    #[test]
    fn method_line_follows_the_parameters() {
        let mut cfg = Config::default();
        let d = method_text(&cfg);
        assert!(d.contains("(1 degC bins)"), "{d}");
        assert!(
            d.contains("3 temperature and 2 cooling-rate drive terms"),
            "{d}"
        );
        assert!(d.contains("sunlit cooling hinges and the spin-axis coupling, on 7-orbit"));
        cfg.tempmodel.a_bin_width = 2.0;
        cfg.tempmodel.response_rate_terms = 0;
        cfg.tempmodel.block_orbits = 5;
        cfg.tempmodel.cooling_hinges_degc_s.clear();
        cfg.tempmodel.coupling = false;
        let m = method_text(&cfg);
        assert!(m.contains("(2 degC bins)"), "{m}");
        assert!(
            m.contains("3 temperature and 0 cooling-rate drive terms"),
            "{m}"
        );
        assert!(m.contains("stretches), on 5-orbit windows"), "{m}");
    }

    #[test]
    fn fit_edges_read_back_exactly() {
        let e = FitEdges {
            at_start: [0.1 + 0.2, -1.0 / 3.0],
            before_end: [f64::NAN, 2.5e-17],
            at_end: [-0.0, 1e300],
            break_at: [true, false],
        };
        let back = FitEdges::parse(&e.text()).unwrap();
        assert_eq!(back.text(), e.text());
        assert_eq!(back.at_start, e.at_start);
        assert!(back.before_end[0].is_nan() && back.break_at == e.break_at);
        assert!(FitEdges::parse("1 2; 3 4; 5").is_none());
    }
}

/// One in-flight value's change from the prior over a final table (the run
/// report): the value at each orbit's reference T_S against the prior it started
/// from, the slopes used, and the σ.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ParamChange {
    /// `G2/G1`, `orthogonality`, `U3a`, `U3b`.
    pub name: String,
    /// `1`, `deg`.
    pub unit: String,
    /// The prior's value (of the first orbit with an estimate).
    pub prior: Option<f64>,
    /// The smallest and largest change from the prior over the orbits in flight.
    pub change_min: Option<f64>,
    pub change_max: Option<f64>,
    /// The largest |slope| along T_S used, per °C (0: none).
    pub slope_max_abs: f64,
    /// The median 1σ of the orbits' values.
    pub sigma_median: Option<f64>,
    pub orbits_in_flight: usize,
    pub orbits: usize,
}

/// [`ParamChange`] of each value, from the blocks' `in_flight` lines (each orbit
/// once, [`in_flight_of_set`]; a line that does not parse is left out with a
/// warning); none where no block has the line.
pub fn in_flight_summary_of_set(set: &calstore::TableSet) -> Vec<ParamChange> {
    let (entries, errors) = in_flight_of_set(set);
    for e in errors {
        tracing::warn!("{e}");
    }
    if entries.is_empty() {
        return Vec::new();
    }
    let names = [
        ("G2/G1", "1"),
        ("orthogonality", "deg"),
        ("U3a", "1"),
        ("U3b", "1"),
    ];
    let fold = |v: &[f64], f: fn(f64, f64) -> f64| v.iter().copied().reduce(f);
    names
        .iter()
        .enumerate()
        .map(|(k, (name, unit))| {
            let changes: Vec<f64> = entries
                .iter()
                .filter_map(|e| Some(e.values?[k] - e.prior?[k]))
                .collect();
            let mut sigmas: Vec<f64> = entries.iter().filter_map(|e| e.sigma[k]).collect();
            sigmas.sort_by(f64::total_cmp);
            ParamChange {
                name: name.to_string(),
                unit: unit.to_string(),
                prior: entries.iter().find_map(|e| e.prior.map(|p| p[k])),
                change_min: fold(&changes, f64::min),
                change_max: fold(&changes, f64::max),
                slope_max_abs: entries
                    .iter()
                    .filter_map(|e| e.slope_per_degc.map(|s| s[k].abs()))
                    .fold(0.0, f64::max),
                sigma_median: sigmas.get(sigmas.len() / 2).copied(),
                orbits_in_flight: entries.iter().filter(|e| e.values.is_some()).count(),
                orbits: entries.len(),
            }
        })
        .collect()
}

/// One line of [`ParamChange`]s: `G2/G1 −1.2e-4…+3.0e-5 (σ 6.1e-6, slope ≤ 1.9e-5/°C); …`.
pub fn in_flight_line(v: &[ParamChange]) -> Option<String> {
    let first = v.first()?;
    let parts: Vec<String> = v
        .iter()
        .map(|p| {
            let range = match (p.change_min, p.change_max) {
                (Some(a), Some(b)) => format!("{a:+.1e}…{b:+.1e}"),
                _ => "prior kept".into(),
            };
            let unit = if p.unit == "deg" { "°" } else { "" };
            let sigma = p
                .sigma_median
                .map_or(String::new(), |s| format!("σ {s:.1e}{unit}"));
            let slope = if p.slope_max_abs > 0.0 {
                format!(", slope ≤ {:.1e}{unit}/°C", p.slope_max_abs)
            } else {
                String::new()
            };
            format!("{} {range}{unit} ({sigma}{slope})", p.name)
        })
        .collect();
    Some(format!(
        "in flight in {}/{} orbits, change from the prior: {}",
        first.orbits_in_flight,
        first.orbits,
        parts.join("; ")
    ))
}
