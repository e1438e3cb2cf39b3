//! The index walk: a variable's VXR tree down to its VVR/CVVR data records.
use super::super::error::{malformed, CdfError};
use super::super::format::*;
use super::{CdfFile, Chain, Variable};

impl CdfFile {
    /// Leaf entries (first, last, offset) of a variable's VXR tree, sorted.
    pub(super) fn leaf_entries(&self, v: &Variable) -> Result<Vec<(u64, u64, u64)>, CdfError> {
        let mut out = Vec::new();
        let mut chain = Chain::new("VXR", self.limits.max_chain);
        // Stack of (VXR offset, depth).
        let mut stack = vec![(v.vxr_head, 0usize)];
        while let Some((mut off, depth)) = stack.pop() {
            if depth > self.limits.max_vxr_depth {
                return Err(malformed(off, "VXR nesting too deep"));
            }
            while off != 0 {
                chain.visit(off)?;
                let x = self.record(off, &[REC_VXR], self.fixed(1, 2))?;
                let n = x.i32(x.at(1, 0))?;
                let used = x.i32(x.at(1, 1))?;
                let e0 = x.at(1, 2);
                let per = 8 + self.w;
                if n < 0 || used < 0 || used > n || e0 + per * n as usize > x.b.len() {
                    return Err(malformed(
                        off,
                        format!("VXR with {used}/{n} entries in {} bytes", x.b.len()),
                    ));
                }
                let n = n as usize;
                for i in 0..used as usize {
                    let first = x.i32(e0 + 4 * i)?;
                    let last = x.i32(e0 + 4 * n + 4 * i)?;
                    let eoff = x.wide(e0 + 8 * n + self.w * i)?;
                    if first < 0 || last < first || eoff <= 0 {
                        return Err(malformed(
                            off,
                            format!("VXR entry {first}..{last} at {eoff}"),
                        ));
                    }
                    let (_, typ) = self.header(eoff as u64)?;
                    match typ {
                        REC_VXR => stack.push((eoff as u64, depth + 1)),
                        REC_VVR | REC_CVVR => {
                            if out.len() >= self.limits.max_chain {
                                return Err(CdfError::ChainLoop("VXR"));
                            }
                            out.push((first as u64, last as u64, eoff as u64));
                        }
                        t => {
                            return Err(malformed(
                                eoff as u64,
                                format!("VXR entry points to record type {t}"),
                            ))
                        }
                    }
                }
                off = x.ptr(x.at(0, 0))?;
            }
        }
        out.sort_unstable();
        Ok(out)
    }
}
