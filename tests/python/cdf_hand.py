"""A small CDF writer made to the CDF Internal Format Description, for what no
installed tool writes: CDF 2.x files (4-byte offsets, 64-byte names; 2.5 has
the magic numbers 0000FFFF 0000FFFF, 2.6 CDF26002) and Huffman / adaptive-
Huffman compression (the CDF library's methods, after M. Nelson, The Data
Compression Book). Little-endian (IBMPC) data, row-major, zVariables.
Its CDF 2.x and GZIP/RLE output is checked by cdflib's reading
(make_cdf_features.py); its Huffman streams by a round trip here.
"""

import gzip
import struct

import numpy as np


class Var:
    def __init__(self, name, code, data, dims=(), num_elems=1, compression=None, block=64, pad=None, max_rec=None):
        self.name, self.code, self.dims, self.num_elems = name, code, list(dims), num_elems
        self.compression, self.block, self.pad = compression, block, pad
        if code in (51, 52):
            self.n = len(data)
            self.raw = b"".join(s.encode().ljust(num_elems, b"\0") for s in data)
        else:
            a = np.asarray(data)
            self.n = a.shape[0]
            if code == 32:
                a = a.astype("<c16")
            else:
                a = a.astype(a.dtype.newbyteorder("<"))
            self.raw = np.ascontiguousarray(a).tobytes()
        self.rec_bytes = len(self.raw) // max(self.n, 1)
        self.max_rec = self.n - 1 if max_rec is None else max_rec


# --- compression -------------------------------------------------------------


def rle0(b):
    out = bytearray()
    i = 0
    while i < len(b):
        if b[i] == 0:
            j = i
            while j < len(b) and b[j] == 0 and j - i < 256:
                j += 1
            out += bytes([0, j - i - 1])
            i = j
        else:
            out.append(b[i])
            i += 1
    return bytes(out)


class BitOut:
    def __init__(self):
        self.out = bytearray()
        self.rack, self.mask = 0, 0x80

    def bits(self, code, count):
        m = 1 << (count - 1) if count else 0
        while m:
            if code & m:
                self.rack |= self.mask
            self.mask >>= 1
            if self.mask == 0:
                self.out.append(self.rack)
                self.rack, self.mask = 0, 0x80
            m >>= 1

    def end(self):
        if self.mask != 0x80:
            self.out.append(self.rack)
        return bytes(self.out)


EOS, ESC = 256, 257


def _build_tree(counts):
    # counts: 514 entries; returns (root, child0, child1)
    c = list(counts) + [0] * (514 - len(counts))
    ch0, ch1 = [0] * 514, [0] * 514
    c[513] = 0xFFFF
    nf = EOS + 1
    while True:
        m1 = m2 = 513
        for i in range(nf):
            if c[i] != 0:
                if c[i] < c[m1]:
                    m2, m1 = m1, i
                elif c[i] < c[m2]:
                    m2 = i
        if m2 == 513:
            break
        c[nf] = c[m1] + c[m2]
        c[m1] = c[m2] = 0
        ch0[nf], ch1[nf] = m1, m2
        nf += 1
    return nf - 1, ch0, ch1


def huff0(b):
    counts = [0] * 256
    for x in b:
        counts[x] += 1
    mx = max(counts)
    if mx == 0:
        counts[0], mx = 1, 1
    mx = mx // 255 + 1
    nodes = [(k // mx) or (1 if k else 0) for k in counts] + [1]  # EOS
    out = bytearray()
    first = 0
    while first < 255 and nodes[first] == 0:
        first += 1
    while first < 256:
        last = first + 1
        while True:
            while last < 256 and nodes[last] != 0:
                last += 1
            last -= 1
            nxt = last + 1
            while nxt < 256 and nodes[nxt] == 0:
                nxt += 1
            if nxt > 255 or nxt - last > 3:
                break
            last = nxt
        out += bytes([first, last]) + bytes(nodes[first:last + 1])
        first = nxt
    out.append(0)
    root, ch0, ch1 = _build_tree(nodes)
    codes = {}

    def walk(node, code, bits):
        if node <= EOS:
            codes[node] = (code, bits)
            return
        walk(ch0[node], code << 1, bits + 1)
        walk(ch1[node], (code << 1) | 1, bits + 1)

    walk(root, 0, 0)
    bo = BitOut()
    for x in b:
        bo.bits(*codes[x])
    bo.bits(*codes[EOS])
    return bytes(out) + bo.end()


class ATree:
    def __init__(self):
        n = 2 * 258 - 1
        self.w, self.par, self.leaf_, self.ch = [0] * n, [0] * n, [False] * n, [0] * n
        self.leaf = [-1] * 258
        self.w[0], self.par[0], self.leaf_[0], self.ch[0] = 2, -1, False, 1
        self.w[1], self.par[1], self.leaf_[1], self.ch[1] = 1, 0, True, EOS
        self.w[2], self.par[2], self.leaf_[2], self.ch[2] = 1, 0, True, ESC
        self.leaf[EOS], self.leaf[ESC] = 1, 2
        self.nf = 3

    def node(self, i):
        return (self.w[i], self.par[i], self.leaf_[i], self.ch[i])

    def set(self, i, t):
        self.w[i], self.par[i], self.leaf_[i], self.ch[i] = t

    def encode(self, c, bo):
        code, bit, size = 0, 1, 0
        cur = self.leaf[c]
        if cur == -1:
            cur = self.leaf[ESC]
        while cur != 0:
            if cur & 1 == 0:
                code |= bit
            bit <<= 1
            size += 1
            cur = self.par[cur]
        bo.bits(code, size)
        if self.leaf[c] == -1:
            bo.bits(c, 8)
            self.add(c)

    def add(self, c):
        light, new, zero = self.nf - 1, self.nf, self.nf + 1
        self.nf += 2
        self.set(new, self.node(light))
        self.par[new] = light
        self.leaf[self.ch[new]] = new
        self.ch[light], self.leaf_[light] = new, False
        self.set(zero, (0, light, True, c))
        self.leaf[c] = zero

    def swap(self, i, j):
        for a, b in ((i, j), (j, i)):
            if self.leaf_[a]:
                self.leaf[self.ch[a]] = b
            else:
                self.par[self.ch[a]] = b
                self.par[self.ch[a] + 1] = b
        ti, tj = self.node(i), self.node(j)
        self.set(i, (tj[0], ti[1], tj[2], tj[3]))
        self.set(j, (ti[0], tj[1], ti[2], ti[3]))

    def rebuild(self):
        j = self.nf - 1
        for i in range(j, -1, -1):
            if self.leaf_[i]:
                self.set(j, self.node(i))
                self.w[j] = (self.w[j] + 1) // 2
                j -= 1
        i = self.nf - 2
        while j >= 0:
            k = i + 1
            self.w[j] = self.w[i] + self.w[k]
            wt = self.w[j]
            self.leaf_[j] = False
            k = j + 1
            while k < self.nf and wt < self.w[k]:
                k += 1
            k -= 1
            for m in range(j, k):
                self.set(m, self.node(m + 1))
            self.w[k], self.ch[k], self.leaf_[k] = wt, i, False
            i -= 2
            j -= 1
        for i in range(self.nf - 1, -1, -1):
            if self.leaf_[i]:
                self.leaf[self.ch[i]] = i
            else:
                self.par[self.ch[i]] = self.par[self.ch[i] + 1] = i

    def update(self, c):
        if self.w[0] == 0x8000:
            self.rebuild()
        cur = self.leaf[c]
        while cur != -1:
            self.w[cur] += 1
            new = cur
            while new > 0 and self.w[new - 1] < self.w[cur]:
                new -= 1
            if cur != new:
                self.swap(cur, new)
                cur = new
            cur = self.par[cur]


def ahuff0(b):
    t = ATree()
    bo = BitOut()
    for x in b:
        t.encode(x, bo)
        t.update(x)
    t.encode(EOS, bo)
    return bo.end()


def compress(kind, b):
    t, level = kind
    if t == 5:
        return gzip.compress(b, compresslevel=level, mtime=0)
    if t == 1:
        return rle0(b)
    if t == 2:
        return huff0(b)
    if t == 3:
        return ahuff0(b)
    raise ValueError(t)


# --- decoding for the round trip ----------------------------------------------


class BitIn:
    def __init__(self, b):
        self.b, self.pos, self.mask = b, 0, 0x80

    def bit(self):
        v = 1 if self.b[self.pos] & self.mask else 0
        self.mask >>= 1
        if self.mask == 0:
            self.mask, self.pos = 0x80, self.pos + 1
        return v


def unhuff0(b):
    nodes = [0] * 257
    p = 0
    first, last = b[0], b[1]
    p = 2
    while True:
        for i in range(first, last + 1):
            nodes[i] = b[p]
            p += 1
        first = b[p]
        p += 1
        if first == 0:
            break
        last = b[p]
        p += 1
    nodes[EOS] = 1
    root, ch0, ch1 = _build_tree(nodes)
    bi = BitIn(b[p:])
    out = bytearray()
    while True:
        n = root
        while n > EOS:
            n = ch1[n] if bi.bit() else ch0[n]
        if n == EOS:
            return bytes(out)
        out.append(n)


def unahuff0(b):
    t = ATree()
    bi = BitIn(b)
    out = bytearray()
    while True:
        n = 0
        while not t.leaf_[n]:
            n = t.ch[n] + bi.bit()
        c = t.ch[n]
        if c == ESC:
            c = 0
            for _ in range(8):
                c = (c << 1) | bi.bit()
            t.add(c)
        if c == EOS:
            return bytes(out)
        out.append(c)
        t.update(c)


def self_check():
    rng = np.random.default_rng(5)
    for n in (0, 1, 7, 300, 70000):
        for data in (rng.integers(0, 256, n, dtype=np.uint8).tobytes(),
                     (rng.integers(0, 4, n, dtype=np.uint8) * 60).tobytes(),
                     bytes(n)):
            assert unhuff0(huff0(data)) == data
            assert unahuff0(ahuff0(data)) == data


# --- records -------------------------------------------------------------------


class Layout:
    def __init__(self, version):
        self.v3 = version == 3
        self.pw = 8 if self.v3 else 4
        self.nl = 256 if self.v3 else 64

    def p(self, x):
        return struct.pack(">q" if self.v3 else ">i", x)

    def rec(self, typ, body):
        size = self.pw + 4 + len(body)
        return self.p(size) + struct.pack(">i", typ) + body


def i4(*xs):
    return struct.pack(">" + "i" * len(xs), *xs)


def name(s, n):
    return s.encode().ljust(n, b"\0")


def write(path, variables, version=3, whole=None, release=None):
    """Writes `variables` (and two global attributes) as one CDF file."""
    L = Layout(version)
    if release is None:
        release = 9 if version == 3 else 6
    # Sizes first (they do not depend on offsets), then offsets, then bytes.
    gattrs = [("Project", 51, b"fgmcal hand writer"), ("n", 45, struct.pack("<2d", 1.5, 2.5))]

    def cdr(gdr):
        body = L.p(gdr) + i4(version, release, 6, 3, 0, 0, 0 if version == 3 else 1, -1, -1) + name("hand", 256)
        return L.rec(1, body)

    def gdr(zvdr, adr, eof, n_attr, n_z):
        body = L.p(0) + L.p(zvdr) + L.p(adr) + L.p(eof) + i4(0, n_attr, -1, 0, n_z) + L.p(0) + i4(0, 20170101 if L.v3 else -1, -1)
        return L.rec(2, body)

    def adr(nxt, agr, num, ngr):
        body = L.p(nxt) + L.p(agr) + i4(1, num, ngr, ngr - 1, 0) + L.p(0) + i4(0, -1, -1) + name(gattrs[num][0], L.nl)
        return L.rec(4, body)

    def aedr(num, code, value):
        ne = len(value) if code == 51 else len(value) // 8
        body = L.p(0) + i4(num, code, 0, ne, 1 if L.v3 else 0, 0, 0, -1, -1) + value
        return L.rec(5, body)

    # blocks per variable
    plan = []
    for v in variables:
        blocks = []
        for s in range(0, v.n, v.block):
            e = min(v.n, s + v.block)
            raw = v.raw[s * v.rec_bytes:e * v.rec_bytes]
            if v.compression:
                c = compress(v.compression, raw)
                blocks.append((s, e - 1, L.rec(13, i4(0) + L.p(len(c)) + c)))
            else:
                blocks.append((s, e - 1, L.rec(7, raw)))
        plan.append(blocks)

    def vdr(v, num, nxt, vxr, cpr):
        flags = 1 | (2 if v.pad is not None else 0) | (4 if v.compression else 0)
        pad = b""
        if v.pad is not None:
            pad = np.ascontiguousarray(np.asarray(v.pad).astype(np.asarray(v.pad).dtype.newbyteorder("<"))).tobytes()
        body = (L.p(nxt) + i4(v.code, v.max_rec) + L.p(vxr) + L.p(vxr) + i4(flags, 0, 0, -1, -1, v.num_elems, num)
                + L.p(cpr) + i4(v.block if v.compression else 0) + name(v.name, L.nl)
                + i4(len(v.dims), *v.dims) + i4(*([-1] * len(v.dims))) + pad)
        return L.rec(8, body)

    def cpr(kind):
        return L.rec(11, i4(kind[0], 0, 1, kind[1]))

    def vxr(entries):
        n = len(entries)
        body = L.p(0) + i4(n, n) + i4(*[e[0] for e in entries]) + i4(*[e[1] for e in entries]) + b"".join(L.p(e[2]) for e in entries)
        return L.rec(6, body)

    # Two passes: offsets from the first serialisation's sizes.
    def layout(offs):
        out = []
        pos = 8
        items = {}

        def put(key, b):
            nonlocal pos
            items[key] = pos
            out.append(b)
            pos += len(b)

        put("cdr", cdr(offs.get("gdr", 0)))
        put("gdr", gdr(offs.get("vdr0", 0), offs.get("adr0", 0), offs.get("eof", 0), len(gattrs), len(variables)))
        for k, (n_, code, val) in enumerate(gattrs):
            nxt = offs.get(f"adr{k + 1}", 0) if k + 1 < len(gattrs) else 0
            put(f"adr{k}", adr(nxt, offs.get(f"aedr{k}", 0), k, 1))
            put(f"aedr{k}", aedr(k, code, val))
        for k, v in enumerate(variables):
            nxt = offs.get(f"vdr{k + 1}", 0) if k + 1 < len(variables) else 0
            put(f"vdr{k}", vdr(v, k, nxt, offs.get(f"vxr{k}", 0), offs.get(f"cpr{k}", -1) if v.compression else -1))
            if v.compression:
                put(f"cpr{k}", cpr(v.compression))
            ents = [(s, e, offs.get(f"blk{k}_{j}", 0)) for j, (s, e, _) in enumerate(plan[k])]
            put(f"vxr{k}", vxr(ents))
            for j, (_, _, b) in enumerate(plan[k]):
                put(f"blk{k}_{j}", b)
        items["eof"] = pos
        return b"".join(out), items

    body, offs = layout({})
    body, offs2 = layout(offs)
    assert offs == offs2
    body, _ = layout(offs2)
    m1 = b"\xcd\xf3\x00\x01" if version == 3 else (b"\xcd\xf2\x60\x02" if release >= 6 else b"\x00\x00\xff\xff")
    if whole is None:
        data = m1 + b"\x00\x00\xff\xff" + body
    else:
        c = compress(whole, body)
        ccr_size = L.pw + 4 + L.pw + L.pw + 4 + len(c)
        cpr_off = 8 + ccr_size
        ccr = L.rec(10, L.p(cpr_off) + L.p(len(body)) + i4(0) + c)
        assert len(ccr) == ccr_size
        data = m1 + b"\xcc\xcc\x00\x01" + ccr + cpr(whole)
    with open(path, "wb") as f:
        f.write(data)

