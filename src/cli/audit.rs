//! `fgmcal audit FILE…`: lineage trees with every present file hashed again;
//! `fgmcal audit --table ID@VERSION --out ROOT`: the products made with a table.

use fgmcal::catalogue::audit::{audit_files, products_with_table, AuditOptions, Node};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Products, dynamic-offset products or tables to audit.
    files: Vec<PathBuf>,
    /// List the products made with this table block (e.g. mms1_afg_cal_20160702@1.2.0); needs --out.
    #[arg(long, value_name = "ID@VERSION")]
    table: Option<String>,
    /// L1 archive root the recorded L1 paths are relative to (default: the one the
    /// output tree's catalogue recorded for its newest run).
    #[arg(long)]
    l1: Option<PathBuf>,
    /// Output root the recorded tables and offsets are relative to (default: found
    /// from each file's place in the output layout).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Machine-readable report on stdout.
    #[arg(long)]
    json: bool,
}

fn print_tree(n: &Node, depth: usize) {
    let pad = "  ".repeat(depth);
    let detail = if n.detail.is_empty() {
        String::new()
    } else {
        format!("  ({})", n.detail)
    };
    println!(
        "{pad}{:<8} {}  {}{detail}",
        n.role,
        n.path,
        n.status.as_str()
    );
    for c in &n.children {
        print_tree(c, depth + 1);
    }
}

fn emit<T: serde::Serialize>(v: &T) -> i32 {
    crate::cli::print_json(v).map_or_else(|rc| rc, |()| 0)
}

pub fn run(a: Args) -> i32 {
    if let Some(spec) = &a.table {
        let Some(out) = &a.out else {
            eprintln!("error: --table needs --out ROOT (the output tree whose catalogue to ask)");
            return 2;
        };
        if let Err(rc) = crate::cli::refresh_catalogue(out) {
            return rc;
        }
        let rows = match products_with_table(out, spec) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("error: {e}");
                return 2;
            }
        };
        if a.json {
            return emit(&rows);
        }
        for r in &rows {
            let when = r
                .day
                .clone()
                .or_else(|| r.orbit.map(|o| format!("orbit {o}")))
                .unwrap_or_default();
            println!(
                "{}  {} {} {}{}",
                r.path,
                r.kind,
                when,
                r.format,
                if r.current { "" } else { "  (superseded)" }
            );
        }
        println!("{} products made with {spec}", rows.len());
        return 0;
    }
    if a.files.is_empty() {
        eprintln!("error: give the files to audit, or --table ID@VERSION --out ROOT");
        return 2;
    }
    let report = audit_files(
        &a.files,
        &AuditOptions {
            l1_root: a.l1.clone(),
            out_root: a.out.clone(),
        },
    );
    if a.json {
        let rc = emit(&report);
        return if rc != 0 { rc } else { i32::from(!report.ok) };
    }
    for t in &report.trees {
        print_tree(t, 0);
    }
    if report.ok {
        println!(
            "audit passed: {} files, {} hashed, every one as recorded",
            report.trees.len(),
            report.files_hashed
        );
        0
    } else {
        println!("audit FAILED: {} problems", report.problems.len());
        for p in &report.problems {
            println!(
                "  {} {} {}: {} (under {})",
                p.status.as_str(),
                p.role,
                p.path,
                p.detail,
                p.audited
            );
        }
        1
    }
}
