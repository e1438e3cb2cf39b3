//! CDF data types and typed value containers.
use super::error::CdfError;
use serde::{Deserialize, Serialize};

/// CDF data types (codes from the CDF Internal Format Description).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DataType {
    Int1,
    Int2,
    Int4,
    Int8,
    Uint1,
    Uint2,
    Uint4,
    Real4,
    Real8,
    Epoch,
    Epoch16,
    TimeTt2000,
    Byte,
    Float,
    Double,
    Char,
    Uchar,
}

impl DataType {
    pub const ALL: [DataType; 17] = [
        DataType::Int1,
        DataType::Int2,
        DataType::Int4,
        DataType::Int8,
        DataType::Uint1,
        DataType::Uint2,
        DataType::Uint4,
        DataType::Real4,
        DataType::Real8,
        DataType::Epoch,
        DataType::Epoch16,
        DataType::TimeTt2000,
        DataType::Byte,
        DataType::Float,
        DataType::Double,
        DataType::Char,
        DataType::Uchar,
    ];

    /// The on-disk type code.
    pub fn code(self) -> i32 {
        match self {
            DataType::Int1 => 1,
            DataType::Int2 => 2,
            DataType::Int4 => 4,
            DataType::Int8 => 8,
            DataType::Uint1 => 11,
            DataType::Uint2 => 12,
            DataType::Uint4 => 14,
            DataType::Real4 => 21,
            DataType::Real8 => 22,
            DataType::Epoch => 31,
            DataType::Epoch16 => 32,
            DataType::TimeTt2000 => 33,
            DataType::Byte => 41,
            DataType::Float => 44,
            DataType::Double => 45,
            DataType::Char => 51,
            DataType::Uchar => 52,
        }
    }

    pub fn from_code(code: i32) -> Option<DataType> {
        DataType::ALL.iter().copied().find(|t| t.code() == code)
    }

    /// Bytes of one element.
    pub fn size(self) -> usize {
        match self {
            DataType::Int1
            | DataType::Uint1
            | DataType::Byte
            | DataType::Char
            | DataType::Uchar => 1,
            DataType::Int2 | DataType::Uint2 => 2,
            DataType::Int4 | DataType::Uint4 | DataType::Real4 | DataType::Float => 4,
            DataType::Int8
            | DataType::Real8
            | DataType::Epoch
            | DataType::TimeTt2000
            | DataType::Double => 8,
            DataType::Epoch16 => 16,
        }
    }

    /// The CDF library name, e.g. `CDF_REAL4`.
    pub fn name(self) -> &'static str {
        match self {
            DataType::Int1 => "CDF_INT1",
            DataType::Int2 => "CDF_INT2",
            DataType::Int4 => "CDF_INT4",
            DataType::Int8 => "CDF_INT8",
            DataType::Uint1 => "CDF_UINT1",
            DataType::Uint2 => "CDF_UINT2",
            DataType::Uint4 => "CDF_UINT4",
            DataType::Real4 => "CDF_REAL4",
            DataType::Real8 => "CDF_REAL8",
            DataType::Epoch => "CDF_EPOCH",
            DataType::Epoch16 => "CDF_EPOCH16",
            DataType::TimeTt2000 => "CDF_TIME_TT2000",
            DataType::Byte => "CDF_BYTE",
            DataType::Float => "CDF_FLOAT",
            DataType::Double => "CDF_DOUBLE",
            DataType::Char => "CDF_CHAR",
            DataType::Uchar => "CDF_UCHAR",
        }
    }

    /// The type of a CDF library name, e.g. `CDF_REAL4`.
    pub fn from_name(name: &str) -> Option<DataType> {
        DataType::ALL.iter().copied().find(|t| t.name() == name)
    }

    pub fn is_char(self) -> bool {
        matches!(self, DataType::Char | DataType::Uchar)
    }
}

impl std::fmt::Display for DataType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Typed values; the variant is the CDF type. For `Char`/`Uchar` the vector
/// holds raw bytes (`num_elems` bytes per string).
#[derive(Clone, Debug, PartialEq)]
pub enum CdfValues {
    Int1(Vec<i8>),
    Int2(Vec<i16>),
    Int4(Vec<i32>),
    Int8(Vec<i64>),
    Uint1(Vec<u8>),
    Uint2(Vec<u16>),
    Uint4(Vec<u32>),
    Real4(Vec<f32>),
    Real8(Vec<f64>),
    Epoch(Vec<f64>),
    Epoch16(Vec<[f64; 2]>),
    TimeTt2000(Vec<i64>),
    Byte(Vec<i8>),
    Float(Vec<f32>),
    Double(Vec<f64>),
    Char(Vec<u8>),
    Uchar(Vec<u8>),
}

macro_rules! dispatch {
    ($v:expr, $x:ident => $body:expr) => {
        match $v {
            CdfValues::Int1($x) => $body,
            CdfValues::Int2($x) => $body,
            CdfValues::Int4($x) => $body,
            CdfValues::Int8($x) => $body,
            CdfValues::Uint1($x) => $body,
            CdfValues::Uint2($x) => $body,
            CdfValues::Uint4($x) => $body,
            CdfValues::Real4($x) => $body,
            CdfValues::Real8($x) => $body,
            CdfValues::Epoch($x) => $body,
            CdfValues::Epoch16($x) => $body,
            CdfValues::TimeTt2000($x) => $body,
            CdfValues::Byte($x) => $body,
            CdfValues::Float($x) => $body,
            CdfValues::Double($x) => $body,
            CdfValues::Char($x) => $body,
            CdfValues::Uchar($x) => $body,
        }
    };
}

impl CdfValues {
    pub fn data_type(&self) -> DataType {
        match self {
            CdfValues::Int1(_) => DataType::Int1,
            CdfValues::Int2(_) => DataType::Int2,
            CdfValues::Int4(_) => DataType::Int4,
            CdfValues::Int8(_) => DataType::Int8,
            CdfValues::Uint1(_) => DataType::Uint1,
            CdfValues::Uint2(_) => DataType::Uint2,
            CdfValues::Uint4(_) => DataType::Uint4,
            CdfValues::Real4(_) => DataType::Real4,
            CdfValues::Real8(_) => DataType::Real8,
            CdfValues::Epoch(_) => DataType::Epoch,
            CdfValues::Epoch16(_) => DataType::Epoch16,
            CdfValues::TimeTt2000(_) => DataType::TimeTt2000,
            CdfValues::Byte(_) => DataType::Byte,
            CdfValues::Float(_) => DataType::Float,
            CdfValues::Double(_) => DataType::Double,
            CdfValues::Char(_) => DataType::Char,
            CdfValues::Uchar(_) => DataType::Uchar,
        }
    }

    /// Number of elements (bytes for character types).
    pub fn len(&self) -> usize {
        dispatch!(self, v => v.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A `CDF_CHAR` value from a string.
    pub fn text(s: &str) -> CdfValues {
        CdfValues::Char(s.as_bytes().to_vec())
    }

    /// Character data as a string (lossy UTF-8, trailing NULs removed).
    pub fn as_text(&self) -> Option<String> {
        match self {
            CdfValues::Char(b) | CdfValues::Uchar(b) => {
                let end = b.iter().rposition(|&c| c != 0).map_or(0, |i| i + 1);
                Some(String::from_utf8_lossy(&b[..end]).into_owned())
            }
            _ => None,
        }
    }

    /// Appends the little-endian encoding of all elements.
    pub fn encode_le(&self, out: &mut Vec<u8>) {
        dispatch!(self, v => CdfElem::encode_slice(v, out))
    }

    /// An empty container of the given type.
    pub fn empty(dt: DataType) -> CdfValues {
        CdfValues::from_bytes_le(dt, &[])
    }

    /// Decodes little-endian bytes (length must be a multiple of the type size;
    /// a trailing partial element is ignored).
    pub fn from_bytes_le(dt: DataType, b: &[u8]) -> CdfValues {
        decode_values(dt, b, false)
    }

    /// The CDF library's default pad value for one element of `dt`.
    pub fn default_pad(dt: DataType, num_elems: usize) -> CdfValues {
        match dt {
            DataType::Int1 => CdfValues::Int1(vec![-127]),
            DataType::Byte => CdfValues::Byte(vec![-127]),
            DataType::Int2 => CdfValues::Int2(vec![-32767]),
            DataType::Int4 => CdfValues::Int4(vec![-2147483647]),
            DataType::Int8 => CdfValues::Int8(vec![-9223372036854775807]),
            DataType::TimeTt2000 => CdfValues::TimeTt2000(vec![-9223372036854775807]),
            DataType::Uint1 => CdfValues::Uint1(vec![254]),
            DataType::Uint2 => CdfValues::Uint2(vec![65534]),
            DataType::Uint4 => CdfValues::Uint4(vec![4294967294]),
            DataType::Real4 => CdfValues::Real4(vec![-1.0e30]),
            DataType::Float => CdfValues::Float(vec![-1.0e30]),
            DataType::Real8 => CdfValues::Real8(vec![-1.0e30]),
            DataType::Double => CdfValues::Double(vec![-1.0e30]),
            DataType::Epoch => CdfValues::Epoch(vec![0.0]),
            DataType::Epoch16 => CdfValues::Epoch16(vec![[0.0, 0.0]]),
            DataType::Char => CdfValues::Char(vec![b' '; num_elems.max(1)]),
            DataType::Uchar => CdfValues::Uchar(vec![b' '; num_elems.max(1)]),
        }
    }

    /// Converts numeric values to another numeric CDF type. Integer targets
    /// require exact values; float targets round. Used to write FILLVAL,
    /// VALIDMIN, VALIDMAX in the variable's own type.
    pub fn convert_to(&self, dt: DataType) -> Result<CdfValues, CdfError> {
        if self.data_type() == dt {
            return Ok(self.clone());
        }
        if let (CdfValues::Char(b) | CdfValues::Uchar(b), DataType::Char) = (self, dt) {
            return Ok(CdfValues::Char(b.clone()));
        }
        if let (CdfValues::Char(b) | CdfValues::Uchar(b), DataType::Uchar) = (self, dt) {
            return Ok(CdfValues::Uchar(b.clone()));
        }
        if self.data_type().is_char() || dt.is_char() {
            return Err(CdfError::Usage(format!(
                "cannot convert {} to {}",
                self.data_type(),
                dt
            )));
        }
        if matches!(self.data_type(), DataType::Epoch16) || dt == DataType::Epoch16 {
            return Err(CdfError::Usage(
                "CDF_EPOCH16 converts to nothing else".into(),
            ));
        }
        let nums: Vec<Num> = match self {
            CdfValues::Int1(v) | CdfValues::Byte(v) => {
                v.iter().map(|&x| Num::I(x as i128)).collect()
            }
            CdfValues::Int2(v) => v.iter().map(|&x| Num::I(x as i128)).collect(),
            CdfValues::Int4(v) => v.iter().map(|&x| Num::I(x as i128)).collect(),
            CdfValues::Int8(v) | CdfValues::TimeTt2000(v) => {
                v.iter().map(|&x| Num::I(x as i128)).collect()
            }
            CdfValues::Uint1(v) => v.iter().map(|&x| Num::I(x as i128)).collect(),
            CdfValues::Uint2(v) => v.iter().map(|&x| Num::I(x as i128)).collect(),
            CdfValues::Uint4(v) => v.iter().map(|&x| Num::I(x as i128)).collect(),
            CdfValues::Real4(v) | CdfValues::Float(v) => {
                v.iter().map(|&x| Num::F(x as f64)).collect()
            }
            CdfValues::Real8(v) | CdfValues::Double(v) | CdfValues::Epoch(v) => {
                v.iter().map(|&x| Num::F(x)).collect()
            }
            _ => Vec::new(),
        };
        let floats = || -> Vec<f64> {
            nums.iter()
                .map(|n| match *n {
                    Num::I(i) => i as f64,
                    Num::F(f) => f,
                })
                .collect()
        };
        Ok(match dt {
            DataType::Int1 => CdfValues::Int1(exact_ints(&nums, dt)?),
            DataType::Byte => CdfValues::Byte(exact_ints(&nums, dt)?),
            DataType::Int2 => CdfValues::Int2(exact_ints(&nums, dt)?),
            DataType::Int4 => CdfValues::Int4(exact_ints(&nums, dt)?),
            DataType::Int8 => CdfValues::Int8(exact_ints(&nums, dt)?),
            DataType::TimeTt2000 => CdfValues::TimeTt2000(exact_ints(&nums, dt)?),
            DataType::Uint1 => CdfValues::Uint1(exact_ints(&nums, dt)?),
            DataType::Uint2 => CdfValues::Uint2(exact_ints(&nums, dt)?),
            DataType::Uint4 => CdfValues::Uint4(exact_ints(&nums, dt)?),
            DataType::Real4 => CdfValues::Real4(floats().into_iter().map(|f| f as f32).collect()),
            DataType::Float => CdfValues::Float(floats().into_iter().map(|f| f as f32).collect()),
            DataType::Real8 => CdfValues::Real8(floats()),
            DataType::Double => CdfValues::Double(floats()),
            DataType::Epoch => CdfValues::Epoch(floats()),
            // Excluded above; an error rather than a panic keeps this total.
            DataType::Epoch16 | DataType::Char | DataType::Uchar => {
                return Err(CdfError::Usage(format!("cannot convert to {dt}")))
            }
        })
    }

    /// Elements `[start, end)` as a new container.
    pub fn slice(&self, start: usize, end: usize) -> CdfValues {
        let mut out = CdfValues::empty(self.data_type());
        let end = end.min(self.len());
        let start = start.min(end);
        match (&mut out, self) {
            (CdfValues::Int1(o), CdfValues::Int1(v)) | (CdfValues::Byte(o), CdfValues::Byte(v)) => {
                o.extend_from_slice(&v[start..end])
            }
            (CdfValues::Int2(o), CdfValues::Int2(v)) => o.extend_from_slice(&v[start..end]),
            (CdfValues::Int4(o), CdfValues::Int4(v)) => o.extend_from_slice(&v[start..end]),
            (CdfValues::Int8(o), CdfValues::Int8(v))
            | (CdfValues::TimeTt2000(o), CdfValues::TimeTt2000(v)) => {
                o.extend_from_slice(&v[start..end])
            }
            (CdfValues::Uint1(o), CdfValues::Uint1(v))
            | (CdfValues::Char(o), CdfValues::Char(v))
            | (CdfValues::Uchar(o), CdfValues::Uchar(v)) => o.extend_from_slice(&v[start..end]),
            (CdfValues::Uint2(o), CdfValues::Uint2(v)) => o.extend_from_slice(&v[start..end]),
            (CdfValues::Uint4(o), CdfValues::Uint4(v)) => o.extend_from_slice(&v[start..end]),
            (CdfValues::Real4(o), CdfValues::Real4(v))
            | (CdfValues::Float(o), CdfValues::Float(v)) => o.extend_from_slice(&v[start..end]),
            (CdfValues::Real8(o), CdfValues::Real8(v))
            | (CdfValues::Double(o), CdfValues::Double(v))
            | (CdfValues::Epoch(o), CdfValues::Epoch(v)) => o.extend_from_slice(&v[start..end]),
            (CdfValues::Epoch16(o), CdfValues::Epoch16(v)) => o.extend_from_slice(&v[start..end]),
            _ => {}
        }
        out
    }

    /// One element formatted for humans.
    pub fn format_elem(&self, i: usize) -> String {
        match self {
            CdfValues::Int1(v) | CdfValues::Byte(v) => v.get(i).map(|x| x.to_string()),
            CdfValues::Int2(v) => v.get(i).map(|x| x.to_string()),
            CdfValues::Int4(v) => v.get(i).map(|x| x.to_string()),
            CdfValues::Int8(v) | CdfValues::TimeTt2000(v) => v.get(i).map(|x| x.to_string()),
            CdfValues::Uint1(v) => v.get(i).map(|x| x.to_string()),
            CdfValues::Uint2(v) => v.get(i).map(|x| x.to_string()),
            CdfValues::Uint4(v) => v.get(i).map(|x| x.to_string()),
            CdfValues::Real4(v) | CdfValues::Float(v) => v.get(i).map(|x| format!("{x:?}")),
            CdfValues::Real8(v) | CdfValues::Double(v) | CdfValues::Epoch(v) => {
                v.get(i).map(|x| format!("{x:?}"))
            }
            CdfValues::Epoch16(v) => v.get(i).map(|x| format!("({:?}, {:?})", x[0], x[1])),
            CdfValues::Char(v) | CdfValues::Uchar(v) => v.get(i).map(|x| (*x as char).to_string()),
        }
        .unwrap_or_default()
    }

    /// All values formatted for humans (strings quoted).
    pub fn format_all(&self, max: usize) -> String {
        if let Some(s) = self.as_text() {
            return format!("{s:?}");
        }
        let n = self.len();
        let mut parts: Vec<String> = (0..n.min(max)).map(|i| self.format_elem(i)).collect();
        if n > max {
            parts.push(format!("... ({n} values)"));
        }
        if n == 1 {
            parts.remove(0)
        } else {
            format!("[{}]", parts.join(", "))
        }
    }
}

enum Num {
    I(i128),
    F(f64),
}

/// `nums` as integers of `T` (the element type of `dt`): each exactly integral and
/// in range, else an error.
fn exact_ints<T: TryFrom<i128>>(nums: &[Num], dt: DataType) -> Result<Vec<T>, CdfError> {
    nums.iter()
        .map(|n| {
            let i = match *n {
                Num::I(i) => i,
                Num::F(f) if f.fract() == 0.0 && f.is_finite() && f.abs() < 1.8e19 => f as i128,
                Num::F(f) => return Err(CdfError::Usage(format!("{f} is not exactly a {dt}"))),
            };
            T::try_from(i).map_err(|_| CdfError::Usage(format!("{i} does not fit in {dt}")))
        })
        .collect()
}

impl From<&str> for CdfValues {
    fn from(s: &str) -> Self {
        CdfValues::text(s)
    }
}

mod sealed {
    pub trait Sealed {}
}

/// A Rust element type that stores one CDF element.
pub trait CdfElem: Copy + sealed::Sealed + 'static {
    const SIZE: usize;
    /// The Rust type name for errors.
    const RUST_NAME: &'static str;
    /// Whether values of CDF type `dt` are stored as this Rust type.
    fn accepts(dt: DataType) -> bool;
    fn put_le(self, out: &mut Vec<u8>);
    /// Decodes one element from exactly `SIZE` bytes.
    fn get(b: &[u8], big_endian: bool) -> Self;
    /// Wraps a vector into the `CdfValues` variant for `dt` (`dt` must be accepted).
    fn wrap(v: Vec<Self>, dt: DataType) -> CdfValues;
    /// Borrows the elements if the container holds this Rust type.
    fn view(v: &CdfValues) -> Option<&[Self]>;
    fn encode_slice(v: &[Self], out: &mut Vec<u8>) {
        out.reserve(v.len() * Self::SIZE);
        for &x in v {
            x.put_le(out);
        }
    }
}

macro_rules! elem {
    ($t:ty, $n:expr, [$($dt:ident),*]) => {
        impl sealed::Sealed for $t {}
        impl CdfElem for $t {
            const SIZE: usize = $n;
            const RUST_NAME: &'static str = stringify!($t);
            fn accepts(dt: DataType) -> bool {
                matches!(dt, $(DataType::$dt)|*)
            }
            fn put_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get(b: &[u8], big_endian: bool) -> Self {
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big_endian { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }
            }
            fn wrap(v: Vec<Self>, dt: DataType) -> CdfValues {
                match dt {
                    $(DataType::$dt => CdfValues::$dt(v),)*
                    _ => CdfValues::empty(dt),
                }
            }
            fn view(v: &CdfValues) -> Option<&[Self]> {
                match v {
                    $(CdfValues::$dt(x) => Some(x),)*
                    _ => None,
                }
            }
        }
    };
}
elem!(i8, 1, [Int1, Byte]);
elem!(i16, 2, [Int2]);
elem!(i32, 4, [Int4]);
elem!(i64, 8, [Int8, TimeTt2000]);
elem!(u8, 1, [Uint1, Char, Uchar]);
elem!(u16, 2, [Uint2]);
elem!(u32, 4, [Uint4]);
elem!(f32, 4, [Real4, Float]);
elem!(f64, 8, [Real8, Double, Epoch]);

impl sealed::Sealed for [f64; 2] {}
impl CdfElem for [f64; 2] {
    const SIZE: usize = 16;
    const RUST_NAME: &'static str = "[f64; 2]";
    fn accepts(dt: DataType) -> bool {
        dt == DataType::Epoch16
    }
    fn put_le(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self[0].to_le_bytes());
        out.extend_from_slice(&self[1].to_le_bytes());
    }
    fn get(b: &[u8], big_endian: bool) -> Self {
        [
            f64::get(&b[..8], big_endian),
            f64::get(&b[8..16], big_endian),
        ]
    }
    fn wrap(v: Vec<Self>, dt: DataType) -> CdfValues {
        match dt {
            DataType::Epoch16 => CdfValues::Epoch16(v),
            _ => CdfValues::empty(dt),
        }
    }
    fn view(v: &CdfValues) -> Option<&[Self]> {
        match v {
            CdfValues::Epoch16(x) => Some(x),
            _ => None,
        }
    }
}

pub(crate) fn decode_slice<T: CdfElem>(b: &[u8], big: bool) -> Vec<T> {
    b.chunks_exact(T::SIZE).map(|c| T::get(c, big)).collect()
}

pub(crate) fn decode_values(dt: DataType, b: &[u8], big: bool) -> CdfValues {
    match dt {
        DataType::Int1 | DataType::Byte => i8::wrap(decode_slice(b, big), dt),
        DataType::Int2 => i16::wrap(decode_slice(b, big), dt),
        DataType::Int4 => i32::wrap(decode_slice(b, big), dt),
        DataType::Int8 | DataType::TimeTt2000 => i64::wrap(decode_slice(b, big), dt),
        DataType::Uint1 | DataType::Char | DataType::Uchar => u8::wrap(b.to_vec(), dt),
        DataType::Uint2 => u16::wrap(decode_slice(b, big), dt),
        DataType::Uint4 => u32::wrap(decode_slice(b, big), dt),
        DataType::Real4 | DataType::Float => f32::wrap(decode_slice(b, big), dt),
        DataType::Real8 | DataType::Double | DataType::Epoch => f64::wrap(decode_slice(b, big), dt),
        DataType::Epoch16 => <[f64; 2]>::wrap(decode_slice(b, big), dt),
    }
}

/// Per-variable compression.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Compression {
    None,
    /// GZIP (CDF compression type 5) with the given level 1..=9.
    Gzip(u32),
    /// Run-length encoding of zeros (type 1; read only).
    Rle,
    /// Huffman with optimal encoding trees (type 2; read only).
    Huffman,
    /// Adaptive Huffman (type 3; read only).
    AdaptiveHuffman,
    /// Another CDF compression type: reported, not decoded.
    Other(i32),
}

/// Sparse-record mode of a variable (VDR field `SRecords`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SparseRecords {
    None,
    /// Missing records read as the pad value.
    Pad,
    /// Missing records read as the previous physical record.
    Previous,
}
