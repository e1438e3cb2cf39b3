//! One interval's result: what the offsets stage hands to the methods downstream
//! (the orbit means of `prelim`, the temperature model) and to the offsets product.

/// One interval's offsets, with what a method needs to choose and weight it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct IntervalRow {
    pub t_center: i64,
    pub t_start: i64,
    pub t_end: i64,
    pub o: [f64; 2],
    pub sigma: [f64; 2],
    pub good: bool,
    /// 0 none; the codes are in `products::dynoff::OrbitOffsets::reason_codes`.
    pub reason: u8,
    pub temp_sensor: f64,
    pub dtemp_dt: f64,
    pub orbit: i64,
    pub roi: bool,
    pub range: u8,
    pub n_samples: u32,
    pub n_spins: u32,
    /// The spin harmonics of the other parameters, measured with the prior
    /// (docs/spin-harmonics.md); None where the interval supports no estimate.
    pub harmonics: Option<super::SpinHarmonics>,
}
