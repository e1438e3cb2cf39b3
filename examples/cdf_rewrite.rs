//! Reads a CDF and writes it back with the same variables, types, dims,
//! attributes and compression: `cdf_rewrite IN OUT`.
use fgmcal::io::cdf::{CdfError, CdfFile, CdfWriter, Scope, VarSpec, WriterOptions};
use std::fs::OpenOptions;

/// Records copied per chunk, so big files stream through bounded memory.
const CHUNK: u64 = 65536;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        eprintln!("usage: cdf_rewrite IN OUT");
        std::process::exit(2);
    }
    if let Err(e) = rewrite(&args[1], &args[2]) {
        eprintln!("cdf_rewrite: {e}");
        std::process::exit(1);
    }
}

fn rewrite(input: &str, output: &str) -> Result<(), CdfError> {
    let src = CdfFile::open(input)?;
    let out = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(output)?;
    let opts = WriterOptions {
        checksum: src.info().md5,
        leap_second_last_updated: src.info().leap_second_last_updated,
        ..WriterOptions::default()
    };
    let mut w = CdfWriter::new(out, opts)?;
    for a in src.attributes() {
        w.declare_attr(&a.name, a.scope)?;
        if a.scope == Scope::Global {
            for (n, v) in &a.entries {
                w.global_entry(&a.name, *n, v.clone())?;
            }
        }
    }
    let mut ids = Vec::new();
    for v in src.variables() {
        let mut spec = VarSpec::new(&v.name, v.data_type)
            .dims(&v.dims)
            .num_elems(v.num_elems)
            .compression(v.compression);
        spec.record_vary = v.record_vary;
        if v.blocking_factor > 0 {
            spec.blocking_factor = Some(v.blocking_factor as usize);
        }
        spec.pad = v.pad.clone();
        let id = w.add_var(spec)?;
        for (name, value) in &v.attributes {
            w.var_attr(id, name, value.clone())?;
        }
        ids.push(id);
    }
    for (v, id) in src.variables().iter().zip(ids) {
        let mut start = 0;
        while start < v.num_records {
            let vals = src.read_values_range(&v.name, start, CHUNK)?;
            w.append_values(id, &vals)?;
            start += CHUNK;
        }
    }
    w.finish()?;
    Ok(())
}
