//! Writes a CDF with every data type, NRV label variables, typed attributes,
//! compressed and uncompressed variables: `cdf_sample OUT [--nested]`.
//! `--nested` uses tiny blocks and 3-entry VXRs to force nested VXRs.
use fgmcal::io::cdf::{CdfError, CdfValues, CdfWriter, DataType, VarSpec, WriterOptions};
use std::fs::OpenOptions;

const N: usize = 1000;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 2 {
        eprintln!("usage: cdf_sample OUT [--nested]");
        std::process::exit(2);
    }
    let nested = args.iter().any(|a| a == "--nested");
    if let Err(e) = write(&args[1], nested) {
        eprintln!("cdf_sample: {e}");
        std::process::exit(1);
    }
}

fn write(path: &str, nested: bool) -> Result<(), CdfError> {
    let out = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(path)?;
    let opts = WriterOptions {
        vxr_entries: if nested { 3 } else { 64 },
        ..WriterOptions::default()
    };
    let bf = |s: VarSpec| if nested { s.blocking_factor(17) } else { s };
    let mut w = CdfWriter::new(out, opts)?;
    w.global_attr("Project", vec!["STP>Solar-Terrestrial Physics".into()])?;
    w.global_attr("TEXT", vec!["first entry".into(), "second entry".into()])?;
    w.global_attr("g_int1", vec![CdfValues::Int1(vec![-5, 7])])?;
    w.global_attr("g_int2", vec![CdfValues::Int2(vec![-300])])?;
    w.global_attr("g_int4", vec![CdfValues::Int4(vec![-70000, 1])])?;
    w.global_attr("g_int8", vec![CdfValues::Int8(vec![-5_000_000_000])])?;
    w.global_attr("g_uint1", vec![CdfValues::Uint1(vec![200])])?;
    w.global_attr("g_uint2", vec![CdfValues::Uint2(vec![60000])])?;
    w.global_attr("g_uint4", vec![CdfValues::Uint4(vec![4_000_000_000])])?;
    w.global_attr("g_real4", vec![CdfValues::Real4(vec![1.5, -2.25])])?;
    w.global_attr(
        "g_real8",
        vec![CdfValues::Real8(vec![std::f64::consts::PI])],
    )?;
    w.global_attr("g_float", vec![CdfValues::Float(vec![0.1])])?;
    w.global_attr("g_double", vec![CdfValues::Double(vec![1e300])])?;
    w.global_attr("g_byte", vec![CdfValues::Byte(vec![-1])])?;
    w.global_attr(
        "g_epoch",
        vec![CdfValues::Epoch(vec![63_000_000_000_000.0])],
    )?;
    w.global_attr(
        "g_tt2000",
        vec![CdfValues::TimeTt2000(vec![498272793048243059])],
    )?;

    // Time and vector data, as in the MMS L2 products.
    let epoch = bf(VarSpec::new("Epoch", DataType::TimeTt2000));
    let epoch = w.add_var(epoch)?;
    w.var_attr(epoch, "CATDESC", "Time tags".into())?;
    w.var_attr(epoch, "VAR_TYPE", "support_data".into())?;
    w.var_attr_own_type(epoch, "FILLVAL", CdfValues::Int8(vec![i64::MIN]))?;
    w.var_attr_own_type(
        epoch,
        "VALIDMIN",
        CdfValues::Int8(vec![-315575942816000000]),
    )?;
    let b = w.add_var(bf(VarSpec::new("b_gse", DataType::Real4)
        .dims(&[4])
        .gzip(6)))?;
    w.var_attr(b, "CATDESC", "Field in GSE".into())?;
    w.var_attr(b, "DEPEND_0", "Epoch".into())?;
    w.var_attr(b, "LABL_PTR_1", "label_b_gse".into())?;
    w.var_attr(b, "VAR_TYPE", "data".into())?;
    w.var_attr(b, "UNITS", "nT".into())?;
    w.var_attr_own_type(b, "FILLVAL", CdfValues::Real8(vec![-1e31]))?;
    w.var_attr_own_type(b, "VALIDMIN", CdfValues::Real8(vec![-1e5]))?;
    w.var_attr_own_type(b, "VALIDMAX", CdfValues::Real8(vec![1e5]))?;
    let label = w.add_var(
        VarSpec::new("label_b_gse", DataType::Char)
            .num_elems(10)
            .dims(&[4])
            .nrv(),
    )?;
    w.var_attr(label, "VAR_TYPE", "metadata".into())?;
    w.var_attr(label, "CATDESC", "Labels".into())?;
    w.var_attr(label, "FIELDNAM", "Labels".into())?;
    let mat = w.add_var(bf(VarSpec::new("matrix", DataType::Real8)
        .dims(&[2, 3])
        .gzip(9)))?;
    w.var_attr(mat, "DEPEND_0", "Epoch".into())?;
    w.var_attr(mat, "VAR_TYPE", "data".into())?;
    let nrv = w.add_var(VarSpec::new("nrv_vec", DataType::Int4).dims(&[3]).nrv())?;
    // No records at all (e.g. a product variable with no data that day).
    let empty = w.add_var(VarSpec::new("empty_b", DataType::Real4).dims(&[4]).gzip(6))?;
    w.var_attr(empty, "DEPEND_0", "Epoch".into())?;
    w.var_attr(empty, "VAR_TYPE", "data".into())?;
    w.var_attr(nrv, "VAR_TYPE", "support_data".into())?;

    let mut scalars = Vec::new();
    for (i, dt) in [
        DataType::Int1,
        DataType::Int2,
        DataType::Int4,
        DataType::Int8,
        DataType::Uint1,
        DataType::Uint2,
        DataType::Uint4,
        DataType::Float,
        DataType::Double,
        DataType::Byte,
        DataType::Epoch,
    ]
    .into_iter()
    .enumerate()
    {
        let name = format!("s_{}", dt.name()[4..].to_lowercase());
        let mut spec = bf(VarSpec::new(&name, dt));
        if i % 2 == 0 {
            spec = spec.gzip(6);
        }
        let id = w.add_var(spec)?;
        w.var_attr(id, "DEPEND_0", "Epoch".into())?;
        w.var_attr(id, "VAR_TYPE", "data".into())?;
        w.var_attr_own_type(id, "FILLVAL", istp_fill(dt))?;
        scalars.push((id, dt));
    }

    // Data in two unaligned chunks.
    for (lo, hi) in [(0, 333), (333, N)] {
        let t: Vec<i64> = (lo..hi)
            .map(|i| 498272793048243059 + i as i64 * 7_812_500)
            .collect();
        w.append_records(epoch, &t)?;
        let bv: Vec<f32> = (lo * 4..hi * 4)
            .map(|k| ((k * 37) % 1000) as f32 * 0.125 - 60.0)
            .collect();
        w.append_records(b, &bv)?;
        let m: Vec<f64> = (lo * 6..hi * 6).map(|k| k as f64 * 0.5 - 3.0).collect();
        w.append_records(mat, &m)?;
        for &(id, dt) in &scalars {
            let vals = scalar_values(dt, lo, hi);
            w.append_values(id, &vals)?;
        }
    }
    w.append_strings(label, &["Bx GSE", "By GSE", "Bz GSE", "Bt"])?;
    w.append_records(nrv, &[1i32, -2, 3])?;
    w.finish()?;
    Ok(())
}

/// ISTP fill values, given as the widest type; the writer converts them.
fn istp_fill(dt: DataType) -> CdfValues {
    match dt {
        DataType::Int1 | DataType::Byte => CdfValues::Int8(vec![-128]),
        DataType::Int2 => CdfValues::Int8(vec![-32768]),
        DataType::Int4 => CdfValues::Int8(vec![-2147483648]),
        DataType::Int8 => CdfValues::Int8(vec![i64::MIN]),
        DataType::Uint1 => CdfValues::Int8(vec![255]),
        DataType::Uint2 => CdfValues::Int8(vec![65535]),
        DataType::Uint4 => CdfValues::Int8(vec![4294967295]),
        _ => CdfValues::Real8(vec![-1e31]),
    }
}

fn scalar_values(dt: DataType, lo: usize, hi: usize) -> CdfValues {
    let r = lo..hi;
    match dt {
        DataType::Int1 => CdfValues::Int1(r.map(|i| ((i % 200) as i16 - 100) as i8).collect()),
        DataType::Byte => CdfValues::Byte(r.map(|i| (i % 100) as i8).collect()),
        DataType::Int2 => CdfValues::Int2(r.map(|i| i as i16 * 30 - 15000).collect()),
        DataType::Int4 => CdfValues::Int4(r.map(|i| i as i32 * 100_000 - 7).collect()),
        DataType::Int8 => CdfValues::Int8(r.map(|i| i as i64 * 10_000_000_000 - 1).collect()),
        DataType::Uint1 => CdfValues::Uint1(r.map(|i| (i % 250) as u8).collect()),
        DataType::Uint2 => CdfValues::Uint2(r.map(|i| i as u16 * 60).collect()),
        DataType::Uint4 => CdfValues::Uint4(r.map(|i| i as u32 * 4_000_000).collect()),
        DataType::Float => CdfValues::Float(r.map(|i| i as f32 / 3.0).collect()),
        DataType::Double => CdfValues::Double(r.map(|i| i as f64 / 7.0).collect()),
        _ => CdfValues::Epoch(r.map(|i| 63_600_000_000_000.0 + i as f64 * 125.0).collect()),
    }
}
