//! `fgmcal products --level l2pre|l2`: calibrate every day with the newest table
//! of the level's kind and write the products.

use fgmcal::io::dataset::Format;
use fgmcal::pipeline::plan::plan_orbits;
use fgmcal::pipeline::products_instrument::{latest_table, run_products, LevelJob};
use fgmcal::pipeline::InstrumentJob;
use fgmcal::products::Level;
use fgmcal::types::TableKind;

#[derive(Clone, Copy, clap::ValueEnum)]
enum LevelArg {
    L2pre,
    L2,
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, value_enum)]
    level: LevelArg,
    #[command(flatten)]
    stage: crate::cli::StageArgs,
    /// Formats, comma-separated: nc, cdf, h5 (default: products.formats, nc,cdf).
    #[arg(long, value_delimiter = ',')]
    format: Option<Vec<Format>>,
}

pub fn run(a: Args) -> i32 {
    let st = match a.stage.open("products", |cfg| {
        if let Some(f) = &a.format {
            cfg.products.formats = f.clone();
        }
    }) {
        Ok(x) => x,
        Err(rc) => return rc,
    };
    let (archive, cfg) = (&st.archive, &st.cfg);
    let (level, kind) = match a.level {
        LevelArg::L2pre => (Level::L2pre, TableKind::Preliminary),
        LevelArg::L2 => (Level::L2, TableKind::Final),
    };
    let mut rc = 0;
    for (&(sc, inst), days) in &archive.days {
        if !a.stage.select.matches(sc, inst) {
            continue;
        }
        if level == Level::L2 && inst != cfg.products.survey_instrument {
            continue;
        }
        let r = (|| -> Result<_, Box<dyn std::error::Error>> {
            let table = latest_table(&a.stage.out, sc, inst, kind)?.ok_or_else(|| {
                format!(
                    "no {kind} table for {sc} {inst} under {}: run `fgmcal {}` first",
                    a.stage.out.display(),
                    if kind == TableKind::Final {
                        "tables"
                    } else {
                        "offsets"
                    }
                )
            })?;
            let plan = plan_orbits(days, cfg)?;
            let pb = crate::cli::progress(days.len() as u64, &format!("{sc} {}", level.as_str()));
            let job = InstrumentJob::new(archive, sc, inst, &a.stage.out, cfg);
            let lj = LevelJob {
                level,
                table: &table,
                table_parents: &[],
            };
            let v = run_products(&job, &lj, &plan.orbits, &|d, _| pb.set_position(d))?;
            pb.finish_and_clear();
            Ok((table, v))
        })();
        match r {
            Ok((t, v)) => {
                let samples: usize = v.iter().map(|p| p.samples).sum();
                let flagged: usize = v.iter().map(|p| p.flagged).sum();
                println!(
                    "{sc} {inst} {}: {} days, {samples} samples ({flagged} flagged), table {}",
                    level.as_str(),
                    v.len(),
                    t.describe()
                );
                for p in &v {
                    for f in &p.files {
                        println!("  {}", f.display());
                    }
                }
            }
            Err(e) => {
                eprintln!("error: {sc} {inst}: {e}");
                rc = 1;
            }
        }
    }
    rc
}
