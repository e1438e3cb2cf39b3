//! `fgmcal plot`: every figure kind rendered from products made from six days of
//! the committed archive decodes as PNG of the documented size, and every panel's
//! plot area holds data: at least `DATA_MIN_FRACTION` of its pixels are data
//! pixels (saturated colours, see `plot::is_data_pixel`), except panels drawn
//! empty on purpose, which hold almost none.

use crate::support;

use fgmcal::l1::Archive;
use fgmcal::pipeline::reprocess::reprocess;
use fgmcal::pipeline::Config;
use fgmcal::plot::{self, Kind, PlotRequest, DATA_MIN_FRACTION};
use std::path::Path;

/// Copy the first `days` L1 days and the prior of the committed archive.
fn subset(dst: &Path, days: usize) {
    let src = support::truth::testdata().join("l1");
    let l1 = src.join("mms1/afg/srvy/l1/2016/07");
    let mut names: Vec<_> = std::fs::read_dir(&l1)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    let out = dst.join("mms1/afg/srvy/l1/2016/07");
    std::fs::create_dir_all(&out).unwrap();
    for n in names.iter().take(days) {
        std::fs::copy(l1.join(n), out.join(n)).unwrap();
    }
    let cal = dst.join("mms1/afg/cal");
    std::fs::create_dir_all(&cal).unwrap();
    let prior = "mms1_afg_prior_cal_v1.0.0.csv";
    std::fs::copy(src.join("mms1/afg/cal").join(prior), cal.join(prior)).unwrap();
}

fn decode(p: &Path) -> (u32, u32, Vec<u8>) {
    let dec = png::Decoder::new(std::fs::File::open(p).unwrap());
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", p.display());
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{}", p.display());
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[test]
fn every_kind_renders_with_data() {
    let t = std::time::Instant::now();
    let tmp = support::tmpdir("plot-figures");
    let l1 = tmp.join("l1");
    subset(&l1, 6);
    let archive = Archive::scan(&l1).unwrap();
    let out = tmp.join("out");
    let mut cfg = Config::default();
    cfg.products.formats = vec![fgmcal::io::dataset::Format::Nc];
    let r = reprocess(&archive, &out, &|_, _| true, &cfg, &|_, _, _| {}).unwrap();
    assert!(r.errors.is_empty(), "{:?}", r.errors);
    println!("products: {:.1} s", t.elapsed().as_secs_f64());
    let png_dir = tmp.join("png");
    let truth = support::truth::testdata();
    let req = PlotRequest {
        products: &out,
        archive: &archive,
        truth: Some(&truth),
        out_dir: &png_dir,
        select: &|_, _| true,
        orbits: None,
        palette: false,
        fast_png: false,
        models: None,
    };
    for kind in Kind::ALL {
        let t = std::time::Instant::now();
        let rep = plot::plot(kind, &req).unwrap();
        assert!(rep.errors.is_empty(), "{kind}: {:?}", rep.errors);
        assert_eq!(rep.figures.len(), 1, "{kind}");
        let f = &rep.figures[0];
        // The refitted model is the one the final table was made from.
        assert!(
            !f.notes.iter().any(|n| n.contains("refitted model")),
            "{kind}: {:?}",
            f.notes
        );
        let (w, h, px) = decode(&f.path);
        assert_eq!((w, h), kind.size(), "{kind}: size");
        assert_eq!((f.width, f.height), kind.size());
        assert!(!f.panels.is_empty(), "{kind}: no panels");
        let mut filled = 0;
        for p in &f.panels {
            let (mut n, mut data) = (0usize, 0usize);
            for y in p.y.clone() {
                for x in p.x.clone() {
                    let i = 3 * (y as usize * w as usize + x as usize);
                    n += 1;
                    data += usize::from(plot::is_data_pixel([px[i], px[i + 1], px[i + 2]]));
                }
            }
            let frac = data as f64 / n.max(1) as f64;
            println!(
                "{kind:12} {:60} {:6.2} % data pixels{}",
                p.label,
                100.0 * frac,
                if p.empty { " (empty on purpose)" } else { "" }
            );
            assert!(n > 10_000, "{kind} {}: plot area of {n} px", p.label);
            if p.empty {
                assert!(frac < 0.001, "{kind} {}: empty panel holds data", p.label);
            } else {
                assert!(
                    frac >= DATA_MIN_FRACTION,
                    "{kind} {}: {:.3} % data pixels, need {:.1} %",
                    p.label,
                    100.0 * frac,
                    100.0 * DATA_MIN_FRACTION
                );
                filled += 1;
            }
        }
        // branches: the one instrument with products fills its two panels, the
        // 14 others are labelled and empty.
        if kind == Kind::Branches {
            assert_eq!((f.panels.len(), filled), (16, 2));
        } else {
            assert_eq!(filled, f.panels.len(), "{kind}");
        }
        println!("{kind}: {:.1} s", t.elapsed().as_secs_f64());
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn orbit_lists_parse() {
    assert_eq!(plot::parse_orbits("480").unwrap(), vec![480]);
    assert_eq!(
        plot::parse_orbits("480-482, 479").unwrap(),
        vec![479, 480, 481, 482]
    );
    for bad in ["", "a", "482-480", "1-"] {
        assert!(plot::parse_orbits(bad).is_err(), "{bad}");
    }
    assert!("week".parse::<Kind>().is_ok() && "weeks".parse::<Kind>().is_err());
}
