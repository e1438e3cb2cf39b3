//! The one place that knows the whole chain: it orders the stages, reads what
//! each orbit or day needs from the archive, and hands arrays to the science
//! modules.

pub mod dryrun;
pub mod edges;
pub mod fit_file;
pub mod graph;
pub mod offsets_instrument;
pub mod offsets_orbit;
pub mod plan;
pub mod products_day;
pub mod products_instrument;
pub mod reprocess;
pub mod screen;
pub mod spincal_orbit;
pub mod table_sigma;
pub mod tables;

/// One instrument of an archive as the stages take it: its chosen L1 files, where
/// its outputs go and the parameters (one argument instead of six).
#[derive(Clone, Copy)]
pub struct InstrumentJob<'a> {
    pub archive: &'a Archive,
    /// The chosen daily files of (`sc`, `inst`) in `archive` (none if it has none).
    pub days: &'a BTreeMap<NaiveDate, DayFile>,
    pub sc: Spacecraft,
    pub inst: Instrument,
    pub out: &'a Path,
    pub cfg: &'a Config,
    /// Plan only: every writer hands its file to this instead of writing it.
    pub dry_run: Option<&'a dryrun::DryRun>,
    /// The catalogue's rows for files unchanged since they were read.
    pub known: Option<&'a crate::catalogue::Known>,
    /// Keep each L2pre day's |B| envelope ([`products_day::DayProduct::bmag`]) for
    /// the run report's figures.
    pub envelopes: bool,
    /// What the products record of the run: its command line and generation time.
    pub run: &'a crate::provenance::RunContext,
}

impl<'a> InstrumentJob<'a> {
    pub fn new(
        archive: &'a Archive,
        sc: Spacecraft,
        inst: Instrument,
        out: &'a Path,
        cfg: &'a Config,
    ) -> Self {
        static NO_DAYS: BTreeMap<NaiveDate, DayFile> = BTreeMap::new();
        InstrumentJob {
            archive,
            days: archive.days.get(&(sc, inst)).unwrap_or(&NO_DAYS),
            sc,
            inst,
            out,
            cfg,
            dry_run: None,
            known: None,
            envelopes: false,
            run: crate::provenance::RunContext::process(),
        }
    }

    /// The job recording `run` (its command line and generation time).
    pub fn with_run(self, run: &'a crate::provenance::RunContext) -> Self {
        InstrumentJob { run, ..self }
    }
}

// What the figures (and other readers of an output tree) use of the chain: the
// orbits, the stored offsets and tables, and the model refit (the final table's block
// models). The rest is internal
// (docs/architecture.md, allowed imports).
pub use offsets_instrument::load_prior;
pub use plan::plan_orbits;
pub use products_day::calibrate_input;
pub use products_instrument::{latest_table, read_offsets};
pub use reprocess::{DayOrbitFlags, Envelope, InstrumentDone, Report as RunReport};

/// `archive` with the L1 files of (sc, inst) that break a rule left out, as a run
/// screens it (taking what the catalogue under `out` remembers of unchanged files).
pub fn screened(
    archive: &crate::l1::Archive,
    out: &std::path::Path,
    sc: crate::types::Spacecraft,
    inst: crate::types::Instrument,
) -> crate::l1::Archive {
    screen::screen(
        archive,
        sc,
        inst,
        Some(&crate::catalogue::Known::read_only(out)),
    )
    .archive
}
pub use tables::{
    fit_blocks, fit_model, in_flight_line, in_flight_of_set, in_flight_summary_of_set,
    summary_of_set, BlockModel, BlockModels, EclipseReport, InFlightEntry, ModelFit, ParamChange,
    TablesOptions, ORBIT_STATS_KEY,
};

use crate::calibrate::CalibrateConfig;
use crate::io::dataset::{Format, WriteOptions};
use crate::l1::{Archive, DayFile};
use crate::offsets::{EstimatorConfig, IntervalConfig};
use crate::orbit::{OrbitAnchor, OrbitConfig};
use crate::prelim::PrelimConfig;
use crate::table::compress::CompressConfig;
use crate::tempmodel::TempModelConfig;
use crate::types::Instrument;
use crate::types::Spacecraft;
use chrono::NaiveDate;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use tables::TablesConfig;

/// Every parameter that can change a number. Recorded in each product's provenance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Config {
    pub orbit: OrbitConfig,
    pub anchor: OrbitAnchor,
    pub intervals: IntervalConfig,
    pub estimator: EstimatorConfig,
    /// The in-flight spin-harmonic calibration (docs/spin-harmonics.md).
    pub spincal: crate::spincal::SpinCalConfig,
    pub tempmodel: TempModelConfig,
    pub compress: CompressConfig,
    /// The final table's blocks of days.
    pub tables: TablesConfig,
    pub prelim: PrelimConfig,
    pub calibrate: CalibrateConfig,
    pub products: ProductsConfig,
    /// How the work is cut into tasks (`fgmcal plan`). Changes no number, so it is
    /// left out of the parameters a product records ([`Config::recorded_parameters`]).
    pub plan: PlanConfig,
}

/// Block sizes of the task graph and its cost model (docs/cluster.md). The orbits
/// of an offsets block, the table blocks of a fits task and the days of a products
/// block are independent of each other, so any sizes give the same files.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlanConfig {
    /// Whole orbits per offsets task.
    pub offsets_block_orbits: usize,
    /// Consecutive blocks of the final table per fits task (their orbits overlap, so
    /// a task of several reads the archive once for them).
    pub fits_task_blocks: usize,
    /// UTC days per products task.
    pub products_block_days: usize,
    /// Most fragments one merge task folds into its shard.
    pub merge_task_fragments: usize,
    /// L1 files per screening task (`fgmcal slurm submit --screen tasks`).
    pub screen_task_files: usize,
    pub cost: CostConfig,
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            offsets_block_orbits: 4,
            fits_task_blocks: 1,
            products_block_days: 4,
            merge_task_fragments: 256,
            screen_task_files: 64,
            cost: CostConfig::default(),
        }
    }
}

/// What a task costs, for the `--time` and `--mem` of the Slurm scripts: measured
/// per unit (docs/cluster.md says by which command), times a margin.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CostConfig {
    /// CPU-seconds any task takes besides its work (start, plan, fragment).
    pub task_s: f64,
    /// CPU-µs per L1 vector of an offsets task.
    pub offsets_us_per_vector: f64,
    /// CPU-µs per L1 vector of a products task: reading and calibrating, once.
    pub products_us_per_vector: f64,
    /// CPU-µs per vector of writing one product file (per level) in NetCDF-4, CDF, HDF5.
    pub nc_us_per_vector: f64,
    pub cdf_us_per_vector: f64,
    pub h5_us_per_vector: f64,
    /// CPU-seconds per orbit a fits task fits its block's model on.
    pub fits_s_per_orbit: f64,
    /// CPU-seconds of compressing and storing one table block.
    pub tables_s_per_block: f64,
    /// CPU-ms a merge task spends per catalogue entry, and per fragment read.
    pub merge_ms_per_entry: f64,
    pub merge_ms_per_fragment: f64,
    /// CPU-ms a reconcile task spends per file of its directory.
    pub reconcile_ms_per_file: f64,
    /// CPU-ms the fold spends per catalogue entry attached.
    pub fold_ms_per_entry: f64,
    /// CPU-seconds per GB of L1 a screening task reads.
    pub screen_s_per_gb: f64,
    /// Resident memory of a task besides its data, MiB.
    pub mem_base_mib: f64,
    /// Resident bytes per L1 vector of the unit (a day, an orbit) each thread holds.
    pub mem_bytes_per_vector: f64,
    /// `--time` is the estimate times this, at least `min_time_s`.
    pub margin: f64,
    pub min_time_s: f64,
    /// `--mem` is the estimate times this.
    pub mem_margin: f64,
}

impl Default for CostConfig {
    /// Measured by `make bench-cluster` (docs/cluster.md, "Measured"): the larger
    /// of the two archives' figures per unit (the fits' from the 8/16 S/s archive:
    /// its largest task, 1.89 CPU-s for 7 orbits), so that the limits hold at both
    /// rates.
    fn default() -> Self {
        CostConfig {
            task_s: 0.03,
            offsets_us_per_vector: 0.6,
            products_us_per_vector: 1.0,
            nc_us_per_vector: 0.6,
            cdf_us_per_vector: 1.3,
            h5_us_per_vector: 0.6,
            fits_s_per_orbit: 0.27,
            tables_s_per_block: 0.01,
            merge_ms_per_entry: 0.25,
            merge_ms_per_fragment: 0.5,
            reconcile_ms_per_file: 0.1,
            fold_ms_per_entry: 0.06,
            screen_s_per_gb: 13.0,
            mem_base_mib: 100.0,
            mem_bytes_per_vector: 200.0,
            margin: 3.0,
            min_time_s: 300.0,
            mem_margin: 1.5,
        }
    }
}

impl Config {
    /// The parameters a product records and compares: every key that can change a
    /// number (all of `Config` but `plan`).
    pub fn recorded_parameters(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        if let Some(m) = v.as_object_mut() {
            m.remove("plan");
        }
        v
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            orbit: OrbitConfig::default(),
            anchor: crate::orbit::DEFAULT_ANCHOR,
            intervals: IntervalConfig {
                required_range: Some(0),
                ..IntervalConfig::default()
            },
            estimator: EstimatorConfig::default(),
            spincal: crate::spincal::SpinCalConfig::default(),
            tempmodel: TempModelConfig::default(),
            compress: CompressConfig::default(),
            tables: TablesConfig::default(),
            prelim: PrelimConfig::default(),
            calibrate: CalibrateConfig::default(),
            products: ProductsConfig::default(),
            plan: PlanConfig::default(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProductsConfig {
    pub formats: Vec<Format>,
    /// The instrument L2 is made from.
    pub survey_instrument: Instrument,
    pub write: WriteOptions,
}

impl Default for ProductsConfig {
    fn default() -> Self {
        ProductsConfig {
            formats: vec![Format::Nc, Format::Cdf],
            survey_instrument: Instrument::Afg,
            write: WriteOptions::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    L1(#[from] crate::l1::L1Errors),
    #[error(transparent)]
    L1One(#[from] crate::l1::L1Error),
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    #[error(transparent)]
    Catalogue(#[from] crate::catalogue::CatalogueError),
    #[error("{context}: {source}")]
    Orbit {
        context: String,
        #[source]
        source: crate::orbit::OrbitError,
    },
    #[error("{context}: {source}")]
    Offsets {
        context: String,
        #[source]
        source: crate::offsets::OffsetError,
    },
    #[error("{context}: {source}")]
    Thermal {
        context: String,
        #[source]
        source: crate::tempmodel::thermal::ThermalError,
    },
    #[error("{context}: {source}")]
    Table {
        context: String,
        #[source]
        source: crate::table::TableError,
    },
    #[error("{context}: {source}")]
    TempModel {
        context: String,
        #[source]
        source: crate::tempmodel::TempModelError,
    },
    #[error("{context}: {source}")]
    Compress {
        context: String,
        #[source]
        source: crate::table::compress::CompressError,
    },
    #[error("{0}")]
    Plan(String),
}
