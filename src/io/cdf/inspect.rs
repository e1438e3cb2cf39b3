//! Human-readable dump of a CDF file.
use super::error::CdfError;
use super::read::{CdfFile, Scope};
use super::types::Compression;
use std::fmt::Write;
use std::path::Path;

/// Describes variables, types, dims, record counts, compression, all
/// attributes with their types, and the first `n_records` records.
pub fn inspect(path: impl AsRef<Path>, n_records: usize) -> Result<String, CdfError> {
    let path = path.as_ref();
    let f = CdfFile::open(path)?;
    let i = f.info();
    // A damaged file is an error, not a dump of wrong values.
    if i.md5 && !i.file_compressed {
        f.verify_checksum()?;
    }
    let mut s = String::new();
    let _ = writeln!(s, "CDF {}", path.display());
    let _ = writeln!(
        s,
        "  version {}.{}.{}, encoding {}, {}, checksum {}{}",
        i.version.0,
        i.version.1,
        i.version.2,
        i.encoding,
        if i.row_major {
            "row-major"
        } else {
            "column-major"
        },
        if i.md5 { "MD5 (verified)" } else { "none" },
        if i.file_compressed {
            ", whole file compressed"
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "  {} bytes, leap seconds last updated {}",
        f.file_len(),
        i.leap_second_last_updated
    );
    let _ = writeln!(s, "global attributes:");
    for a in f.attributes().iter().filter(|a| a.scope == Scope::Global) {
        for (n, v) in &a.entries {
            let _ = writeln!(
                s,
                "  {}[{}] ({}) = {}",
                a.name,
                n,
                v.data_type(),
                v.format_all(16)
            );
        }
        if a.entries.is_empty() {
            let _ = writeln!(s, "  {} (no entries)", a.name);
        }
    }
    let _ = writeln!(s, "variables:");
    for v in f.variables() {
        let comp = match v.compression {
            Compression::None => "none".to_string(),
            Compression::Gzip(l) => format!("gzip {l}"),
            Compression::Rle => "RLE".to_string(),
            Compression::Huffman => "Huffman".to_string(),
            Compression::AdaptiveHuffman => "adaptive Huffman".to_string(),
            Compression::Other(c) => format!("type {c}"),
        };
        let _ = writeln!(
            s,
            "  {}: {} x{} dims {:?} {} records{}, compression {}, blocking {}, sparse {:?}",
            v.name,
            v.data_type,
            v.num_elems,
            v.dims,
            v.num_records,
            if v.record_vary { "" } else { " (NRV)" },
            comp,
            v.blocking_factor,
            v.sparse
        );
        if let Some(p) = &v.pad {
            let _ = writeln!(s, "    pad = {}", p.format_all(4));
        }
        for (n, a) in &v.attributes {
            let _ = writeln!(s, "    {} ({}) = {}", n, a.data_type(), a.format_all(16));
        }
        let n = (n_records as u64).min(v.num_records);
        if n > 0 {
            match f.read_values_range(&v.name, 0, n) {
                Ok(vals) => {
                    let per = (v.values_per_record() * v.num_elems).max(1);
                    for r in 0..n as usize {
                        let rec = vals.slice(r * per, (r + 1) * per);
                        let shown = if v.data_type.is_char() {
                            // One quoted string per value.
                            let strs: Vec<String> = (0..per / v.num_elems.max(1))
                                .map(|k| {
                                    rec.slice(k * v.num_elems, (k + 1) * v.num_elems)
                                        .format_all(1)
                                })
                                .collect();
                            format!("[{}]", strs.join(", "))
                        } else {
                            rec.format_all(32)
                        };
                        let _ = writeln!(s, "    [{r}] {shown}");
                    }
                }
                Err(e) => {
                    let _ = writeln!(s, "    (records unreadable: {e})");
                }
            }
        }
    }
    Ok(s)
}
