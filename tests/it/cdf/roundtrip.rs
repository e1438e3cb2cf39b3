//! Write → read round trips of the in-house CDF codec.
use fgmcal::io::cdf::{
    CdfError, CdfFile, CdfValues, CdfWriter, Compression, DataType, Scope, SparseRecords, VarSpec,
    WriterOptions,
};
use std::io::Cursor;

fn writer(checksum: bool) -> CdfWriter<Cursor<Vec<u8>>> {
    let opts = WriterOptions {
        checksum,
        ..WriterOptions::default()
    };
    CdfWriter::new(Cursor::new(Vec::new()), opts).unwrap()
}

/// `n` deterministic values of type `dt` (`ne` bytes per string for chars).
fn values(dt: DataType, n: usize, seed: usize) -> CdfValues {
    let r = (0..n).map(|i| i + seed);
    match dt {
        DataType::Int1 => CdfValues::Int1(r.map(|i| (i % 256) as u8 as i8).collect()),
        DataType::Byte => CdfValues::Byte(r.map(|i| (i * 7 % 256) as u8 as i8).collect()),
        DataType::Int2 => CdfValues::Int2(r.map(|i| (i * 31 % 65536) as u16 as i16).collect()),
        DataType::Int4 => CdfValues::Int4(r.map(|i| (i as i32).wrapping_mul(-100_003)).collect()),
        DataType::Int8 => CdfValues::Int8(
            r.map(|i| (i as i64).wrapping_mul(-1_000_000_007_000))
                .collect(),
        ),
        DataType::TimeTt2000 => CdfValues::TimeTt2000(
            r.map(|i| 498272793048243059 + i as i64 * 7_812_500)
                .collect(),
        ),
        DataType::Uint1 => CdfValues::Uint1(r.map(|i| (i % 256) as u8).collect()),
        DataType::Uint2 => CdfValues::Uint2(r.map(|i| (i * 13 % 65536) as u16).collect()),
        DataType::Uint4 => {
            CdfValues::Uint4(r.map(|i| (i as u32).wrapping_mul(2_654_435_761)).collect())
        }
        DataType::Real4 => CdfValues::Real4(r.map(|i| i as f32 * 0.1 - 7.5).collect()),
        DataType::Float => CdfValues::Float(r.map(|i| -(i as f32) / 3.0).collect()),
        DataType::Real8 => CdfValues::Real8(r.map(|i| i as f64 * 1e-3 + 1e10).collect()),
        DataType::Double => CdfValues::Double(r.map(|i| (i as f64).sqrt()).collect()),
        DataType::Epoch => CdfValues::Epoch(r.map(|i| 63_600_000_000_000.0 + i as f64).collect()),
        DataType::Epoch16 => CdfValues::Epoch16(
            r.map(|i| [63_600_000_000.0 + i as f64, i as f64 * 1e3])
                .collect(),
        ),
        DataType::Char => CdfValues::Char(r.map(|i| b'a' + (i % 26) as u8).collect()),
        DataType::Uchar => CdfValues::Uchar(r.map(|i| b'A' + (i % 26) as u8).collect()),
    }
}

#[test]
fn every_type_compressed_and_not_with_and_without_md5() {
    for checksum in [false, true] {
        for comp in [
            Compression::None,
            Compression::Gzip(6),
            Compression::Gzip(1),
        ] {
            let mut w = writer(checksum);
            let mut ids = Vec::new();
            for dt in DataType::ALL {
                let ne = if dt.is_char() { 5 } else { 1 };
                let spec = VarSpec::new(&format!("v_{}", dt.name()), dt)
                    .dims(&[3])
                    .num_elems(ne)
                    .compression(comp)
                    .blocking_factor(64);
                let id = w.add_var(spec).unwrap();
                // FILLVAL in the variable's own type, from any numeric input.
                if !dt.is_char() && dt != DataType::Epoch16 {
                    w.var_attr_own_type(id, "FILLVAL", CdfValues::Int8(vec![0]))
                        .unwrap();
                }
                w.var_attr(id, "CATDESC", CdfValues::text(&format!("variable of {dt}")))
                    .unwrap();
                ids.push((id, dt, ne));
            }
            let n_rec = 1000;
            for &(id, dt, ne) in &ids {
                w.append_values(id, &values(dt, n_rec * 3 * ne, 0)).unwrap();
            }
            let bytes = w.finish().unwrap().into_inner();
            let f = CdfFile::from_bytes(bytes).unwrap();
            assert_eq!(f.info().md5, checksum);
            if checksum {
                f.verify_checksum().unwrap();
            } else {
                assert!(matches!(f.verify_checksum(), Err(CdfError::NoChecksum)));
            }
            assert!(f.info().row_major);
            assert_eq!(f.info().encoding, 6);
            for &(_, dt, ne) in &ids {
                let name = format!("v_{}", dt.name());
                let v = f.variable(&name).unwrap();
                assert_eq!(v.data_type, dt);
                assert_eq!(v.num_elems, ne);
                assert_eq!(v.shape(), vec![n_rec, 3]);
                assert_eq!(v.compression, comp);
                assert_eq!(
                    f.read_values(&name).unwrap(),
                    values(dt, n_rec * 3 * ne, 0),
                    "{name}"
                );
                if !dt.is_char() && dt != DataType::Epoch16 {
                    assert_eq!(v.attr("FILLVAL").unwrap().data_type(), dt);
                }
                assert_eq!(
                    v.attr("CATDESC").unwrap().as_text().unwrap(),
                    format!("variable of {dt}")
                );
            }
        }
    }
}

#[test]
fn attributes_of_every_type() {
    let mut w = writer(true);
    for dt in DataType::ALL {
        let n = if dt.is_char() { 11 } else { 3 };
        w.global_attr(
            &format!("g_{}", dt.name()),
            vec![values(dt, n, 1), values(dt, 1, 5)],
        )
        .unwrap();
    }
    w.global_entry("sparse_entries", 4, CdfValues::Real8(vec![4.0]))
        .unwrap();
    w.global_entry("sparse_entries", 1, CdfValues::text("one"))
        .unwrap();
    w.global_attr("empty_text", vec![CdfValues::text("")])
        .unwrap();
    w.declare_attr("declared_only", Scope::Variable).unwrap();
    let v = w.add_var(VarSpec::new("x", DataType::Real4)).unwrap();
    for dt in DataType::ALL {
        w.var_attr(v, &format!("a_{}", dt.name()), values(dt, 2, 3))
            .unwrap();
    }
    assert!(
        w.var_attr(v, "g_CDF_INT1", CdfValues::Int1(vec![1]))
            .is_err(),
        "scope clash"
    );
    let f = CdfFile::from_bytes(w.finish().unwrap().into_inner()).unwrap();
    for dt in DataType::ALL {
        let a = f.global_attr(&format!("g_{}", dt.name())).unwrap();
        let n = if dt.is_char() { 11 } else { 3 };
        assert_eq!(
            a.entries,
            vec![(0, values(dt, n, 1)), (1, values(dt, 1, 5))]
        );
        assert_eq!(
            f.var_attr("x", &format!("a_{}", dt.name())),
            Some(&values(dt, 2, 3))
        );
    }
    let s = f.global_attr("sparse_entries").unwrap();
    assert_eq!(
        s.entries,
        vec![
            (1, CdfValues::text("one")),
            (4, CdfValues::Real8(vec![4.0]))
        ]
    );
    assert_eq!(
        f.global_attr("empty_text").unwrap().entries[0]
            .1
            .as_text()
            .unwrap(),
        ""
    );
    let d = f
        .attributes()
        .iter()
        .find(|a| a.name == "declared_only")
        .unwrap();
    assert_eq!(d.scope, Scope::Variable);
    // Attribute numbers follow definition order.
    let nums: Vec<usize> = f.attributes().iter().map(|a| a.num).collect();
    assert_eq!(nums, (0..f.attributes().len()).collect::<Vec<_>>());
}

#[test]
fn own_type_conversion_is_exact_for_integers() {
    let mut w = writer(false);
    let t = w.add_var(VarSpec::new("t", DataType::TimeTt2000)).unwrap();
    let u = w.add_var(VarSpec::new("u", DataType::Uint1)).unwrap();
    let r = w.add_var(VarSpec::new("r", DataType::Real4)).unwrap();
    w.var_attr_own_type(t, "FILLVAL", CdfValues::Int8(vec![i64::MIN]))
        .unwrap();
    w.var_attr_own_type(t, "VALIDMIN", CdfValues::Int8(vec![-315575942816000000]))
        .unwrap();
    assert!(w
        .var_attr_own_type(u, "FILLVAL", CdfValues::Int4(vec![256]))
        .is_err());
    assert!(w
        .var_attr_own_type(u, "FILLVAL", CdfValues::Real8(vec![1.5]))
        .is_err());
    w.var_attr_own_type(u, "FILLVAL", CdfValues::Real8(vec![255.0]))
        .unwrap();
    w.var_attr_own_type(r, "FILLVAL", CdfValues::Real8(vec![-1e31]))
        .unwrap();
    let f = CdfFile::from_bytes(w.finish().unwrap().into_inner()).unwrap();
    assert_eq!(
        f.var_attr("t", "FILLVAL"),
        Some(&CdfValues::TimeTt2000(vec![i64::MIN]))
    );
    assert_eq!(
        f.var_attr("t", "VALIDMIN"),
        Some(&CdfValues::TimeTt2000(vec![-315575942816000000]))
    );
    assert_eq!(
        f.var_attr("u", "FILLVAL"),
        Some(&CdfValues::Uint1(vec![255]))
    );
    assert_eq!(
        f.var_attr("r", "FILLVAL"),
        Some(&CdfValues::Real4(vec![-1e31f32]))
    );
}

#[test]
fn nrv_labels_and_zero_record_variables() {
    let mut w = writer(true);
    let lab = w
        .add_var(
            VarSpec::new("label_b_gse", DataType::Char)
                .num_elems(10)
                .dims(&[4])
                .nrv(),
        )
        .unwrap();
    let nrv = w
        .add_var(VarSpec::new("nrv", DataType::Real8).dims(&[2, 2]).nrv())
        .unwrap();
    w.add_var(VarSpec::new("empty", DataType::Real4).dims(&[4]).gzip(6))
        .unwrap();
    w.add_var(VarSpec::new("empty_nrv", DataType::Int4).nrv())
        .unwrap();
    w.append_strings(lab, &["Bx GSE", "By GSE", "Bz GSE", "Bt"])
        .unwrap();
    assert!(
        w.append_records(nrv, &[1.0f64; 8]).is_err(),
        "NRV takes one record"
    );
    w.append_records(nrv, &[1.0f64, 2.0, 3.0, 4.0]).unwrap();
    assert!(
        w.append_records(nrv, &[1.0f64; 4]).is_err(),
        "NRV takes one record"
    );
    let f = CdfFile::from_bytes(w.finish().unwrap().into_inner()).unwrap();
    let v = f.variable("label_b_gse").unwrap();
    assert!(!v.record_vary);
    assert_eq!(
        (v.num_records, v.num_elems, v.dims.clone()),
        (1, 10, vec![4])
    );
    assert_eq!(
        f.read_strings("label_b_gse").unwrap(),
        vec!["Bx GSE    ", "By GSE    ", "Bz GSE    ", "Bt        "]
    );
    assert_eq!(f.read_f64("nrv").unwrap(), vec![1.0, 2.0, 3.0, 4.0]);
    for name in ["empty", "empty_nrv"] {
        let v = f.variable(name).unwrap();
        assert_eq!(v.num_records, 0);
        assert!(f.read_values(name).unwrap().is_empty());
    }
    assert_eq!(f.variable("empty").unwrap().shape(), vec![0, 4]);
}

#[test]
fn unaligned_chunks_nested_vxrs_and_determinism() {
    let build = || {
        let opts = WriterOptions {
            checksum: true,
            vxr_entries: 3,
            ..WriterOptions::default()
        };
        let mut w = CdfWriter::new(Cursor::new(Vec::new()), opts).unwrap();
        let t = w
            .add_var(VarSpec::new("Epoch", DataType::TimeTt2000).blocking_factor(7))
            .unwrap();
        let b = w
            .add_var(
                VarSpec::new("b", DataType::Real4)
                    .dims(&[4])
                    .gzip(6)
                    .blocking_factor(10),
            )
            .unwrap();
        let mut next = 0i64;
        let mut k = 0usize;
        // Chunk sizes unrelated to the blocking factors, including empty chunks.
        for chunk in [1usize, 3, 0, 10, 25, 7, 64, 2, 100, 0, 1, 287] {
            let ts: Vec<i64> = (0..chunk as i64).map(|i| next + i).collect();
            next += chunk as i64;
            w.append_records(t, &ts).unwrap();
            let bs: Vec<f32> = (0..chunk * 4).map(|i| (k + i) as f32).collect();
            k += chunk * 4;
            w.append_records(b, &bs).unwrap();
        }
        assert!(w.append_records(b, &[1.0f32; 3]).is_err(), "partial record");
        assert!(
            w.append_records(b, &[1i64; 4]).is_err(),
            "wrong element type"
        );
        w.finish().unwrap().into_inner()
    };
    let a = build();
    assert_eq!(a, build(), "same input, same bytes");
    let f = CdfFile::from_bytes(a).unwrap();
    f.verify_checksum().unwrap();
    let n = 500;
    assert_eq!(
        f.read_i64("Epoch").unwrap(),
        (0..n as i64).collect::<Vec<_>>()
    );
    assert_eq!(
        f.read_f32("b").unwrap(),
        (0..n * 4).map(|i| i as f32).collect::<Vec<_>>()
    );
    let part: Vec<f32> = f.read_records("b", 123, 77).unwrap();
    assert_eq!(
        part,
        (123 * 4..200 * 4).map(|i| i as f32).collect::<Vec<_>>()
    );
    assert_eq!(f.variable("b").unwrap().blocking_factor, 10);
}

#[test]
fn large_single_append_streams_in_blocks() {
    let mut w = writer(false);
    let b = w
        .add_var(VarSpec::new("b", DataType::Real4).dims(&[4]).gzip(6))
        .unwrap();
    let data: Vec<[f32; 4]> = (0..20_000)
        .map(|i| [i as f32, -(i as f32), 0.5, 1.0])
        .collect();
    w.append_records(b, data.as_flattened()).unwrap();
    let f = CdfFile::from_bytes(w.finish().unwrap().into_inner()).unwrap();
    let v = f.variable("b").unwrap();
    assert_eq!(v.blocking_factor, 4096, "64 KiB blocks as in the MMS files");
    assert_eq!(f.read_f32("b").unwrap(), data.as_flattened());
}

#[test]
fn md5_detects_corruption() {
    let mut w = writer(true);
    let v = w.add_var(VarSpec::new("x", DataType::Real8)).unwrap();
    w.append_records(v, &[1.0f64, 2.0, 3.0]).unwrap();
    let mut bytes = w.finish().unwrap().into_inner();
    let n = bytes.len();
    bytes[n - 20] ^= 0x01; // inside the data, not in the checksum
    let f = CdfFile::from_bytes(bytes).unwrap();
    assert!(matches!(
        f.verify_checksum(),
        Err(CdfError::ChecksumMismatch { .. })
    ));
}

#[test]
fn definitions_freeze_after_first_append() {
    let mut w = writer(false);
    let v = w.add_var(VarSpec::new("x", DataType::Real8)).unwrap();
    assert!(
        w.add_var(VarSpec::new("x", DataType::Real8)).is_err(),
        "duplicate"
    );
    assert!(w
        .add_var(VarSpec::new("c", DataType::Int4).num_elems(2))
        .is_err());
    assert!(w
        .add_var(VarSpec::new("z", DataType::Int4).gzip(0))
        .is_err());
    assert!(w
        .add_var(VarSpec::new(&"n".repeat(257), DataType::Int4))
        .is_err());
    w.append_records(v, &[1.0f64]).unwrap();
    assert!(w.add_var(VarSpec::new("y", DataType::Real8)).is_err());
    assert!(w.global_attr("late", vec![CdfValues::text("x")]).is_err());
    w.finish().unwrap();
}

// ---- reader features that the writer does not produce, by patching a file ----

/// (offset, type, size) of every record, walking the file sequentially.
fn records(b: &[u8]) -> Vec<(usize, i32, usize)> {
    let mut out = Vec::new();
    let mut off = 8;
    while off + 12 <= b.len() {
        let size = i64::from_be_bytes(b[off..off + 8].try_into().unwrap()) as usize;
        let typ = i32::from_be_bytes(b[off + 8..off + 12].try_into().unwrap());
        if size < 12 {
            break;
        }
        out.push((off, typ, size));
        off += size;
    }
    out
}

fn put_i32(b: &mut [u8], at: usize, v: i32) {
    b[at..at + 4].copy_from_slice(&v.to_be_bytes());
}

/// One uncompressed f64 variable "x" with records 0..6 in blocks of 2.
fn six_records() -> Vec<u8> {
    let mut w = writer(false);
    let v = w
        .add_var(
            VarSpec::new("x", DataType::Real8)
                .blocking_factor(2)
                .pad(CdfValues::Real8(vec![-7.0])),
        )
        .unwrap();
    w.append_records(v, &[0.0f64, 1.0, 2.0, 3.0, 4.0, 5.0])
        .unwrap();
    w.finish().unwrap().into_inner()
}

#[test]
fn padded_and_sparse_records() {
    let mut b = six_records();
    let recs = records(&b);
    let vdr = recs.iter().find(|r| r.1 == 8).unwrap().0;
    let vxr = recs.iter().find(|r| r.1 == 6).unwrap().0;
    // Move the third block (records 4,5) to records 6,7: records 4,5 become virtual.
    put_i32(&mut b, vxr + 28 + 8, 6);
    put_i32(&mut b, vxr + 28 + 12 + 8, 7);
    put_i32(&mut b, vdr + 24, 9); // MaxRec 9: records 8,9 are virtual too
    let f = CdfFile::from_bytes(b.clone()).unwrap();
    assert_eq!(f.variable("x").unwrap().sparse, SparseRecords::None);
    assert_eq!(
        f.read_f64("x").unwrap(),
        vec![0.0, 1.0, 2.0, 3.0, -7.0, -7.0, 4.0, 5.0, -7.0, -7.0]
    );
    put_i32(&mut b, vdr + 48, 2); // sparse records: previous
    let f = CdfFile::from_bytes(b.clone()).unwrap();
    assert_eq!(f.variable("x").unwrap().sparse, SparseRecords::Previous);
    assert_eq!(
        f.read_f64("x").unwrap(),
        vec![0.0, 1.0, 2.0, 3.0, 3.0, 3.0, 4.0, 5.0, 5.0, 5.0]
    );
    // A range starting inside a gap still finds the previous physical record.
    assert_eq!(
        f.read_records::<f64>("x", 5, 4).unwrap(),
        vec![3.0, 4.0, 5.0, 5.0]
    );
}

#[test]
fn column_major_is_transposed_on_read() {
    let mut w = writer(false);
    let v = w
        .add_var(VarSpec::new("m", DataType::Int4).dims(&[2, 3]))
        .unwrap();
    w.append_records(v, &(0..12).collect::<Vec<i32>>()).unwrap();
    let mut b = w.finish().unwrap().into_inner();
    // Clear the row-major bit: the same bytes now mean first index fastest.
    let flags = i32::from_be_bytes(b[40..44].try_into().unwrap());
    put_i32(&mut b, 40, flags & !1);
    let f = CdfFile::from_bytes(b).unwrap();
    assert!(!f.info().row_major);
    // Stored (col-major) k = i + 2j  →  row-major element (i, j).
    assert_eq!(
        f.read_i32("m").unwrap(),
        vec![0, 2, 4, 1, 3, 5, 6, 8, 10, 7, 9, 11]
    );
}

#[test]
fn inspect_dumps_everything() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.cdf");
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(&path)
        .unwrap();
    let mut w = CdfWriter::new(file, WriterOptions::default()).unwrap();
    w.global_attr("Project", vec![CdfValues::text("STP")])
        .unwrap();
    let v = w
        .add_var(VarSpec::new("b", DataType::Real4).dims(&[4]).gzip(6))
        .unwrap();
    w.var_attr_own_type(v, "FILLVAL", CdfValues::Real8(vec![-1e31]))
        .unwrap();
    w.append_records(v, &[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
        .unwrap();
    w.finish().unwrap();
    let s = fgmcal::io::cdf::inspect(&path, 1).unwrap();
    for want in [
        "Project[0] (CDF_CHAR) = \"STP\"",
        "b: CDF_REAL4",
        "gzip 6",
        "FILLVAL (CDF_REAL4)",
        "[0] [1.0, 2.0, 3.0, 4.0]",
    ] {
        assert!(s.contains(want), "{want:?} missing from:\n{s}");
    }
    assert!(!s.contains("[1] [5.0"), "only n records");
}
