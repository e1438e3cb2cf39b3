//! Malformed input gives typed errors, never panics or huge allocations:
//! truncations, byte flips and pointer loops, on a written file and on the
//! real MMS file.
use fgmcal::io::cdf::{
    CdfError, CdfFile, CdfValues, CdfWriter, DataType, ReadLimits, VarSpec, WriterOptions,
};
use std::io::Cursor;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

fn real_bytes() -> Vec<u8> {
    let p = format!(
        "{}/../shared/realdata/mms1_fgm_brst_l2_20151016130524_v4.18.1.cdf",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(p).expect("real file")
}

fn written_bytes() -> Vec<u8> {
    let opts = WriterOptions {
        vxr_entries: 3,
        ..WriterOptions::default()
    };
    let mut w = CdfWriter::new(Cursor::new(Vec::new()), opts).unwrap();
    w.global_attr(
        "Project",
        vec![CdfValues::text("STP"), CdfValues::Real4(vec![1.0])],
    )
    .unwrap();
    let t = w
        .add_var(VarSpec::new("Epoch", DataType::TimeTt2000).blocking_factor(50))
        .unwrap();
    let b = w
        .add_var(
            VarSpec::new("b", DataType::Real4)
                .dims(&[4])
                .gzip(6)
                .blocking_factor(40),
        )
        .unwrap();
    let m = w
        .add_var(VarSpec::new("m", DataType::Int2).dims(&[2, 3]))
        .unwrap();
    let l = w
        .add_var(
            VarSpec::new("label", DataType::Char)
                .num_elems(6)
                .dims(&[4])
                .nrv(),
        )
        .unwrap();
    w.var_attr(b, "DEPEND_0", CdfValues::text("Epoch")).unwrap();
    w.var_attr_own_type(b, "FILLVAL", CdfValues::Real8(vec![-1e31]))
        .unwrap();
    w.var_attr_own_type(t, "FILLVAL", CdfValues::Int8(vec![i64::MIN]))
        .unwrap();
    w.append_records(t, &(0..300i64).collect::<Vec<_>>())
        .unwrap();
    w.append_records(b, &(0..1200).map(|i| i as f32).collect::<Vec<_>>())
        .unwrap();
    w.append_records(m, &(0..600i16).collect::<Vec<_>>())
        .unwrap();
    w.append_strings(l, &["a", "b", "c", "d"]).unwrap();
    w.finish().unwrap().into_inner()
}

/// Small limits so that a flipped record count cannot allocate much.
fn limits() -> ReadLimits {
    ReadLimits {
        max_variable_bytes: 16 << 20,
        max_chain: 100_000,
        max_vxr_depth: 8,
    }
}

/// Opens and reads everything; returns whether it all succeeded. Panics
/// are caught and reported with the mutation that caused them.
fn exercise(bytes: Vec<u8>, what: &str) -> bool {
    let r = catch_unwind(AssertUnwindSafe(|| -> Result<(), CdfError> {
        let f = CdfFile::from_bytes_with_limits(bytes, limits())?;
        let mut all_ok = true;
        for v in f.variables() {
            all_ok &= f.read_values(&v.name).is_ok();
        }
        let _ = f.verify_checksum();
        if all_ok {
            Ok(())
        } else {
            Err(CdfError::NoChecksum)
        }
    }));
    match r {
        Ok(res) => res.is_ok(),
        Err(_) => panic!("panic on {what}"),
    }
}

/// xorshift64*: deterministic mutations without extra dependencies.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// End of the metadata: the first VVR/CVVR/VXR.
fn header_len(b: &[u8]) -> usize {
    let mut off = 8;
    while off + 12 <= b.len() {
        let size = i64::from_be_bytes(b[off..off + 8].try_into().unwrap()) as usize;
        let typ = i32::from_be_bytes(b[off + 8..off + 12].try_into().unwrap());
        if matches!(typ, 6 | 7 | 13) || size < 12 {
            return off;
        }
        off += size;
    }
    b.len()
}

fn fuzz(name: &str, good: &[u8], truncations: usize, flips: usize, seed: u64) {
    let t0 = Instant::now();
    assert!(
        exercise(good.to_vec(), "the intact file"),
        "{name}: intact file must read"
    );
    let hl = header_len(good);
    let mut rng = Rng(seed);
    let mut failures = 0;
    // Truncations: every byte of the first 1 KiB, then spread over the file.
    let mut cuts: Vec<usize> = (0..good.len().min(1024)).collect();
    for _ in 0..truncations {
        cuts.push(rng.below(good.len()));
    }
    for &cut in &cuts {
        if !exercise(good[..cut].to_vec(), &format!("{name} truncated at {cut}")) {
            failures += 1;
        }
    }
    // Flips: mostly in the metadata, some anywhere (data, VXRs, checksum).
    for i in 0..flips {
        let mut b = good.to_vec();
        let n = 1 + rng.below(4);
        let mut desc = Vec::new();
        for _ in 0..n {
            let at = if i % 4 == 3 {
                rng.below(b.len())
            } else {
                rng.below(hl)
            };
            let x = (rng.next() & 0xff) as u8 | 1;
            b[at] ^= x;
            desc.push(format!("{at}^{x:#04x}"));
        }
        exercise(b, &format!("{name} flipped {}", desc.join(",")));
    }
    eprintln!(
        "{name}: {} truncations ({failures} rejected), {flips} flip sets, {:.2?}",
        cuts.len(),
        t0.elapsed()
    );
}

#[test]
fn written_file_truncations_and_flips() {
    let good = written_bytes();
    fuzz("written", &good, 1000, 3000, 0x9E37_79B9_7F4A_7C15);
}

#[test]
fn real_file_truncations_and_flips() {
    let good = real_bytes();
    fuzz("real", &good, 120, 450, 0xD1B5_4A32_D192_ED03);
}

fn put_i64(b: &mut [u8], at: usize, v: i64) {
    b[at..at + 8].copy_from_slice(&v.to_be_bytes());
}
fn get_i64(b: &[u8], at: usize) -> i64 {
    i64::from_be_bytes(b[at..at + 8].try_into().unwrap())
}

#[test]
fn pointer_loops_are_detected() {
    let good = written_bytes();
    let gdr = get_i64(&good, 20) as usize;
    let zvdr = get_i64(&good, gdr + 20) as usize;
    let adr = get_i64(&good, gdr + 28) as usize;
    let cases: Vec<(&str, usize, i64)> = vec![
        ("VDR next → itself", zvdr + 12, zvdr as i64),
        ("ADR next → itself", adr + 12, adr as i64),
        (
            "AEDR next → ADR's first entry",
            get_i64(&good, adr + 20) as usize + 12,
            get_i64(&good, adr + 20),
        ),
        ("GDR zVDR head → GDR", gdr + 20, gdr as i64),
    ];
    for (what, at, to) in cases {
        let mut b = good.clone();
        put_i64(&mut b, at, to);
        match CdfFile::from_bytes(b) {
            Err(CdfError::ChainLoop(_)) | Err(CdfError::Malformed { .. }) => {}
            Err(e) => panic!("{what}: unexpected error {e}"),
            Ok(_) => panic!("{what}: accepted"),
        }
    }
    // VXR next → itself: metadata opens, reading the variable fails.
    let mut b = good.clone();
    let vxr = get_i64(&good, zvdr + 28) as usize;
    put_i64(&mut b, vxr + 12, vxr as i64);
    let f = CdfFile::from_bytes(b).unwrap();
    assert!(matches!(
        f.read_values("Epoch"),
        Err(CdfError::ChainLoop("VXR"))
    ));
    // VXR entry → its own VXR (nesting loop).
    let mut b = good.clone();
    let n = i32::from_be_bytes(good[vxr + 20..vxr + 24].try_into().unwrap()) as usize;
    put_i64(&mut b, vxr + 28 + 8 * n, vxr as i64);
    let f = CdfFile::from_bytes(b).unwrap();
    assert!(f.read_values("Epoch").is_err());
}

#[test]
fn absurd_sizes_are_refused_before_allocating() {
    let good = written_bytes();
    let gdr = get_i64(&good, 20) as usize;
    let zvdr = get_i64(&good, gdr + 20) as usize;
    // MaxRec 2^31-1 of a TT2000 variable: 16 GiB decoded, over the limit.
    let mut b = good.clone();
    b[zvdr + 24..zvdr + 28].copy_from_slice(&i32::MAX.to_be_bytes());
    let f = CdfFile::from_bytes_with_limits(b, limits()).unwrap();
    assert!(matches!(
        f.read_values("Epoch"),
        Err(CdfError::LimitExceeded(_))
    ));
    // A record size beyond the file.
    let mut b = good.clone();
    put_i64(&mut b, zvdr, i64::MAX);
    assert!(CdfFile::from_bytes(b).is_err());
    // Not a CDF / empty / CDF v2.
    assert!(matches!(
        CdfFile::from_bytes(vec![]),
        Err(CdfError::NotCdf(..))
    ));
    assert!(matches!(
        CdfFile::from_bytes(b"hello world!".to_vec()),
        Err(CdfError::NotCdf(..))
    ));
    // A CDF 3 file whose magic number says CDF 2.6: read with 4-byte offsets,
    // its CDR is inconsistent (an error, not a panic or wrong values).
    let mut v2 = good.clone();
    v2[..4].copy_from_slice(&0xCDF2_6002u32.to_be_bytes());
    assert!(matches!(
        CdfFile::from_bytes(v2),
        Err(CdfError::Malformed { .. })
    ));
}
