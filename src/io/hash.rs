//! The one SHA-256 helper: every hash the project records (inputs, tables, rows
//! sections, parameters) is lower-case hex of SHA-256.

use sha2::{Digest, Sha256};

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}
