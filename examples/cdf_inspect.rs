//! Prints `inspect()` of a CDF: `cdf_inspect FILE [records]`.
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: cdf_inspect FILE [records]");
        std::process::exit(2);
    };
    let n = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    match fgmcal::io::cdf::inspect(path, n) {
        Ok(s) => print!("{s}"),
        Err(e) => {
            eprintln!("cdf_inspect: {e}");
            std::process::exit(1);
        }
    }
}
