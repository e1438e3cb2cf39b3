//! Deterministic random streams: the seed is the ChaCha key, and every independent
//! quantity draws from its own ChaCha stream, numbered by a hash of stable ids
//! (what, spacecraft, instrument, day, chunk …). No stream is shared between threads,
//! so the output does not depend on scheduling.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Stream tags (stable: changing one changes the simulated data).
pub mod tag {
    pub const INSTRUMENT: u64 = 1;
    pub const ATTITUDE: u64 = 2;
    pub const FLUCT: u64 = 3;
    pub const ACTIVE: u64 = 4;
    pub const GAPS: u64 = 5;
    pub const FILL: u64 = 6;
    pub const NOISE: u64 = 7;
    pub const HK: u64 = 8;
    pub const PERIGEE_JUMP: u64 = 9;
    pub const MANOEUVRE: u64 = 10;
    pub const FIELD: u64 = 11;
    // Hard realism (new streams, so the default run is unchanged).
    pub const PRIOR_ERR: u64 = 12;
    pub const PULSE: u64 = 13;
    pub const ALBEDO: u64 = 14;
    pub const WAVES: u64 = 15;
    pub const PARAM_DRIFT: u64 = 16;
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The generator of stream `ids` under `seed`.
pub fn stream(seed: u64, ids: &[u64]) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    let mut s = seed;
    for chunk in key.chunks_exact_mut(8) {
        s = splitmix(s);
        chunk.copy_from_slice(&s.to_le_bytes());
    }
    let mut h = 0x51_7C_C1_B7_27_22_0A_95u64;
    for &id in ids {
        h = splitmix(h ^ id);
    }
    let mut r = ChaCha8Rng::from_seed(key);
    r.set_stream(h);
    r
}

/// Uniform in [a, b).
pub fn uniform(r: &mut ChaCha8Rng, a: f64, b: f64) -> f64 {
    a + (b - a) * r.gen::<f64>()
}

/// ±1 with equal probability.
pub fn sign(r: &mut ChaCha8Rng) -> f64 {
    if r.gen::<bool>() {
        1.0
    } else {
        -1.0
    }
}

/// Log-uniform in [a, b).
pub fn log_uniform(r: &mut ChaCha8Rng, a: f64, b: f64) -> f64 {
    (a.ln() + (b.ln() - a.ln()) * r.gen::<f64>()).exp()
}
