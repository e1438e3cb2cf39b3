//! Decoders of the CDF compression methods: RLE of zeros (type 1), Huffman
//! with a stored count table (type 2), adaptive Huffman (type 3) and GZIP
//! (type 5). The Huffman methods are those the CDF library takes from
//! M. Nelson, *The Data Compression Book* (1992); docs/cdf.md gives the
//! stream formats. Every decoder caps its output and reports a stream that
//! ends early or is inconsistent as an error, never a panic.
use super::error::CdfError;
use std::io::Read;

/// CDF compression type codes (CPR `cType`).
pub(crate) const CTYPE_RLE: i32 = 1;
pub(crate) const CTYPE_HUFF: i32 = 2;
pub(crate) const CTYPE_AHUFF: i32 = 3;
pub(crate) const CTYPE_GZIP: i32 = 5;

fn err(off: u64, msg: impl Into<String>) -> CdfError {
    CdfError::Decompress {
        offset: off,
        msg: msg.into(),
    }
}

fn beyond(off: u64, cap: u64) -> CdfError {
    err(off, format!("inflates beyond the declared {cap} bytes"))
}

/// Decodes a stream of compression type `ctype`, refusing output beyond `cap`.
pub(crate) fn decompress(ctype: i32, data: &[u8], cap: u64, off: u64) -> Result<Vec<u8>, CdfError> {
    match ctype {
        CTYPE_GZIP => gunzip(data, cap, off),
        CTYPE_RLE => rle0(data, cap, off),
        CTYPE_HUFF => huff0(data, cap, off),
        CTYPE_AHUFF => ahuff0(data, cap, off),
        c => Err(CdfError::Unsupported(format!("compression type {c}"))),
    }
}

/// Inflates a GZIP stream, refusing output beyond `cap` bytes.
pub(crate) fn gunzip(data: &[u8], cap: u64, off: u64) -> Result<Vec<u8>, CdfError> {
    // libdeflate (about twice miniz_oxide's speed) needs the whole output buffer:
    // used where the cap is a block's size; streams it refuses go to miniz_oxide,
    // which then gives the error (or the values).
    const FAST_CAP: u64 = 64 << 20;
    if cap <= FAST_CAP {
        let mut out = vec![0u8; cap as usize];
        if let Ok(n) = libdeflater::Decompressor::new().gzip_decompress(data, &mut out) {
            out.truncate(n);
            return Ok(out);
        }
    }
    let mut out = Vec::with_capacity(cap.min(1 << 24) as usize);
    let mut d = flate2::read::GzDecoder::new(data).take(cap + 1);
    d.read_to_end(&mut out)
        .map_err(|e| err(off, e.to_string()))?;
    if out.len() as u64 > cap {
        return Err(beyond(off, cap));
    }
    Ok(out)
}

/// Run-length encoding of zeros: a 0 byte is followed by a count byte n and
/// stands for n + 1 zeros; every other byte is itself.
pub(crate) fn rle0(data: &[u8], cap: u64, off: u64) -> Result<Vec<u8>, CdfError> {
    let mut out = Vec::with_capacity(cap.min(1 << 24) as usize);
    let mut i = 0;
    while i < data.len() {
        let b = data[i];
        if b == 0 {
            let n = *data
                .get(i + 1)
                .ok_or_else(|| err(off, "RLE stream ends after a zero byte"))?;
            out.resize(out.len() + n as usize + 1, 0);
            i += 2;
        } else {
            out.push(b);
            i += 1;
        }
        if out.len() as u64 > cap {
            return Err(beyond(off, cap));
        }
    }
    Ok(out)
}

/// Reads bits most significant first, as the CDF library's bit files do.
struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
    mask: u8,
    off: u64,
}

impl<'a> Bits<'a> {
    fn new(data: &'a [u8], off: u64) -> Self {
        Bits {
            data,
            pos: 0,
            mask: 0x80,
            off,
        }
    }
    fn bit(&mut self) -> Result<usize, CdfError> {
        let b = *self.data.get(self.pos).ok_or_else(|| {
            err(
                self.off,
                "Huffman stream ends before its end-of-stream code",
            )
        })?;
        let v = usize::from(b & self.mask != 0);
        self.mask >>= 1;
        if self.mask == 0 {
            self.mask = 0x80;
            self.pos += 1;
        }
        Ok(v)
    }
    fn bits(&mut self, n: usize) -> Result<usize, CdfError> {
        let mut v = 0;
        for _ in 0..n {
            v = (v << 1) | self.bit()?;
        }
        Ok(v)
    }
}

const END_OF_STREAM: usize = 256;

/// Huffman with a stored count table: runs of (first, last, counts[first..=last])
/// ended by a first of 0, then the code bits; 256 is the end-of-stream symbol.
pub(crate) fn huff0(data: &[u8], cap: u64, off: u64) -> Result<Vec<u8>, CdfError> {
    #[derive(Clone, Copy, Default)]
    struct Node {
        count: u32,
        child0: usize,
        child1: usize,
    }
    let short = || err(off, "Huffman count table ends early");
    let mut nodes = [Node::default(); 514];
    let mut p = 0usize;
    let byte = |p: &mut usize| -> Result<usize, CdfError> {
        let b = *data.get(*p).ok_or_else(short)?;
        *p += 1;
        Ok(b as usize)
    };
    let mut first = byte(&mut p)?;
    let mut last = byte(&mut p)?;
    loop {
        for n in nodes.iter_mut().take(last + 1).skip(first) {
            n.count = byte(&mut p)? as u32;
        }
        first = byte(&mut p)?;
        if first == 0 {
            break;
        }
        last = byte(&mut p)?;
    }
    nodes[END_OF_STREAM].count = 1;
    // The tree: repeatedly join the two lightest active nodes (ties to the
    // lower index, as the library's scan does); node 513 is the sentinel.
    nodes[513].count = 0xffff;
    let mut next_free = END_OF_STREAM + 1;
    let root = loop {
        let (mut m1, mut m2) = (513usize, 513usize);
        for i in 0..next_free {
            let c = nodes[i].count;
            if c != 0 {
                if c < nodes[m1].count {
                    m2 = m1;
                    m1 = i;
                } else if c < nodes[m2].count {
                    m2 = i;
                }
            }
        }
        if m2 == 513 {
            break next_free - 1;
        }
        if next_free >= 513 {
            return Err(err(off, "Huffman tree overflows its node table"));
        }
        nodes[next_free].count = nodes[m1].count + nodes[m2].count;
        nodes[m1].count = 0;
        nodes[m2].count = 0;
        nodes[next_free].child0 = m1;
        nodes[next_free].child1 = m2;
        next_free += 1;
    };
    if root <= END_OF_STREAM {
        return Err(err(off, "Huffman tree without an end-of-stream code"));
    }
    let mut bits = Bits::new(&data[p..], off);
    let mut out = Vec::with_capacity(cap.min(1 << 24) as usize);
    loop {
        let mut node = root;
        while node > END_OF_STREAM {
            node = if bits.bit()? == 1 {
                nodes[node].child1
            } else {
                nodes[node].child0
            };
        }
        if node == END_OF_STREAM {
            return Ok(out);
        }
        if out.len() as u64 >= cap {
            return Err(beyond(off, cap));
        }
        out.push(node as u8);
    }
}

const ESCAPE: usize = 257;
const SYMBOL_COUNT: usize = 258;
const NODE_TABLE_COUNT: usize = SYMBOL_COUNT * 2 - 1;
const MAX_WEIGHT: u32 = 0x8000;

#[derive(Clone, Copy, Default)]
struct ANode {
    weight: u32,
    parent: isize,
    leaf: bool,
    child: usize,
}

/// The adaptive Huffman model (both sides update it after every symbol).
struct Tree {
    leaf: [isize; SYMBOL_COUNT],
    next_free: usize,
    nodes: [ANode; NODE_TABLE_COUNT],
    off: u64,
}

impl Tree {
    fn new(off: u64) -> Tree {
        let mut t = Tree {
            leaf: [-1; SYMBOL_COUNT],
            next_free: 3,
            nodes: [ANode::default(); NODE_TABLE_COUNT],
            off,
        };
        t.nodes[0] = ANode {
            weight: 2,
            parent: -1,
            leaf: false,
            child: 1,
        };
        t.nodes[1] = ANode {
            weight: 1,
            parent: 0,
            leaf: true,
            child: END_OF_STREAM,
        };
        t.nodes[2] = ANode {
            weight: 1,
            parent: 0,
            leaf: true,
            child: ESCAPE,
        };
        t.leaf[END_OF_STREAM] = 1;
        t.leaf[ESCAPE] = 2;
        t
    }

    fn corrupt(&self, what: &str) -> CdfError {
        err(
            self.off,
            format!("adaptive Huffman stream is corrupt ({what})"),
        )
    }

    fn decode(&mut self, bits: &mut Bits) -> Result<usize, CdfError> {
        let mut n = 0usize;
        while !self.nodes[n].leaf {
            n = self.nodes[n].child + bits.bit()?;
            if n >= self.next_free {
                return Err(self.corrupt("code outside the tree"));
            }
        }
        let mut c = self.nodes[n].child;
        if c == ESCAPE {
            c = bits.bits(8)?;
            self.add(c)?;
        }
        Ok(c)
    }

    fn add(&mut self, c: usize) -> Result<(), CdfError> {
        if self.leaf[c] != -1 {
            return Err(self.corrupt("a known symbol sent as new"));
        }
        if self.next_free + 2 > NODE_TABLE_COUNT {
            return Err(self.corrupt("node table full"));
        }
        let lightest = self.next_free - 1;
        let new = self.next_free;
        let zero = self.next_free + 1;
        self.next_free += 2;
        self.nodes[new] = self.nodes[lightest];
        self.nodes[new].parent = lightest as isize;
        self.leaf[self.nodes[new].child] = new as isize;
        self.nodes[lightest].child = new;
        self.nodes[lightest].leaf = false;
        self.nodes[zero] = ANode {
            weight: 0,
            parent: lightest as isize,
            leaf: true,
            child: c,
        };
        self.leaf[c] = zero as isize;
        Ok(())
    }

    fn update(&mut self, c: usize) -> Result<(), CdfError> {
        if self.nodes[0].weight == MAX_WEIGHT {
            self.rebuild()?;
        }
        let mut cur = self.leaf[c];
        while cur >= 0 {
            let cu = cur as usize;
            self.nodes[cu].weight += 1;
            let mut new = cu;
            while new > 0 && self.nodes[new - 1].weight < self.nodes[cu].weight {
                new -= 1;
            }
            let mut at = cu;
            if cu != new {
                self.swap(cu, new);
                at = new;
            }
            cur = self.nodes[at].parent;
        }
        Ok(())
    }

    fn swap(&mut self, i: usize, j: usize) {
        for (a, b) in [(i, j), (j, i)] {
            let ch = self.nodes[a].child;
            if self.nodes[a].leaf {
                self.leaf[ch] = b as isize;
            } else {
                self.nodes[ch].parent = b as isize;
                self.nodes[ch + 1].parent = b as isize;
            }
        }
        let (pi, pj) = (self.nodes[i].parent, self.nodes[j].parent);
        self.nodes.swap(i, j);
        self.nodes[i].parent = pi;
        self.nodes[j].parent = pj;
    }

    /// Halves every weight and rebuilds the tree (the library's RebuildTree).
    fn rebuild(&mut self) -> Result<(), CdfError> {
        let top = self.next_free - 1;
        let mut j = top as isize;
        for i in (0..=top).rev() {
            if self.nodes[i].leaf {
                let ju = j as usize;
                self.nodes[ju] = self.nodes[i];
                self.nodes[ju].weight = self.nodes[ju].weight.div_ceil(2);
                j -= 1;
            }
        }
        let mut i = self.next_free as isize - 2;
        while j >= 0 {
            if i < 0 {
                return Err(self.corrupt("tree shape"));
            }
            let (ju, iu) = (j as usize, i as usize);
            let w = self.nodes[iu].weight + self.nodes[iu + 1].weight;
            self.nodes[ju].weight = w;
            self.nodes[ju].leaf = false;
            let mut k = ju + 1;
            while k < self.next_free && w < self.nodes[k].weight {
                k += 1;
            }
            k -= 1;
            self.nodes.copy_within(ju + 1..k + 1, ju);
            self.nodes[k].weight = w;
            self.nodes[k].child = iu;
            self.nodes[k].leaf = false;
            i -= 2;
            j -= 1;
        }
        for i in (0..self.next_free).rev() {
            let ch = self.nodes[i].child;
            if self.nodes[i].leaf {
                if ch >= SYMBOL_COUNT {
                    return Err(self.corrupt("leaf symbol out of range"));
                }
                self.leaf[ch] = i as isize;
            } else {
                if ch + 1 >= NODE_TABLE_COUNT {
                    return Err(self.corrupt("child out of range"));
                }
                self.nodes[ch].parent = i as isize;
                self.nodes[ch + 1].parent = i as isize;
            }
        }
        Ok(())
    }
}

/// Adaptive Huffman: the model starts with the end-of-stream and escape
/// symbols; a symbol seen for the first time is the escape code followed by
/// its 8 bits.
pub(crate) fn ahuff0(data: &[u8], cap: u64, off: u64) -> Result<Vec<u8>, CdfError> {
    let mut t = Tree::new(off);
    let mut bits = Bits::new(data, off);
    let mut out = Vec::with_capacity(cap.min(1 << 24) as usize);
    loop {
        let c = t.decode(&mut bits)?;
        if c == END_OF_STREAM {
            return Ok(out);
        }
        if c > 255 {
            return Err(t.corrupt("escape decoded as a symbol"));
        }
        if out.len() as u64 >= cap {
            return Err(beyond(off, cap));
        }
        out.push(c as u8);
        t.update(c)?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rle_expands_zero_runs() {
        assert_eq!(
            rle0(&[5, 0, 2, 7, 0, 0], 100, 0).unwrap(),
            [5, 0, 0, 0, 7, 0]
        );
        assert!(rle0(&[5, 0], 100, 0).is_err());
        assert!(rle0(&[0, 255], 10, 0).is_err());
    }

    #[test]
    fn huffman_streams_that_end_early_are_errors() {
        assert!(huff0(&[], 10, 0).is_err());
        assert!(huff0(&[65, 65, 3, 0], 10, 0).is_err());
        assert!(ahuff0(&[], 10, 0).is_err());
        // Random bytes never panic.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for n in 0..300 {
            let b: Vec<u8> = (0..n)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            let _ = huff0(&b, 4096, 0);
            let _ = ahuff0(&b, 4096, 0);
            let _ = rle0(&b, 4096, 0);
        }
    }
}
