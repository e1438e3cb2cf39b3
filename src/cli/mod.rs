//! Command-line front end: clap parsing, progress bars, text and JSON reports.

mod audit;
mod catalogue;
mod config;
mod diff;
mod inspect;
mod offsets;
mod plan;
mod plot;
mod products;
mod report;
mod reprocess;
mod simulate;
mod slurm;
mod stale;
mod tables;
mod task;
mod validate;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use tracing_subscriber::EnvFilter;

#[derive(Parser)]
#[command(
    name = "fgmcal",
    version,
    about = "MMS FGM calibration archive processor"
)]
struct Cli {
    /// Log filter (tracing syntax), e.g. "info" or "fgmcal=debug".
    #[arg(long, global = true, default_value = "warn", env = "FGMCAL_LOG")]
    log: String,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Validate L1 files, prior calibrations, or whole archives against the L1 contract.
    Validate(validate::Args),
    /// Dump a CDF, NetCDF-4 or HDF5 file: variables, types, dims, attributes, first records.
    Inspect(inspect::Args),
    /// Simulate an L1 archive with ground truth (orbits, eclipses, temperature-dependent offsets).
    Simulate(simulate::Args),
    /// Dynamic spin-plane offsets per interval and the preliminary (orbit-constant) table.
    Offsets(offsets::Args),
    /// The temperature model and the final tables from the dynamic offsets.
    Tables(tables::Args),
    /// L2pre or L2 daily products calibrated with the newest table of the level.
    Products(products::Args),
    /// The whole chain for every spacecraft and instrument: offsets, L2pre, tables, L2.
    Reprocess(reprocess::Args),
    /// The task graph of a reprocessing, for a cluster: tasks, what each reads,
    /// writes and waits for (docs/cluster.md).
    Plan(plan::Args),
    /// Run one task of a plan (what a Slurm array task runs).
    Task(task::Args),
    /// Reprocess on a Slurm cluster: submit the plan's job arrays, show a run's state.
    Slurm(slurm::Args),
    /// Diagnostic figures (PNG) from the products on disk (docs/figures.md).
    Plot(plot::Args),
    /// The run report again: <out>/report/index.html from the tree, the catalogue and
    /// the run's record (docs/products.md, "Run report").
    Report(report::Args),
    /// Lineage of products down to the L1 files and the prior, every file hashed again.
    Audit(audit::Args),
    /// Current products whose inputs, tables, parameters or software are superseded.
    Stale(stale::Args),
    /// What changed between two calibration tables or two daily products (any formats).
    Diff(diff::Args),
    /// The SQLite catalogue of an output tree.
    Catalogue(catalogue::Args),
    /// The configuration file (TOML) of the pipeline parameters: defaults, checks.
    Config(config::Args),
}

/// Exit status: 0 success, 1 the input broke a rule, 2 usage or I/O failure.
pub fn run() -> i32 {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_new(&cli.log).unwrap_or_else(|_| EnvFilter::new("warn")))
        .with_writer(std::io::stderr)
        .init();
    match cli.cmd {
        Cmd::Validate(a) => validate::run(a),
        Cmd::Inspect(a) => inspect::run(a),
        Cmd::Simulate(a) => simulate::run(a),
        Cmd::Offsets(a) => offsets::run(a),
        Cmd::Tables(a) => tables::run(a),
        Cmd::Products(a) => products::run(a),
        Cmd::Reprocess(a) => reprocess::run(a),
        Cmd::Plan(a) => plan::run(a),
        Cmd::Task(a) => task::run(a),
        Cmd::Slurm(a) => slurm::run(a),
        Cmd::Plot(a) => plot::run(a),
        Cmd::Report(a) => report::run(a),
        Cmd::Audit(a) => audit::run(a),
        Cmd::Stale(a) => stale::run(a),
        Cmd::Diff(a) => diff::run(a),
        Cmd::Catalogue(a) => catalogue::run(a),
        Cmd::Config(a) => config::run(a),
    }
}

/// A progress bar on stderr (drawn only on a terminal).
pub(crate) fn progress(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:40}] {pos}/{len} {msg} ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// The options of the stage commands (`offsets`, `tables`, `products`): where the
/// L1 archive is, the parameters, where the output goes, which instruments.
#[derive(clap::Args)]
pub(crate) struct StageArgs {
    /// L1 archive root.
    #[arg(long)]
    pub l1: std::path::PathBuf,
    /// Pipeline parameters (TOML; see `fgmcal config --print-defaults`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
    /// Output root: products, tables (<out>/<sc>/<inst>/cal/) and the catalogue.
    #[arg(long)]
    pub out: std::path::PathBuf,
    #[command(flatten)]
    pub select: Selection,
}

/// What a stage command works with once set up.
pub(crate) struct Stage {
    pub archive: fgmcal::l1::Archive,
    pub cfg: fgmcal::pipeline::Config,
    /// Held to the end: the output lock and the catalogue session.
    pub _run: CatalogueRun,
}

impl StageArgs {
    /// Scan the archive, load the parameters (`adjust` applies command-line
    /// overrides), lock the output tree and open its catalogue for `command`.
    pub(crate) fn open(
        &self,
        command: &str,
        adjust: impl FnOnce(&mut fgmcal::pipeline::Config),
    ) -> Result<Stage, i32> {
        let archive = scan_archive(&self.l1)?;
        let mut cfg = config::load(self.config.as_deref())?;
        adjust(&mut cfg);
        let run = catalogue_run(&self.out, &archive.root, &cfg, command)?;
        Ok(Stage {
            archive,
            cfg,
            _run: run,
        })
    }
}

/// A report as pretty JSON on stdout, or the reason it cannot be (exit status 2).
pub(crate) fn print_json<T: serde::Serialize + ?Sized>(v: &T) -> Result<(), i32> {
    match serde_json::to_string_pretty(v) {
        Ok(s) => {
            println!("{s}");
            Ok(())
        }
        Err(e) => {
            eprintln!("error: cannot render the report as JSON: {e}");
            Err(2)
        }
    }
}

/// Scan an L1 archive, or say why not (exit status 2).
pub(crate) fn scan_archive(root: &std::path::Path) -> Result<fgmcal::l1::Archive, i32> {
    let a = fgmcal::l1::Archive::scan(root).map_err(|e| {
        eprintln!("error: {}: cannot scan the archive: {e}", root.display());
        2
    })?;
    // An empty or wrong root is a mistake, not an up-to-date archive.
    a.require_days().map_err(|e| {
        eprintln!("error: {e}");
        2
    })?;
    Ok(a)
}

/// The --spacecraft / --instruments selection shared by the archive commands.
#[derive(clap::Args)]
pub(crate) struct Selection {
    /// Spacecraft, comma-separated (default: all in the archive).
    #[arg(long, value_delimiter = ',')]
    spacecraft: Vec<fgmcal::types::Spacecraft>,
    /// Instruments, comma-separated (default: all in the archive).
    #[arg(long, value_delimiter = ',', alias = "instrument")]
    instruments: Vec<fgmcal::types::Instrument>,
}

impl Selection {
    /// The options again, as given (for the command line a product records).
    pub(crate) fn args(&self) -> Vec<String> {
        let mut v = Vec::new();
        if !self.spacecraft.is_empty() {
            let s: Vec<String> = self.spacecraft.iter().map(|x| x.to_string()).collect();
            v.extend(["--spacecraft".to_string(), s.join(",")]);
        }
        if !self.instruments.is_empty() {
            let s: Vec<String> = self.instruments.iter().map(|x| x.to_string()).collect();
            v.extend(["--instruments".to_string(), s.join(",")]);
        }
        v
    }

    /// Whether (sc, inst) is selected (an empty list selects all).
    pub(crate) fn matches(
        &self,
        sc: fgmcal::types::Spacecraft,
        inst: fgmcal::types::Instrument,
    ) -> bool {
        (self.spacecraft.is_empty() || self.spacecraft.contains(&sc))
            && (self.instruments.is_empty() || self.instruments.contains(&inst))
    }
}

/// The catalogue of `out`, reconciled with the tree first when no run holds the
/// tree's lock (while one does, it is read as it stands).
pub(crate) fn refresh_catalogue(
    out: &std::path::Path,
) -> Result<fgmcal::catalogue::Catalogue, i32> {
    use fgmcal::catalogue::{refresh, Catalogue};
    if !out.is_dir() {
        eprintln!("error: {}: not a directory", out.display());
        return Err(2);
    }
    let fail = |e: &dyn std::fmt::Display| {
        eprintln!("error: {e}");
        2
    };
    match fgmcal::io::lock::OutLock::take(out) {
        Ok(_lock) => refresh(out).map(|(c, _)| c).map_err(|e| fail(&e)),
        Err(e) => {
            eprintln!("note: {e}; the catalogue is read as it stands");
            match Catalogue::open_existing(out) {
                Ok(Some(c)) => Ok(c),
                Ok(None) => Err(fail(&format!(
                    "{}: no catalogue yet",
                    out.join(fgmcal::catalogue::FILE_NAME).display()
                ))),
                Err(e) => Err(fail(&e)),
            }
        }
    }
}

/// What a command that writes into an output tree holds while it runs; the
/// catalogue's run closes before the lock is released (fields drop in order).
pub(crate) struct CatalogueRun {
    _session: fgmcal::catalogue::Session,
    _lock: fgmcal::io::lock::OutLock,
}

/// Lock `out`, reconcile its catalogue and register every file written into it.
pub(crate) fn catalogue_run(
    out: &std::path::Path,
    l1: &std::path::Path,
    cfg: &fgmcal::pipeline::Config,
    kind: &str,
) -> Result<CatalogueRun, i32> {
    let lock = fgmcal::io::lock::OutLock::take(out).map_err(|e| {
        eprintln!("error: {e}");
        2
    })?;
    let session =
        fgmcal::catalogue::Session::start(out, Some(l1), Some(&cfg.recorded_parameters()), kind)
            .map_err(|e| {
                eprintln!("error: {e}");
                2
            })?;
    Ok(CatalogueRun {
        _session: session,
        _lock: lock,
    })
}

/// What `reprocess` and a cluster run over the same archive share: the options
/// that decide the products. The products record it as the command that makes
/// them (`fgmcal reprocess …`), however the work was cut into processes; `--jobs`,
/// `--json` and the cluster's own options change no byte (docs/cluster.md).
#[derive(clap::Args)]
pub(crate) struct RunSpec {
    /// L1 archive root.
    #[arg(long)]
    pub(crate) l1: std::path::PathBuf,
    /// Output root.
    #[arg(long)]
    pub(crate) out: std::path::PathBuf,
    /// Pipeline parameters (TOML; see `fgmcal config --print-defaults`).
    #[arg(long, value_name = "FILE")]
    pub(crate) config: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub(crate) select: Selection,
    /// First UTC day to make products for, YYYY-MM-DD (the orbits overlapping the
    /// days are processed whole; see docs/reprocess.md).
    #[arg(long, value_name = "DATE")]
    pub(crate) from: Option<chrono::NaiveDate>,
    /// Last UTC day to make products for, YYYY-MM-DD, inclusive.
    #[arg(long, value_name = "DATE")]
    pub(crate) to: Option<chrono::NaiveDate>,
    /// Product formats, comma-separated: nc, cdf, h5 (default: products.formats of
    /// the configuration, nc,cdf).
    #[arg(long, value_delimiter = ',')]
    pub(crate) format: Option<Vec<fgmcal::io::dataset::Format>>,
}

impl RunSpec {
    /// The canonical `fgmcal reprocess` command line of the run: these options,
    /// paths as given.
    pub(crate) fn recorded_command(&self) -> Vec<String> {
        let mut v: Vec<String> = vec!["fgmcal".into(), "reprocess".into(), "--l1".into()];
        v.push(self.l1.display().to_string());
        v.push("--out".into());
        v.push(self.out.display().to_string());
        if let Some(c) = &self.config {
            v.push("--config".into());
            v.push(c.display().to_string());
        }
        v.extend(self.select.args());
        if let Some(d) = self.from {
            v.extend(["--from".to_string(), d.to_string()]);
        }
        if let Some(d) = self.to {
            v.extend(["--to".to_string(), d.to_string()]);
        }
        if let Some(f) = &self.format {
            let x: Vec<&str> = f.iter().map(|x| x.ext()).collect();
            v.extend(["--format".to_string(), x.join(",")]);
        }
        v
    }

    /// The configuration file with `--format` applied.
    pub(crate) fn config(&self) -> Result<fgmcal::pipeline::Config, i32> {
        let mut cfg = config::load(self.config.as_deref())?;
        if let Some(f) = &self.format {
            cfg.products.formats = f.clone();
        }
        Ok(cfg)
    }
}
