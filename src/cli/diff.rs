//! `fgmcal diff OLD NEW`: what changed between two calibration tables or two
//! daily products (any of nc, cdf, h5), as text or JSON.

use fgmcal::catalogue::diff::{
    diff, Diff, DiffOptions, ProductDiff, RangeOffsets, Span, TableDiff, VectorDiff,
};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The earlier version: a table (.csv) or a product (.nc, .cdf, .h5).
    old: PathBuf,
    /// The later version, of the same kind (a product may be of another format).
    new: PathBuf,
    /// Machine-readable report on stdout.
    #[arg(long)]
    json: bool,
    /// Exit 1 when anything differs (0 when nothing does; 2 on an error).
    #[arg(long)]
    fail_on_diff: bool,
    /// With --fail-on-diff, only data differences count, not the table headers or
    /// global attributes (which a new run always changes: generation time, provenance).
    #[arg(long)]
    ignore_metadata: bool,
    /// Grid step of the o(t) comparison of two tables, seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 10.0)]
    step: f64,
}

pub fn run(a: Args) -> i32 {
    if !(a.step.is_finite() && a.step >= 1e-9) {
        eprintln!(
            "error: --step must be a positive number of seconds, not {}",
            a.step
        );
        return 2;
    }
    let opts = DiffOptions {
        step_ns: (a.step * 1e9).round() as i64,
        ..DiffOptions::default()
    };
    let report = match diff(&a.old, &a.new, &opts) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    if a.json {
        if let Err(rc) = crate::cli::print_json(&report) {
            return rc;
        }
    } else {
        match &report {
            Diff::Table(t) => print_table(t),
            Diff::Product(p) => print_product(p),
        }
        println!("{}", verdict(&report));
    }
    let differs = report.data_differs() || (report.metadata_differs() && !a.ignore_metadata);
    i32::from(a.fail_on_diff && differs)
}

fn verdict(r: &Diff) -> String {
    let meta = if r.metadata_differs() {
        "metadata differ"
    } else {
        "metadata the same"
    };
    if r.data_differs() {
        format!("DATA DIFFER; {meta}")
    } else {
        format!("no data difference; {meta}")
    }
}

/// nT with 6 decimals, or in exponent form below them.
fn nt(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if x.abs() >= 1e-3 {
        format!("{x:.6}")
    } else {
        format!("{x:.3e}")
    }
}

fn span(s: &Option<Span>) -> String {
    match s {
        Some(s) if s.first == s.last => format!("at {}", s.first),
        Some(s) => format!("from {} to {}", s.first, s.last),
        None => "nowhere".into(),
    }
}

fn print_table(t: &TableDiff) {
    let v = |x: &Option<String>| x.as_deref().unwrap_or("?").to_string();
    println!("table OLD {} (version {})", t.old, v(&t.old_version));
    println!("      NEW {} (version {})", t.new, v(&t.new_version));
    if !t.header_changed.is_empty() {
        println!("header lines that differ: {}", t.header_changed.join(", "));
    }
    println!(
        "rows: {} changed, {} added, {} removed",
        t.rows_changed.len(),
        t.rows_added.len(),
        t.rows_removed.len()
    );
    for r in &t.rows_changed {
        let cols: Vec<String> = r
            .columns
            .iter()
            .map(|c| format!("{} {} -> {} ({:+})", c.column, c.old, c.new, c.delta))
            .collect();
        println!(
            "  changed {:<4} {}: {}",
            r.range,
            r.valid_from,
            cols.join(", ")
        );
    }
    for r in &t.rows_added {
        println!("  added   {:<4} {}", r.range, r.valid_from);
    }
    for r in &t.rows_removed {
        println!("  removed {:<4} {}", r.range, r.valid_from);
    }
    for o in &t.offsets {
        print_offsets(o);
    }
}

fn print_offsets(o: &RangeOffsets) {
    println!(
        "o(t), {} range, every {} s and at each row: NEW - OLD differs {}",
        o.range,
        o.step_s,
        span(&o.affected)
    );
    if o.affected.is_none() {
        return;
    }
    println!(
        "  {:<10} {:>7} {:>9} {:>12} {:>12} {:>12} {:>12} {:>12} {:>12}",
        "day",
        "points",
        "differing",
        "max|dO1|",
        "max|dO2|",
        "max|dO3|",
        "rms dO1",
        "rms dO2",
        "rms dO3"
    );
    for d in &o.days {
        println!(
            "  {:<10} {:>7} {:>9} {:>12} {:>12} {:>12} {:>12} {:>12} {:>12}",
            d.day,
            d.points,
            d.differing,
            nt(d.max_abs_nt[0]),
            nt(d.max_abs_nt[1]),
            nt(d.max_abs_nt[2]),
            nt(d.rms_nt[0]),
            nt(d.rms_nt[1]),
            nt(d.rms_nt[2])
        );
        if d.one_table_only > 0 {
            println!(
                "  {:<10} and {} times where only one table has a row in force",
                "", d.one_table_only
            );
        }
    }
    println!("  (nT)");
}

fn names(a: &str, b: &str) -> String {
    if a == b {
        a.to_string()
    } else {
        format!("{a} -> {b}")
    }
}

fn print_vector(v: &VectorDiff) {
    println!(
        "{}: {} of {} samples differ ({} fill changes), {}",
        names(&v.old_name, &v.new_name),
        v.differing,
        v.compared,
        v.fill_changed,
        span(&v.affected)
    );
    if v.differing == 0 {
        return;
    }
    for c in &v.components {
        println!(
            "  {:<5} max|d| {:>12} nT  rms {:>12} nT  over {} samples{}",
            c.component,
            nt(c.max_abs_nt),
            nt(c.rms_nt),
            c.n,
            c.max_at
                .as_deref()
                .map(|t| format!(", largest at {t}"))
                .unwrap_or_default()
        );
    }
}

fn print_product(p: &ProductDiff) {
    let v = |x: &Option<String>| x.as_deref().unwrap_or("?").to_string();
    println!(
        "product OLD {} (Data_version {})",
        p.old,
        v(&p.old_data_version)
    );
    println!(
        "        NEW {} (Data_version {})",
        p.new,
        v(&p.new_data_version)
    );
    let s = &p.samples;
    println!(
        "samples: {} in OLD, {} in NEW, {} matched by Epoch, {} only in OLD, {} only in NEW",
        s.old, s.new, s.matched, s.only_old, s.only_new
    );
    if s.unmatched.is_some() {
        println!("  unmatched epochs {}", span(&s.unmatched));
    }
    for x in &p.vectors {
        print_vector(x);
    }
    if let Some(f) = &p.flag {
        println!(
            "{}: {} of {} samples changed, {}",
            names(&f.old_name, &f.new_name),
            f.changed,
            f.compared,
            span(&f.affected)
        );
    }
    for o in &p.others_changed {
        match o.changed_records {
            Some(n) => println!(
                "{}: {n} matched records differ",
                names(&o.old_name, &o.new_name)
            ),
            None => println!("{}: values differ", names(&o.old_name, &o.new_name)),
        }
    }
    let list = |what: &str, v: &[String]| {
        if !v.is_empty() {
            println!("{what}: {}", v.join(", "));
        }
    };
    list("variables only in OLD", &p.variables_only_old);
    list("variables only in NEW", &p.variables_only_new);
    list("global attributes that differ", &p.globals_changed);
    list("global attributes only in OLD", &p.globals_only_old);
    list("global attributes only in NEW", &p.globals_only_new);
}
