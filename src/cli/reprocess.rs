//! `fgmcal reprocess`: the whole chain for every spacecraft and instrument of an
//! archive, skipping what is up to date.

use fgmcal::io::lock::OutLock;
use fgmcal::pipeline::reprocess::{reprocess_with, sweep_temp_files, Options, Progress, Report};
use fgmcal::types::{Instrument, Spacecraft};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::HashMap;
use std::io::IsTerminal;
use std::io::{BufRead, BufReader, Read};
use std::process::{Command, Stdio};
use std::sync::Mutex;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    spec: crate::cli::RunSpec,
    /// Parallel work (default: all cores). With several instruments, up to this many
    /// worker processes each take one instrument at a time (libnetcdf serialises the
    /// file I/O of a process); a single instrument runs on this many threads.
    #[arg(long)]
    jobs: Option<usize>,
    /// Machine-readable report on stdout.
    #[arg(long)]
    json: bool,
    /// Compute what the run would compute, write nothing, and list every file it
    /// would write with the reasons (the same list as `fgmcal stale`).
    #[arg(long)]
    dry_run: bool,
    /// Read and check every input and product again, as a first run does, instead of
    /// taking what the catalogue remembers of files unchanged since (their
    /// screening, hashes, embedded records and table fits). `audit` always rereads.
    #[arg(long)]
    reread: bool,
    /// Write no run report (<out>/report/index.html; written by default at the end
    /// of every run that wrote something, `fgmcal report` writes it again).
    #[arg(long)]
    no_report: bool,
    /// Run as a worker of the reprocess with this process id (internal; from the
    /// environment, so that the command line the products record is the same in
    /// every run).
    #[arg(long, hide = true, value_name = "PID", env = "FGMCAL_WORKER_OF")]
    worker_of: Option<u32>,
    /// Only these spacecraft:instrument pairs (internal, for workers).
    #[arg(long, hide = true, value_delimiter = ',')]
    only: Vec<String>,
}

/// One bar per instrument and stage, kept on screen when done. Without a terminal
/// (CI logs, `| tee`) the bars are hidden and each stage of each instrument prints
/// a line when it starts and when it ends, as cargo does.
struct Bars {
    multi: MultiProgress,
    bars: Mutex<HashMap<String, ProgressBar>>,
    plain: Mutex<HashMap<String, (std::time::Instant, bool)>>,
}

fn unit(stage: &str) -> &'static str {
    match stage {
        "offsets" => "orbits",
        "tables" => "steps",
        _ => "days",
    }
}

impl Bars {
    fn new() -> Bars {
        Bars {
            multi: MultiProgress::with_draw_target(ProgressDrawTarget::stderr()),
            bars: Mutex::new(HashMap::new()),
            plain: Mutex::new(HashMap::new()),
        }
    }

    fn update(&self, p: &Progress) {
        let key = format!("{} {} {}", p.spacecraft, p.instrument, p.stage);
        if self.multi.is_hidden() {
            self.plain_line(&key, p);
            return;
        }
        let Ok(mut bars) = self.bars.lock() else {
            return;
        };
        let pb = bars.entry(key.clone()).or_insert_with(|| {
            let pb = self.multi.add(ProgressBar::new(p.total.max(1)));
            pb.set_style(
                ProgressStyle::with_template(
                    "{prefix:<17} [{bar:40}] {pos}/{len} {msg} {elapsed_precise} (eta {eta})",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            pb.set_prefix(key.clone());
            pb.set_message(unit(p.stage));
            pb
        });
        pb.set_length(p.total.max(1));
        pb.set_position(p.done);
        if p.done >= p.total && p.done > 0 {
            pb.finish();
        }
    }

    fn plain_line(&self, key: &str, p: &Progress) {
        let Ok(mut seen) = self.plain.lock() else {
            return;
        };
        let e = seen.entry(key.to_string()).or_insert_with(|| {
            eprintln!("{:>12} {key}", "started");
            (std::time::Instant::now(), false)
        });
        if !e.1 && p.done >= p.total {
            e.1 = true;
            eprintln!(
                "{:>12} {key}: {} {} in {:.1} s",
                "finished",
                p.done,
                unit(p.stage),
                e.0.elapsed().as_secs_f64()
            );
        }
    }

    /// A line above the bars (plain stderr when they are hidden).
    fn println(&self, line: &str) {
        if self.multi.is_hidden() {
            eprintln!("{line}");
        } else {
            let _ = self.multi.println(line);
        }
    }

    fn finish(&self) {
        if let Ok(bars) = self.bars.lock() {
            for b in bars.values() {
                if !b.is_finished() {
                    b.finish();
                }
            }
            // The bars end without a newline; the report starts on its own line.
            if !bars.is_empty() && std::io::stderr().is_terminal() {
                eprintln!();
            }
        }
    }
}

pub(crate) fn print_report(r: &Report) {
    // Columns as in the rows below; w/s: written/skipped.
    println!("instrument orbits intervals   good rows/orbit jumps  products w/s offsets w/s  vectors  time offsets/tables/products (s)");
    for i in &r.instruments {
        println!(
            "{:<10} {:>6} {:>9} {:>5.1}% {:>5.1}/{:<4} {:>5} {:>6}/{:<6} {:>4}/{:<4} {:>8}  {:.1} / {:.1} / {:.1}",
            format!("{} {}", i.spacecraft, i.instrument),
            i.orbits,
            i.intervals,
            100.0 * i.good_fraction,
            i.rows_per_orbit_mean,
            i.rows_per_orbit_max,
            i.jumps,
            i.products_written,
            i.products_skipped,
            i.offsets_written,
            i.offsets_skipped,
            i.vectors,
            i.times.offsets_s,
            i.times.tables_s,
            i.times.products_s
        );
        if !i.eclipses.is_empty() {
            let longest = i.eclipses.iter().map(|e| e.duration_s).fold(0.0, f64::max);
            let pen = i.eclipses.iter().map(|e| e.penumbra_s).fold(0.0, f64::max);
            let thermal = i.eclipses.iter().filter(|e| e.thermal).count();
            println!(
                "  {} eclipses ({} drive the model), longest {:.0} s, penumbra up to {:.0} s (each in --json)",
                i.eclipses.len(),
                thermal,
                longest,
                pen
            );
        }
        if let Some(l) = fgmcal::pipeline::in_flight_line(&i.in_flight) {
            println!("  {l}");
        }
        let blocks = |v: &[String]| match (v.first(), v.last()) {
            (Some(a), Some(b)) if v.len() > 1 => format!(
                "{a} … {} ({} blocks)",
                b.rsplit('/').next().unwrap_or(b),
                v.len()
            ),
            (Some(a), _) => a.clone(),
            _ => "none".into(),
        };
        println!(
            "  final table {} ({} fitted, {} stored and up to date; {} table blocks written)",
            blocks(&i.final_tables),
            i.blocks_fitted,
            i.blocks_reused,
            i.tables_written
        );
        for n in &i.notes {
            println!("  note: {n}");
        }
        for line in warning_summary(&i.inputs.warnings) {
            println!("  warning: {line}");
        }
        for line in uncertain_lines(&i.uncertain_days) {
            println!("  {line}");
        }
        for a in &i.accounting {
            println!(
                "  {}: {} samples read, {} written, {} in up-to-date products, dropped {:?}, {} flagged{}",
                a.level,
                a.samples_read,
                a.samples_written,
                a.samples_unchanged,
                a.dropped,
                a.flagged_any,
                if a.balanced { "" } else { " (NOT BALANCED)" }
            );
        }
    }
    if !r.removed_temp_files.is_empty() {
        println!(
            "removed {} temporary file(s) left by an interrupted run",
            r.removed_temp_files.len()
        );
    }
    let written: usize = r.instruments.iter().map(|i| i.products_written).sum();
    let skipped: usize = r.instruments.iter().map(|i| i.products_skipped).sum();
    if r.nothing_to_do {
        println!(
            "nothing to do: everything was up to date ({skipped} products skipped, nothing written)"
        );
    } else {
        println!("{written} products written, {skipped} skipped (up to date)");
    }
    println!(
        "{} instrument(s) in {:.1} s on {} thread(s)",
        r.instruments.len(),
        r.total_s,
        r.threads
    );
    for e in &r.errors {
        println!("error: {e}");
    }
}

/// The days with samples flagged uncertain (bit 12): one warning line per level with
/// the count per day, and one line per day whose final table is uncertain over a whole
/// ROI pass (written all the same).
fn uncertain_lines(days: &[fgmcal::pipeline::reprocess::UncertainDay]) -> Vec<String> {
    let mut out = Vec::new();
    let mut levels: Vec<&str> = days.iter().map(|d| d.level.as_str()).collect();
    levels.dedup();
    for level in levels {
        let v: Vec<_> = days.iter().filter(|d| d.level == level).collect();
        let total: usize = v.iter().map(|d| d.uncertain).sum();
        let threshold_nt = v.iter().map(|d| d.threshold_nt).fold(0.0, f64::max);
        let per_day: Vec<String> = v
            .iter()
            .map(|d| {
                format!(
                    "{} {} ({:.1} %)",
                    d.date,
                    d.uncertain,
                    100.0 * d.uncertain as f64 / d.samples.max(1) as f64
                )
            })
            .collect();
        out.push(format!(
            "warning: {level}: {total} samples flagged uncertain (bit 12: calibration sigma > {:.0} pT) on {} day(s): {}",
            threshold_nt * 1e3,
            v.len(),
            per_day.join(", ")
        ));
        for d in v.iter().filter(|d| d.whole_roi_pass) {
            out.push(format!(
                "warning: {level} {}: the final table is uncertain over a whole ROI pass; the day is written, flagged (bit 12), not final quality there",
                d.date
            ));
        }
    }
    out
}

/// One line per kind of input warning (rule and variable): a kind met in one file
/// is shown whole, a kind met in several is counted. Each warning goes to the log
/// (`--log info`); `--json` carries them all.
fn warning_summary(ws: &[fgmcal::l1::L1Warning]) -> Vec<String> {
    let mut kinds: Vec<(fgmcal::l1::WarnRule, &str, Vec<&fgmcal::l1::L1Warning>)> = Vec::new();
    for w in ws {
        tracing::info!("{w}");
        match kinds
            .iter_mut()
            .find(|k| k.0 == w.rule && k.1 == w.variable)
        {
            Some(k) => k.2.push(w),
            None => kinds.push((w.rule, &w.variable, vec![w])),
        }
    }
    kinds
        .into_iter()
        .map(|(rule, var, v)| match v[..] {
            [one] => one.to_string(),
            _ => format!(
                "{var}: {} in {} files ({} to {}; each in --json, or with --log info)",
                rule.name(),
                v.len(),
                file_name(&v[0].file),
                file_name(&v[v.len() - 1].file)
            ),
        })
        .collect()
}

fn file_name(p: &std::path::Path) -> String {
    p.file_name().map_or_else(
        || p.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Progress events of a worker, one line each on its stderr.
const EVENT: &str = "@fgmcal-progress ";

fn pair_name(sc: Spacecraft, inst: Instrument) -> String {
    format!("{sc}:{inst}")
}

/// The command line the products record: the command that makes them, the same in
/// a worker (handed it by its parent), in a run of any --jobs and in a cluster run of
/// the same options (docs/cluster.md).
fn recorded_of(a: &Args) -> Vec<String> {
    match std::env::var("FGMCAL_RECORDED_COMMAND") {
        Ok(j) if a.worker_of.is_some() => serde_json::from_str(&j).ok(),
        _ => None,
    }
    .unwrap_or_else(|| a.spec.recorded_command())
}

/// The worker processes of a run over several instruments: at most `procs` at a
/// time, each given one instrument and `threads` threads; their reports merged.
fn run_pool(
    a: &Args,
    pairs: Vec<(Spacecraft, Instrument)>,
    procs: usize,
    threads: usize,
    bars: &Bars,
) -> Result<Report, String> {
    let t0 = std::time::Instant::now();
    let lock = OutLock::take(&a.spec.out).map_err(|e| e.to_string())?;
    let removed = sweep_temp_files(&a.spec.out).map_err(|e| e.to_string())?;
    // The workers join the catalogue without reconciling it: the parent does, so a
    // file a killed run renamed into place but did not register is registered now.
    let _catalogue =
        fgmcal::catalogue::Session::start(&a.spec.out, Some(&a.spec.l1), None, "reprocess")
            .map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this program: {e}"))?;
    let me = std::process::id();
    let recorded = serde_json::to_string(&recorded_of(a)).map_err(|e| e.to_string())?;
    let mut queue: std::collections::VecDeque<_> = pairs.into_iter().collect();
    let mut reports: Vec<((Spacecraft, Instrument), Result<Report, String>)> = Vec::new();
    std::thread::scope(|scope| {
        let mut running = Vec::new();
        loop {
            while running.len() < procs {
                let Some((sc, inst)) = queue.pop_front() else {
                    break;
                };
                let mut c = Command::new(&exe);
                c.arg("reprocess")
                    .arg("--l1")
                    .arg(&a.spec.l1)
                    .arg("--out")
                    .arg(&a.spec.out)
                    .args(["--json", "--jobs", &threads.to_string()])
                    .env("FGMCAL_WORKER_OF", me.to_string())
                    .env("FGMCAL_RECORDED_COMMAND", &recorded)
                    .args(["--only", &pair_name(sc, inst)])
                    .stdin(Stdio::null())
                    .stdout(Stdio::piped())
                    .stderr(Stdio::piped());
                if let Some(p) = &a.spec.config {
                    c.arg("--config").arg(p);
                }
                if let Some(d) = a.spec.from {
                    c.args(["--from", &d.to_string()]);
                }
                if let Some(d) = a.spec.to {
                    c.args(["--to", &d.to_string()]);
                }
                if a.reread {
                    c.arg("--reread");
                }
                if a.no_report {
                    c.arg("--no-report");
                }
                if let Some(f) = &a.spec.format {
                    let v: Vec<&str> = f.iter().map(|x| x.ext()).collect();
                    c.args(["--format", &v.join(",")]);
                }
                die_with_parent(&mut c);
                lock.share_with(&mut c);
                let mut child = match c.spawn() {
                    Ok(ch) => ch,
                    Err(e) => {
                        reports.push(((sc, inst), Err(format!("cannot start a worker: {e}"))));
                        continue;
                    }
                };
                let (Some(out), Some(err)) = (child.stdout.take(), child.stderr.take()) else {
                    let _ = child.kill();
                    let _ = child.wait();
                    reports.push(((sc, inst), Err("worker without pipes".into())));
                    continue;
                };
                let stdout = scope.spawn(move || {
                    let mut s = String::new();
                    let _ = BufReader::new(out).read_to_string(&mut s);
                    s
                });
                // Progress events drive the bars; anything else is the worker's log.
                let stderr = scope.spawn(move || {
                    let mut tail: Vec<String> = Vec::new();
                    for line in BufReader::new(err).lines().map_while(Result::ok) {
                        if let Some(ev) = line.strip_prefix(EVENT) {
                            let f: Vec<&str> = ev.split(' ').collect();
                            if let [s, i, stage, d, n] = f[..] {
                                if let (Ok(s), Ok(i), Ok(d), Ok(n)) =
                                    (s.parse(), i.parse(), d.parse(), n.parse())
                                {
                                    bars.update(&Progress {
                                        spacecraft: s,
                                        instrument: i,
                                        stage,
                                        done: d,
                                        total: n,
                                    });
                                }
                            }
                        } else {
                            bars.println(&line);
                            tail.push(line);
                        }
                    }
                    tail
                });
                running.push(((sc, inst), child, stdout, stderr));
            }
            if running.is_empty() {
                break;
            }
            // Reap whichever worker ended (children are waited for on this thread:
            // PR_SET_PDEATHSIG follows the thread that started them).
            let mut k = 0;
            while k < running.len() {
                match running[k].1.try_wait() {
                    Ok(None) => k += 1,
                    Ok(Some(status)) => {
                        let (pair, _, out, err) = running.swap_remove(k);
                        let out = out.join().unwrap_or_default();
                        let tail = err.join().unwrap_or_default();
                        let r = serde_json::from_str::<Report>(&out).map_err(|_| {
                            format!(
                                "worker ended ({status}) without a report: {}",
                                tail.last().map_or("no message", |s| s.as_str())
                            )
                        });
                        reports.push((pair, r));
                    }
                    Err(e) => {
                        let (pair, mut ch, _, _) = running.swap_remove(k);
                        let _ = ch.kill();
                        let _ = ch.wait();
                        reports.push((pair, Err(format!("cannot wait for the worker: {e}"))));
                    }
                }
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    });
    reports.sort_by_key(|r| r.0);
    let mut report = Report {
        from: a.spec.from,
        to: a.spec.to,
        removed_temp_files: removed,
        threads,
        ..Default::default()
    };
    for ((sc, inst), r) in reports {
        match r {
            Ok(r) => {
                report.instruments.extend(r.instruments);
                report.errors.extend(r.errors);
            }
            Err(e) => report.errors.push(format!("{sc} {inst}: {e}")),
        }
    }
    report.finish(t0);
    Ok(report)
}

/// A worker dies with its parent (SIGKILL included), so no orphan writes into an
/// output tree whose lock is gone.
fn die_with_parent(c: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe; the closure allocates nothing.
        unsafe {
            c.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = c;
}

pub fn run(a: Args) -> i32 {
    let started_utc = fgmcal::catalogue::utc_now();
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let cfg = match a.spec.config() {
        Ok(c) => c,
        Err(rc) => return rc,
    };
    let recorded = recorded_of(&a);
    let archive = match crate::cli::scan_archive(&a.spec.l1) {
        Ok(x) => x,
        Err(rc) => return rc,
    };
    let selected = |sc: Spacecraft, inst: Instrument| {
        a.spec.select.matches(sc, inst)
            && (a.only.is_empty() || a.only.contains(&pair_name(sc, inst)))
    };
    let pairs: Vec<_> = archive
        .days
        .keys()
        .copied()
        .filter(|&(s, i)| selected(s, i))
        .collect();
    let procs = jobs.min(pairs.len());
    let bars = Bars::new();
    let r = if a.worker_of.is_none() && procs > 1 && !a.dry_run {
        // The instruments that also write L2 take about twice as long: they start
        // first, so that the run does not end on one of them alone.
        let mut pairs = pairs;
        pairs.sort_by_key(|&(_, i)| i != cfg.products.survey_instrument);
        // Where every instrument has a worker from the start, the run ends on
        // the slowest alone: each worker then gets twice its share of the threads
        // (at most all), so that the last ones keep the cores busy. Twice, not
        // all: each thread holds a day in flight. With more instruments than
        // workers the queue keeps the cores busy on its own.
        let share = (jobs / procs).max(1);
        let threads = if pairs.len() <= procs {
            (2 * share).min(jobs)
        } else {
            share
        };
        run_pool(&a, pairs, procs, threads, &bars)
    } else {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs)
            .build_global();
        if let Some(pid) = a.worker_of {
            // The parent may have died before PR_SET_PDEATHSIG took effect.
            if std::os::unix::process::parent_id() != pid {
                eprintln!("error: the reprocess process {pid} that started this worker is gone");
                return 2;
            }
        }
        let opts = Options {
            select: &selected,
            from: a.spec.from,
            to: a.spec.to,
            worker_of: a.worker_of,
            dry_run: a.dry_run,
            reread: a.reread,
            on_instrument: None,
            run: fgmcal::provenance::RunContext::of_process().with_command(recorded.clone()),
        };
        let worker = a.worker_of.is_some();
        // The report's figures, drawn where the models are, after each instrument.
        let figures = |d: &fgmcal::pipeline::InstrumentDone| {
            let t = std::time::Instant::now();
            let r = fgmcal::report::draw_during_run(&a.spec.out, d, &cfg);
            if let Ok(f) = &r {
                tracing::info!(
                    "{} {}: report figures: {} drawn, {} kept in {:.2} s",
                    d.spacecraft,
                    d.instrument,
                    f.drawn,
                    f.kept,
                    t.elapsed().as_secs_f64()
                );
            }
            report_figures_done(d, r)
        };
        let opts = Options {
            on_instrument: (!a.no_report && !a.dry_run).then_some(&figures as _),
            ..opts
        };
        reprocess_with(&archive, &a.spec.out, &opts, &cfg, &|p| {
            if worker {
                eprintln!(
                    "{EVENT}{} {} {} {} {}",
                    p.spacecraft, p.instrument, p.stage, p.done, p.total
                );
            } else {
                bars.update(p)
            }
        })
        .map_err(|e| e.to_string())
    };
    bars.finish();
    let report = match r {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    if a.json || a.worker_of.is_some() {
        if let Err(rc) = crate::cli::print_json(&report) {
            return rc;
        }
    } else if a.dry_run {
        print_plan(&report);
    } else {
        print_report(&report);
    }
    if a.worker_of.is_none() && !a.dry_run && !a.no_report && !report.nothing_to_do {
        let sw = fgmcal::provenance::Software::this();
        let record = fgmcal::report::RunRecord {
            software_version: sw.version,
            software_revision: sw.revision,
            command: serde_json::to_value(&recorded).unwrap_or_default(),
            parameters: cfg.recorded_parameters(),
            l1_root: abs(&a.spec.l1),
            out_root: abs(&a.spec.out),
            selection: selection_text(&a),
            started_utc,
            finished_utc: fgmcal::catalogue::utc_now(),
            jobs,
            report,
        };
        let written = record.save(&a.spec.out).and_then(|()| {
            // Another run may have started since: the page waits for none.
            let _lock = fgmcal::io::lock::OutLock::take(&a.spec.out)?;
            crate::cli::report::write(&a.spec.out, Some(&archive), &a.spec.select, &cfg)
        });
        match written {
            Ok(o) if a.json => eprintln!(
                "report {}: {} orbits, {} to check, {} figures ({} drawn), {:.1} s",
                o.page.display(),
                o.orbits,
                o.marked,
                o.figures,
                o.figures_drawn,
                o.seconds
            ),
            Ok(o) => crate::cli::report::print_outcome(&o),
            Err(e) => eprintln!("warning: the run report was not written: {e} (`fgmcal report --out {}` tries again)", a.spec.out.display()),
        }
        return i32::from(!record.report.errors.is_empty());
    }
    i32::from(!report.errors.is_empty())
}

fn abs(p: &std::path::Path) -> String {
    std::path::absolute(p)
        .unwrap_or_else(|_| p.to_path_buf())
        .display()
        .to_string()
}

/// The run's selection in words, for its report.
fn selection_text(a: &Args) -> String {
    let sel = a.spec.select.args();
    let mut s = if sel.is_empty() {
        "every spacecraft and instrument of the archive".to_string()
    } else {
        sel.join(" ")
    };
    match (a.spec.from, a.spec.to) {
        (None, None) => s += ", every day",
        (f, t) => {
            s += &format!(
                ", days {} to {}",
                f.map_or("the first".into(), |d| d.to_string()),
                t.map_or("the last".into(), |d| d.to_string())
            )
        }
    }
    s
}

/// Warn of the figures an instrument's run could not draw (`fgmcal report` draws
/// them again).
fn report_figures_done(
    d: &fgmcal::pipeline::InstrumentDone,
    r: Result<fgmcal::report::figures::FigureSet, fgmcal::report::ReportError>,
) {
    match r {
        Ok(f) => {
            for e in &f.errors {
                tracing::warn!("report figures: {e}");
            }
        }
        Err(e) => tracing::warn!(
            "{} {}: report figures: {e} (`fgmcal report` draws them again)",
            d.spacecraft,
            d.instrument
        ),
    }
}

/// The files a dry run would write, with the reasons, and a count per kind.
pub(crate) fn print_plan(r: &Report) {
    let planned = r.planned.as_deref().unwrap_or(&[]);
    for p in planned {
        println!("{}", p.path);
        for why in &p.reasons {
            println!("  {:<8} {why}", p.kind);
        }
    }
    for e in &r.errors {
        println!("error: {e}");
    }
    let mut kinds: std::collections::BTreeMap<&str, usize> = Default::default();
    for p in planned {
        *kinds.entry(p.kind.as_str()).or_default() += 1;
    }
    let per: Vec<String> = kinds.iter().map(|(k, n)| format!("{n} {k}")).collect();
    if planned.is_empty() {
        println!("nothing to do: every file is up to date (dry run, nothing written)");
    } else {
        println!(
            "{} files would be written ({}); dry run, nothing written, {:.1} s",
            planned.len(),
            per.join(", "),
            r.total_s
        );
    }
}
