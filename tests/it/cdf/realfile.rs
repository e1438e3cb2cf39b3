//! Reads the real MMS FGM burst file and checks values read earlier with cdflib.
use fgmcal::io::cdf::{CdfFile, CdfValues, Compression, DataType};

fn real_path() -> String {
    format!(
        "{}/../shared/realdata/mms1_fgm_brst_l2_20151016130524_v4.18.1.cdf",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn real_file_values() {
    let f = CdfFile::open(real_path()).expect("open real file");
    assert_eq!(f.info().version, (3, 6, 0));
    assert!(!f.info().row_major);
    assert!(f.info().md5);
    f.verify_checksum().expect("MD5 of the real file");

    let epoch = f.read_i64("Epoch").unwrap();
    assert_eq!(epoch.len(), 17792);
    assert_eq!(epoch[0], 498272793048243059);
    assert_eq!(epoch[17791], 498272932042255610);
    let ev = f.variable("Epoch").unwrap();
    assert_eq!(ev.data_type, DataType::TimeTt2000);
    assert_eq!(ev.num_records, 17792);

    let v = f.variable("mms1_fgm_b_gse_brst_l2").unwrap();
    assert_eq!(v.shape(), vec![17792, 4]);
    assert_eq!(v.compression, Compression::Gzip(6));
    assert_eq!(v.blocking_factor, 4096);
    let gse = f.read_f32("mms1_fgm_b_gse_brst_l2").unwrap();
    assert_eq!(gse.len(), 17792 * 4);
    assert_eq!(&gse[..4], &[12.059261f32, -0.50258404, 37.09482, 39.009026]);
    assert_eq!(
        &gse[gse.len() - 4..],
        &[-4.774212f32, 8.785105, -21.181622, 23.4229]
    );

    let dmpa = f.read_f32("mms1_fgm_b_dmpa_brst_l2").unwrap();
    assert_eq!(&dmpa[..4], &[9.81306f32, -1.6568447, 37.7182, 39.009026]);

    let stemp = f.read_f32("mms1_fgm_stemp_brst_l2").unwrap();
    assert_eq!(stemp[0], -10.608034f32);
    assert_eq!(
        f.variable("mms1_fgm_stemp_brst_l2").unwrap().data_type,
        DataType::Float
    );

    // NRV label variable: CDF_CHAR, dims [4], NumElems 10.
    let lab = f.variable("label_b_gse").unwrap();
    assert!(!lab.record_vary);
    assert_eq!(lab.num_elems, 10);
    assert_eq!(lab.dims, vec![4]);
    assert_eq!(
        f.read_strings("label_b_gse").unwrap(),
        vec!["Bx GSE    ", "By GSE    ", "Bz GSE    ", "Bt        "]
    );

    // Attributes keep their CDF types.
    let fill = f.var_attr("mms1_fgm_b_gse_brst_l2", "FILLVAL").unwrap();
    assert_eq!(fill.data_type(), DataType::Real4);
    let fill = f.var_attr("Epoch", "FILLVAL").unwrap();
    assert_eq!(fill, &CdfValues::TimeTt2000(vec![i64::MIN]));
    let proj = f.global_attr("Project").unwrap();
    assert_eq!(
        proj.entries[0].1.as_text().unwrap(),
        "STP>Solar-Terrestrial Physics"
    );
    assert_eq!(f.global_attr("TEXT").unwrap().entries.len(), 2);

    // Every variable decodes, and chunked reads agree with whole reads.
    for v in f.variables() {
        let all = f.read_values(&v.name).unwrap();
        assert_eq!(
            all.len(),
            v.num_records as usize * v.values_per_record() * v.num_elems
        );
    }
    let part: Vec<f32> = f.read_records("mms1_fgm_b_gse_brst_l2", 4000, 200).unwrap();
    assert_eq!(&part[..], &gse[4000 * 4..4200 * 4]);
}
