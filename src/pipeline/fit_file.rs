//! One block of the final table between the cluster's two table stages: the file a
//! `fits` task leaves for the `tables` tasks of the block and of its neighbours
//! (`<out>/slurm/<run-id>/fits/<sc>_<inst>_<YYYYMMDD>.json`, docs/cluster.md). It
//! holds everything the block's compression and header take from its fit, so the
//! tables task stores what `reprocess` stores for the block. Every f64 reads back
//! bit for bit ([`Exact`]).

use super::spincal_orbit::OrbitSpan;
use super::tables::{BlockFit, BlockSpan, FitEdges};
use super::PipelineError;
use crate::orbit::Orbit;
use crate::provenance::InputRef;
use crate::shadow::Eclipse;
use crate::spincal::Observed;
use crate::table::coverage::SampleRun;
use crate::tempmodel::{Jump, ModelEclipse};
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::{Path, PathBuf};

pub const FIT_SCHEMA: &str = "fgmcal/block-fit/1";

/// An f64 that reads back with the same bits: a finite one as a JSON number (the
/// shortest form that parses back to it; serde_json parses it exactly with its
/// `float_roundtrip` feature), NaN and ±inf (which JSON has no number for) as their
/// bits, `"0x7ff8000000000000"`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Exact(pub f64);

impl Serialize for Exact {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.is_finite() {
            s.serialize_f64(self.0)
        } else {
            s.serialize_str(&format!("{:#018x}", self.0.to_bits()))
        }
    }
}

impl<'de> Deserialize<'de> for Exact {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Exact;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number, or the bits of a non-finite f64 as \"0x…\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Exact, E> {
                Ok(Exact(v))
            }
            // Integers are written with a fraction (`3.0`); taken anyway where exact.
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Exact, E> {
                let x = v as f64;
                if x as u64 == v {
                    Ok(Exact(x))
                } else {
                    Err(E::custom(format!("{v} is not exact as an f64")))
                }
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Exact, E> {
                let x = v as f64;
                if x as i64 == v {
                    Ok(Exact(x))
                } else {
                    Err(E::custom(format!("{v} is not exact as an f64")))
                }
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Exact, E> {
                let bits = v
                    .strip_prefix("0x")
                    .and_then(|h| u64::from_str_radix(h, 16).ok())
                    .ok_or_else(|| E::custom(format!("`{v}`: not the bits of an f64")))?;
                let x = f64::from_bits(bits);
                if x.is_finite() {
                    // A finite value is always a number: another form is not ours.
                    return Err(E::custom(format!("`{v}`: a finite f64 given as bits")));
                }
                Ok(Exact(x))
            }
        }
        d.deserialize_any(V)
    }
}

fn ex2(v: [f64; 2]) -> [Exact; 2] {
    [Exact(v[0]), Exact(v[1])]
}

fn f2(v: [Exact; 2]) -> [f64; 2] {
    [v[0].0, v[1].0]
}

fn exs(v: &[f64]) -> Vec<Exact> {
    v.iter().map(|&x| Exact(x)).collect()
}

fn fs(v: &[Exact]) -> Vec<f64> {
    v.iter().map(|x| x.0).collect()
}

/// One fitted block's file, or what its fits task decided instead.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FitFile {
    pub schema: String,
    pub run_id: String,
    pub spacecraft: Spacecraft,
    pub instrument: Instrument,
    pub first_day: NaiveDate,
    /// The block's key lines, header order (`tables::block_key`).
    pub key: Vec<(String, String)>,
    /// The block's parents as references: the prior, then the dynamic-offsets
    /// products of the orbits it is fitted on.
    pub parents: Vec<InputRef>,
    pub outcome: FitOutcome,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitOutcome {
    /// Taken as stored (a stored block with this run's key lines and edges): its path
    /// and what its own fit gave at its edges, for the neighbours' pins.
    Reused {
        path: PathBuf,
        fit_edges: Edges,
    },
    Fitted(Box<Fit>),
    /// The fit failed; the fits task reported why. The block and its neighbours get
    /// no final block.
    Failed {
        error: String,
    },
}

/// [`FitEdges`] in the file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Edges {
    pub at_start: [Exact; 2],
    pub before_end: [Exact; 2],
    pub at_end: [Exact; 2],
    pub break_at: [bool; 2],
}

impl Edges {
    pub(crate) fn of(e: &FitEdges) -> Self {
        let FitEdges {
            at_start,
            before_end,
            at_end,
            break_at,
        } = *e;
        Edges {
            at_start: ex2(at_start),
            before_end: ex2(before_end),
            at_end: ex2(at_end),
            break_at,
        }
    }

    pub(crate) fn get(&self) -> FitEdges {
        FitEdges {
            at_start: f2(self.at_start),
            before_end: f2(self.before_end),
            at_end: f2(self.at_end),
            break_at: self.break_at,
        }
    }
}

/// A block's fit ([`BlockFit`]) and the runs of low-range samples its compression
/// counts, in the file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Fit {
    pub days: u32,
    pub start: i64,
    pub end: i64,
    /// The fitted orbits, as indices into the span's orbits.
    pub sel: (usize, usize),
    pub orbit_numbers: Vec<i64>,
    pub own_orbits: Vec<Orbit>,
    pub pt: Vec<i64>,
    pub o: [Vec<Exact>; 2],
    /// σ of o(t) at the points.
    pub sigma: [Vec<Exact>; 2],
    pub breaks: Vec<i64>,
    pub edges: Edges,
    pub jumps: Vec<JumpFile>,
    /// [`BlockFit::sigma_spans`].
    #[serde(default)]
    pub sigma_spans: Vec<(i64, i64)>,
    pub eclipses: Vec<EclipseFile>,
    pub tau_s: [Exact; 2],
    pub coupling: [Exact; 2],
    pub coupling_sigma: [Exact; 2],
    /// [`BlockFit::in_flight`] (none in a file written before it existed).
    #[serde(default)]
    pub in_flight: Vec<InFlightFile>,
    /// [`BlockFit::temp`] and [`BlockFit::bperp`] (none in an older file).
    #[serde(default)]
    pub temp: Vec<Exact>,
    #[serde(default)]
    pub bperp: Vec<(i64, Exact)>,
    /// The runs of low-range samples overlapping the block's days.
    pub runs: Vec<SampleRun>,
}

/// One orbit's in-flight values in the file: G2/G1, orthogonality, U3a, U3b.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct InFlightFile {
    pub start: i64,
    pub end: i64,
    pub low: Option<[Exact; 4]>,
    pub sigma: [Exact; 4],
    /// [`OrbitSpan::t_ref`] and [`OrbitSpan::slope`] (NaN and 0 in an older file).
    #[serde(default = "nan_exact")]
    pub t_ref: Exact,
    #[serde(default)]
    pub slope: [Exact; 4],
    #[serde(default = "nan4")]
    pub slope_sigma: [Exact; 4],
    #[serde(default = "nan4")]
    pub prior: [Exact; 4],
}

fn nan4() -> [Exact; 4] {
    [Exact(f64::NAN); 4]
}

fn nan_exact() -> Exact {
    Exact(f64::NAN)
}

/// [`Jump`] in the file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct JumpFile {
    pub t: i64,
    pub orbit_before: i64,
    pub orbit_after: i64,
    pub d: [Exact; 2],
    pub sigma: [Exact; 2],
    pub t_lo: i64,
    pub t_hi: i64,
}

/// [`ModelEclipse`] and its [`Eclipse`] in the file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EclipseFile {
    pub start: i64,
    pub end: i64,
    pub umbra: Option<(i64, i64)>,
    pub min_illumination: Exact,
    pub profile: Vec<(i64, Exact)>,
    pub truncated: bool,
    pub stretch: Option<(i64, i64)>,
    pub thermal: bool,
    pub from_ephemeris: bool,
}

impl Fit {
    pub(crate) fn of(f: &BlockFit, runs: &[SampleRun]) -> Self {
        let BlockFit {
            span,
            orbit_numbers,
            own_orbits,
            pt,
            o,
            sigma,
            breaks,
            edges,
            jumps,
            sigma_spans,
            eclipses,
            tau_s,
            coupling,
            coupling_sigma,
            fit: _,
            in_flight,
            temp,
            bperp,
        } = f;
        Fit {
            days: span.days,
            start: span.start,
            end: span.end,
            sel: (span.sel.start, span.sel.end),
            orbit_numbers: orbit_numbers.clone(),
            own_orbits: own_orbits.clone(),
            pt: pt.clone(),
            o: [exs(&o[0]), exs(&o[1])],
            sigma: [exs(&sigma[0]), exs(&sigma[1])],
            breaks: breaks.clone(),
            edges: Edges::of(edges),
            jumps: jumps
                .iter()
                .map(|j| {
                    let Jump {
                        t,
                        orbit_before,
                        orbit_after,
                        d,
                        sigma,
                        t_lo,
                        t_hi,
                    } = *j;
                    JumpFile {
                        t,
                        orbit_before,
                        orbit_after,
                        d: ex2(d),
                        sigma: ex2(sigma),
                        t_lo,
                        t_hi,
                    }
                })
                .collect(),
            sigma_spans: sigma_spans.clone(),
            eclipses: eclipses
                .iter()
                .map(|e| {
                    let ModelEclipse {
                        shadow,
                        stretch,
                        thermal,
                        from_ephemeris,
                    } = e;
                    let Eclipse {
                        start,
                        end,
                        umbra,
                        min_illumination,
                        profile,
                        truncated,
                    } = shadow;
                    EclipseFile {
                        start: *start,
                        end: *end,
                        umbra: *umbra,
                        min_illumination: Exact(*min_illumination),
                        profile: profile.iter().map(|&(t, v)| (t, Exact(v))).collect(),
                        truncated: *truncated,
                        stretch: *stretch,
                        thermal: *thermal,
                        from_ephemeris: *from_ephemeris,
                    }
                })
                .collect(),
            tau_s: ex2(*tau_s),
            coupling: ex2(*coupling),
            coupling_sigma: ex2(*coupling_sigma),
            in_flight: in_flight
                .iter()
                .map(|o| InFlightFile {
                    start: o.start,
                    end: o.end,
                    low: o.low.map(|v| v.values().map(Exact)),
                    sigma: o.sigma.map(Exact),
                    t_ref: Exact(o.t_ref),
                    slope: o.slope.map(Exact),
                    slope_sigma: o.slope_sigma.map(Exact),
                    prior: o.prior.map(Exact),
                })
                .collect(),
            temp: exs(temp),
            bperp: bperp.iter().map(|&(t, b)| (t, Exact(b))).collect(),
            runs: runs.to_vec(),
        }
    }

    /// The block's fit, and the runs of its days.
    pub(crate) fn get(&self, first_day: NaiveDate) -> (BlockFit, Vec<SampleRun>) {
        let f = BlockFit {
            span: BlockSpan {
                first_day,
                days: self.days,
                start: self.start,
                end: self.end,
                sel: self.sel.0..self.sel.1,
            },
            orbit_numbers: self.orbit_numbers.clone(),
            own_orbits: self.own_orbits.clone(),
            pt: self.pt.clone(),
            o: [fs(&self.o[0]), fs(&self.o[1])],
            sigma: [fs(&self.sigma[0]), fs(&self.sigma[1])],
            breaks: self.breaks.clone(),
            edges: self.edges.get(),
            jumps: self
                .jumps
                .iter()
                .map(|j| Jump {
                    t: j.t,
                    orbit_before: j.orbit_before,
                    orbit_after: j.orbit_after,
                    d: f2(j.d),
                    sigma: f2(j.sigma),
                    t_lo: j.t_lo,
                    t_hi: j.t_hi,
                })
                .collect(),
            sigma_spans: self.sigma_spans.clone(),
            eclipses: self
                .eclipses
                .iter()
                .map(|e| ModelEclipse {
                    shadow: Eclipse {
                        start: e.start,
                        end: e.end,
                        umbra: e.umbra,
                        min_illumination: e.min_illumination.0,
                        profile: e.profile.iter().map(|&(t, v)| (t, v.0)).collect(),
                        truncated: e.truncated,
                    },
                    stretch: e.stretch,
                    thermal: e.thermal,
                    from_ephemeris: e.from_ephemeris,
                })
                .collect(),
            tau_s: f2(self.tau_s),
            coupling: f2(self.coupling),
            coupling_sigma: f2(self.coupling_sigma),
            fit: None,
            in_flight: self
                .in_flight
                .iter()
                .map(|o| OrbitSpan {
                    start: o.start,
                    end: o.end,
                    low: o.low.map(|v| Observed {
                        gain_ratio: v[0].0,
                        orthogonality_deg: v[1].0,
                        u3: [v[2].0, v[3].0],
                    }),
                    sigma: o.sigma.map(|x| x.0),
                    t_ref: o.t_ref.0,
                    slope: o.slope.map(|x| x.0),
                    slope_sigma: o.slope_sigma.map(|x| x.0),
                    prior: o.prior.map(|x| x.0),
                })
                .collect(),
            temp: if self.temp.len() == self.pt.len() {
                fs(&self.temp)
            } else {
                vec![f64::NAN; self.pt.len()]
            },
            bperp: self.bperp.iter().map(|&(t, b)| (t, b.0)).collect(),
        };
        (f, self.runs.clone())
    }
}

impl FitFile {
    /// What a neighbour's pin takes from this block: its fit's edges (None: the
    /// fit failed).
    pub(crate) fn fit_edges(&self) -> Option<FitEdges> {
        match &self.outcome {
            FitOutcome::Reused { fit_edges, .. } => Some(fit_edges.get()),
            FitOutcome::Fitted(f) => Some(f.edges.get()),
            FitOutcome::Failed { .. } => None,
        }
    }

    /// Written through temp-and-rename.
    pub fn write(&self, path: &Path) -> Result<(), PipelineError> {
        let text = serde_json::to_vec(self)
            .map_err(|e| PipelineError::Plan(format!("{}: {e}", path.display())))?;
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(|e| crate::io::IoError::io(d, e))?;
        }
        crate::io::atomic::write_bytes(path, &text)?;
        Ok(())
    }

    /// The fit file at `path`, checked to be this run's fit of `first_day`.
    pub fn read(path: &Path, run_id: &str, first_day: NaiveDate) -> Result<FitFile, PipelineError> {
        let text = std::fs::read(path).map_err(|e| {
            PipelineError::Plan(format!(
                "{}: {e}; fix: run the fits task of the block from {first_day}",
                path.display()
            ))
        })?;
        let f: FitFile = serde_json::from_slice(&text).map_err(|e| {
            PipelineError::Plan(format!(
                "{}: not a block fit ({e}); fix: delete it and run its fits task again",
                path.display()
            ))
        })?;
        if f.schema != FIT_SCHEMA || f.run_id != run_id || f.first_day != first_day {
            return Err(PipelineError::Plan(format!(
                "{}: the fit of another run or block (schema {}, run {}, block {}); fix: delete it and run its fits task again",
                path.display(),
                f.schema,
                f.run_id,
                f.first_day
            )));
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::tables::{compress_block, BlockEdge};
    use crate::pipeline::Config;
    use crate::table::CalTable;

    const S: i64 = 1_000_000_000;

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn every_f64_reads_back_with_its_bits() {
        let v = [
            0.1 + 0.2,
            -1.0 / 3.0,
            -0.0,
            0.0,
            3.0,
            1e300,
            -2.5e-17,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff8_0000_0000_0001),
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let text = serde_json::to_string(&exs(&v)).unwrap();
        assert!(text.contains("0.30000000000000004") && text.contains("\"0x7ff8000000000001\""));
        let back: Vec<Exact> = serde_json::from_str(&text).unwrap();
        assert_eq!(bits(&fs(&back)), bits(&v));
        // An integer (not written so, but valid JSON) is taken where exact.
        let x: Exact = serde_json::from_str("7").unwrap();
        assert_eq!(x.0.to_bits(), 7.0f64.to_bits());
        assert!(serde_json::from_str::<Exact>("\"0x3ff0000000000000\"").is_err());
        assert!(serde_json::from_str::<Exact>("null").is_err());
    }

    /// A block of one day from 2016-07-02 whose fit is a slow curve, with a jump,
    /// an eclipse and NaN where the fit has no value.
    fn fit() -> BlockFit {
        let first_day = NaiveDate::from_ymd_opt(2016, 7, 2).unwrap();
        let start = crate::time::Tt2000::from_date(first_day).unwrap().0;
        let end = start + 86_400 * S;
        let o = |t: i64| {
            let h = (t - start) as f64 / 3600e9;
            [1.0 / 3.0 + 0.05 * h.sin(), -0.7 + 0.02 * (h / 2.0).cos()]
        };
        let pt: Vec<i64> = (0..200).map(|i| start + 61 * S + i * 430 * S).collect();
        BlockFit {
            span: BlockSpan {
                first_day,
                days: 1,
                start,
                end,
                sel: 3..11,
            },
            orbit_numbers: (480..488).collect(),
            own_orbits: vec![Orbit {
                number: 483,
                start_tt2000_ns: start - 3600 * S,
                end_tt2000_ns: end + 3600 * S,
            }],
            o: [
                pt.iter().map(|&t| o(t)[0]).collect(),
                pt.iter().map(|&t| o(t)[1]).collect(),
            ],
            sigma: [
                pt.iter().map(|&t| 0.005 + 1e-3 * o(t)[0].abs()).collect(),
                pt.iter()
                    .map(|&t| {
                        if t > start + 50_000 * S {
                            f64::NAN
                        } else {
                            0.007
                        }
                    })
                    .collect(),
            ],
            breaks: vec![start + 40_000 * S],
            edges: FitEdges {
                at_start: o(start),
                before_end: [f64::NAN, o(end - 1)[1]],
                at_end: o(end),
                break_at: [false, true],
            },
            jumps: vec![Jump {
                t: start + 40_000 * S,
                orbit_before: 483,
                orbit_after: 483,
                d: [0.0123, -0.004],
                sigma: [f64::NAN, 0.001],
                t_lo: start + 39_000 * S,
                t_hi: start + 41_234 * S,
            }],
            sigma_spans: vec![(start + 39_000 * S, start + 41_234 * S)],
            eclipses: vec![ModelEclipse {
                shadow: Eclipse {
                    start: start + 50_000 * S,
                    end: start + 53_000 * S,
                    umbra: Some((start + 51_000 * S, start + 52_000 * S)),
                    min_illumination: 0.0,
                    profile: vec![(start + 50_000 * S, 1.0), (start + 50_500 * S, 0.37)],
                    truncated: false,
                },
                stretch: Some((start + 50_100 * S, start + 54_000 * S)),
                thermal: true,
                from_ephemeris: true,
            }],
            tau_s: [f64::NAN, 1234.5],
            coupling: [1e-4, -2e-5],
            coupling_sigma: [f64::INFINITY, 3e-6],
            fit: None,
            pt: pt.clone(),
            in_flight: vec![
                OrbitSpan {
                    start: start - 20_000 * S,
                    end: start + 30_000 * S,
                    low: None,
                    sigma: [f64::NAN; 4],
                    t_ref: f64::NAN,
                    slope: [0.0; 4],
                    slope_sigma: [f64::NAN; 4],
                    prior: [f64::NAN; 4],
                },
                OrbitSpan {
                    start: start + 30_000 * S,
                    end: start + 116_400 * S,
                    low: Some(Observed {
                        gain_ratio: 0.987_654_321_012_345_6,
                        orthogonality_deg: 90.012_345_678_9,
                        u3: [1.1e-3, -7.3e-4],
                    }),
                    sigma: [1.2e-5, 5.1e-4, 1.3e-5, f64::INFINITY],
                    t_ref: 19.123_456_789,
                    slope: [1.2e-5, 2.6e-4, -9.6e-6, 0.0],
                    slope_sigma: [1.1e-6, 4.2e-5, 2.2e-6, f64::NAN],
                    prior: [0.987_7, 90.011, 1.2e-3, -7.2e-4],
                },
            ],
            temp: pt
                .iter()
                .map(|&t| 20.0 + ((t - start) as f64 / 3.6e12).sin())
                .collect(),
            bperp: (0..96)
                .map(|k| (start + k * 900 * S, 40.0 + k as f64 / 7.0))
                .collect(),
        }
    }

    #[test]
    fn a_block_fit_reads_back_and_compresses_the_same() {
        let f = fit();
        let runs = vec![SampleRun {
            first: f.span.start + 60 * S,
            last: f.span.end - 60 * S,
            n: 43_000,
        }];
        let file = FitFile {
            schema: FIT_SCHEMA.into(),
            run_id: "abc".into(),
            spacecraft: Spacecraft::ALL[0],
            instrument: Instrument::Afg,
            first_day: f.span.first_day,
            key: vec![("span".into(), "block 2016-07-02".into())],
            parents: Vec::new(),
            outcome: FitOutcome::Fitted(Box::new(Fit::of(&f, &runs))),
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fits").join("x.json");
        file.write(&path).unwrap();
        let back = FitFile::read(&path, "abc", f.span.first_day).unwrap();
        assert!(FitFile::read(&path, "other", f.span.first_day).is_err());
        let FitOutcome::Fitted(fb) = &back.outcome else {
            panic!("{:?}", back.outcome);
        };
        let (g, runs_back) = fb.get(back.first_day);
        assert_eq!(runs_back, runs);
        assert_eq!(bits(&g.o[0]), bits(&f.o[0]));
        assert_eq!(bits(&g.o[1]), bits(&f.o[1]));
        assert_eq!(bits(&g.tau_s), bits(&f.tau_s));
        assert_eq!(bits(&g.coupling_sigma), bits(&f.coupling_sigma));
        assert_eq!(bits(&g.edges.before_end), bits(&f.edges.before_end));
        assert_eq!(g.edges.break_at, f.edges.break_at);
        assert_eq!(bits(&g.jumps[0].sigma), bits(&f.jumps[0].sigma));
        assert_eq!(g.eclipses, f.eclipses);
        assert_eq!(
            (g.pt.clone(), g.breaks.clone()),
            (f.pt.clone(), f.breaks.clone())
        );
        assert_eq!(g.span.sel, f.span.sel);
        assert_eq!(back.fit_edges().map(|e| e.at_end), Some(f.edges.at_end));
        // Written again, the same bytes.
        let again = serde_json::to_vec(&Fit::of(&g, &runs_back)).unwrap();
        assert_eq!(again, serde_json::to_vec(&Fit::of(&f, &runs)).unwrap());
        // The compression of the fit read back is the original's, row for row.
        let cfg = Config::default();
        let prior = CalTable::default();
        let ctx = || "test".to_string();
        let pin = BlockEdge::Pinned {
            o: [f.edges.at_start[0] + 0.002, f.edges.at_start[1]],
            seam_nt: 0.004,
        };
        let edges = [pin, BlockEdge::Step { seam_nt: 0.03 }];
        let a = compress_block(&f, edges, &runs, &prior, &cfg, &ctx).unwrap();
        let b = compress_block(&g, edges, &runs_back, &prior, &cfg, &ctx).unwrap();
        assert!(a.rows.len() > 4, "{}", a.rows.len());
        assert_eq!(a.rows, b.rows);
        assert_eq!(a.max_dev.to_bits(), b.max_dev.to_bits());
        // The tolerance widens with the model's σ, by at most widen_max.
        let widest = cfg.compress.tolerance_nt * (1.0 + cfg.compress.sigma.widen_max);
        assert!(a.max_dev > 0.0 && a.max_dev <= widest, "{}", a.max_dev);
    }
}
