//! The column batch of L1 (arrow-style: columns under one schema, `schemas/l1.json`).
//! A daily file ([`L1Day`](super::L1Day)) and a stretch across days
//! ([`L1Span`](super::L1Span)) hold one each and dereference to it, so
//! `day.epoch` and `span.epoch` name the same column.

use super::decoded::{Cols, Values};
use crate::io::nc::Column;
use crate::schema::{self, FileSchema};

/// The series of L1: the field on `time`, hk, sun pulses and state on their own times.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct L1Columns {
    /// TT2000 ns of each sample.
    pub epoch: Vec<i64>,
    /// Raw field in the 1-2-3 sensor frame, nT; `B123_FILL` marks an invalid sample.
    pub b_123: Vec<[f32; 3]>,
    /// 0 low, 1 high field range.
    pub range: Vec<u8>,
    pub hk_epoch: Vec<i64>,
    pub temp_sensor: Vec<f32>,
    pub temp_electronics: Vec<f32>,
    pub sun_epoch: Vec<i64>,
    pub state_epoch: Vec<i64>,
    pub pos_gse: Vec<[f64; 3]>,
    pub spin_axis_gse: Vec<[f64; 3]>,
}

impl L1Columns {
    /// The schema that names and types the columns.
    pub fn schema() -> &'static FileSchema {
        schema::l1()
    }

    /// The column of a schema variable, flattened row-major.
    pub fn column(&self, name: &str) -> Option<Column<'_>> {
        Some(match name {
            "epoch" => Column::I64(&self.epoch),
            "b_123" => Column::F32(self.b_123.as_flattened()),
            "range" => Column::U8(&self.range),
            "hk_epoch" => Column::I64(&self.hk_epoch),
            "temp_sensor" => Column::F32(&self.temp_sensor),
            "temp_electronics" => Column::F32(&self.temp_electronics),
            "sun_epoch" => Column::I64(&self.sun_epoch),
            "state_epoch" => Column::I64(&self.state_epoch),
            "pos_gse" => Column::F64(self.pos_gse.as_flattened()),
            "spin_axis_gse" => Column::F64(self.spin_axis_gse.as_flattened()),
            _ => return None,
        })
    }

    /// The columns a container reader decoded, by schema name (a missing or
    /// mistyped one is empty: the reader has reported it).
    pub(super) fn from_decoded(cols: &mut Cols) -> L1Columns {
        let mut i64s = |k: &str| match cols.remove(k) {
            Some(Values::I64(v)) => v,
            _ => Vec::new(),
        };
        let (epoch, hk_epoch, sun_epoch, state_epoch) = (
            i64s("epoch"),
            i64s("hk_epoch"),
            i64s("sun_epoch"),
            i64s("state_epoch"),
        );
        let mut f32s = |k: &str| match cols.remove(k) {
            Some(Values::F32(v)) => v,
            _ => Vec::new(),
        };
        let (b_123, temp_sensor, temp_electronics) =
            (f32s("b_123"), f32s("temp_sensor"), f32s("temp_electronics"));
        let mut f64s = |k: &str| match cols.remove(k) {
            Some(Values::F64(v)) => v,
            _ => Vec::new(),
        };
        let (pos_gse, spin_axis_gse) = (f64s("pos_gse"), f64s("spin_axis_gse"));
        let range = match cols.remove("range") {
            Some(Values::U8(v)) => v,
            _ => Vec::new(),
        };
        L1Columns {
            epoch,
            b_123: triples(&b_123),
            range,
            hk_epoch,
            temp_sensor,
            temp_electronics,
            sun_epoch,
            state_epoch,
            pos_gse: triples(&pos_gse),
            spin_axis_gse: triples(&spin_axis_gse),
        }
    }
}

/// Row-major triples of a flattened `[n, 3]` column.
pub(super) fn triples<T: Copy>(v: &[T]) -> Vec<[T; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}
