//! The dependency rules of docs/architecture.md, checked on the source: every
//! `crate::…` path (and `fgmcal::…` in the binary) against the allowed-imports
//! table, and no import cycle between the files of one module. The table in the
//! doc is the only source of the rules.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// What a module may import from another: all of it, or only the items of its root
/// (what its `mod.rs` declares or re-exports), not its submodules.
#[derive(Debug, Clone, PartialEq)]
enum Grant {
    All,
    Root,
}

#[derive(Debug, Default)]
struct Rules {
    /// module → (module it may import → grant); `*` stands for every module.
    allowed: BTreeMap<String, BTreeMap<String, Grant>>,
    /// Explicit submodule grants: module → set of `target::sub`.
    sub: BTreeMap<String, BTreeSet<String>>,
}

impl Rules {
    fn permits(&self, from: &str, to: &str, sub: Option<&str>) -> bool {
        let Some(row) = self.allowed.get(from) else {
            return false;
        };
        if row.contains_key("*") {
            return true;
        }
        match row.get(to) {
            Some(Grant::All) => true,
            Some(Grant::Root) => match sub {
                None => true,
                Some(s) => self
                    .sub
                    .get(from)
                    .is_some_and(|set| set.contains(&format!("{to}::{s}"))),
            },
            None => false,
        }
    }
}

/// The "Allowed imports" table of docs/architecture.md: `| modules | may import |`.
fn rules_from(doc: &str) -> Rules {
    let section = doc
        .split("\n## ")
        .find(|s| s.starts_with("Allowed imports"))
        .expect("docs/architecture.md has no '## Allowed imports' section");
    let mut rules = Rules::default();
    let mut rows = 0;
    for line in section.lines().filter(|l| l.starts_with('|')) {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        if cells.len() < 2 || cells[0] == "module" || cells[0].starts_with("---") {
            continue;
        }
        rows += 1;
        let froms = names(cells[0]);
        assert!(!froms.is_empty(), "a row with no module: {line}");
        let mut grants = BTreeMap::new();
        let mut subs = BTreeSet::new();
        for item in cells[1].split(',').map(|s| s.trim().trim_matches('`')) {
            if item.is_empty() || item == "—" || item == "nothing" {
                continue;
            }
            let root = item.ends_with("(root)");
            let name = item.trim_end_matches("(root)").trim().trim_matches('`');
            if let Some((m, s)) = name.split_once("::") {
                subs.insert(format!("{m}::{s}"));
                grants.entry(m.to_string()).or_insert(Grant::Root);
            } else if root {
                grants.insert(name.to_string(), Grant::Root);
            } else {
                grants.insert(name.to_string(), Grant::All);
            }
        }
        for f in froms {
            rules.allowed.insert(f.clone(), grants.clone());
            rules.sub.insert(f, subs.clone());
        }
    }
    assert!(rows >= 10, "the allowed-imports table has only {rows} rows");
    rules
}

fn names(cell: &str) -> Vec<String> {
    cell.split(',')
        .map(|s| s.trim().trim_matches('`').to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

/// The source with comments, string and char literals blanked, so that only code
/// is searched for paths.
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            out.push(b' ');
        } else if b[i] == b'r' && (b[i..].starts_with(b"r#\"") || b[i..].starts_with(b"r\"")) {
            let hashes = b[i + 1..].iter().take_while(|&&c| c == b'#').count();
            let close: Vec<u8> = std::iter::once(b'"')
                .chain(std::iter::repeat_n(b'#', hashes))
                .collect();
            i += 2 + hashes;
            while i < b.len() && !b[i..].starts_with(&close) {
                i += 1;
            }
            i += close.len();
            out.extend_from_slice(b"\"\"");
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.extend_from_slice(b"\"\"");
        } else if b[i] == b'\'' && i + 2 < b.len() && (b[i + 2] == b'\'' || b[i + 1] == b'\\') {
            // A char literal ('a', '\n', '\''), not a lifetime.
            i += 1;
            while i < b.len() && b[i] != b'\'' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.extend_from_slice(b"' '");
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn ident_at(b: &[u8], mut i: usize) -> (String, usize) {
    let start = i;
    while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_' || b[i] == b'*') {
        i += 1;
    }
    (String::from_utf8_lossy(&b[start..i]).into_owned(), i)
}

fn skip_ws(b: &[u8], mut i: usize) -> usize {
    while i < b.len() && b[i].is_ascii_whitespace() {
        i += 1;
    }
    i
}

/// The paths of a use tree (or a plain path) starting at `i`: `a::{b::c, d}` gives
/// `[a, b, c]` and `[a, d]`.
fn tree(b: &[u8], i: usize) -> (Vec<Vec<String>>, usize) {
    let mut i = skip_ws(b, i);
    if i < b.len() && b[i] == b'{' {
        i += 1;
        let mut all = Vec::new();
        loop {
            i = skip_ws(b, i);
            if i >= b.len() || b[i] == b'}' {
                return (all, i + 1);
            }
            let (mut paths, j) = tree(b, i);
            all.append(&mut paths);
            i = skip_ws(b, j);
            if i < b.len() && b[i] == b',' {
                i += 1;
            }
        }
    }
    let (id, j) = ident_at(b, i);
    if id.is_empty() {
        return (Vec::new(), j.max(i + 1));
    }
    let k = skip_ws(b, j);
    if b[k..].starts_with(b"::") {
        let (rest, end) = tree(b, k + 2);
        let paths = if rest.is_empty() {
            vec![vec![id]]
        } else {
            rest.into_iter()
                .map(|mut p| {
                    p.insert(0, id.clone());
                    p
                })
                .collect()
        };
        (paths, end)
    } else {
        (vec![vec![id]], j)
    }
}

/// The inline modules (`mod tests { … }`) around each byte of `code`.
fn inline_modules(code: &str) -> Vec<(usize, usize, String)> {
    let b = code.as_bytes();
    let mut out = Vec::new();
    // Open braces: Some((start, name)) for a `mod name {`.
    let mut open: Vec<Option<(usize, String)>> = Vec::new();
    let mut pending: Option<String> = None;
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        let word_start = i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if word_start && b[i..].starts_with(b"mod ") {
            let (name, j) = ident_at(b, skip_ws(b, i + 4));
            let k = skip_ws(b, j);
            if !name.is_empty() && k < b.len() && b[k] == b'{' {
                pending = Some(name);
            }
            i = j;
            continue;
        }
        if c == b'{' {
            open.push(pending.take().map(|n| (i, n)));
        } else if c == b'}' {
            if let Some(Some((start, name))) = open.pop() {
                out.push((start, i, name));
            }
        }
        i += 1;
    }
    out
}

/// Every path in `code` that starts with `prefix` (`crate`, `super`, `fgmcal`),
/// without the prefix, with its line number and its offset.
fn paths_after(code: &str, prefix: &str) -> Vec<(usize, Vec<String>)> {
    paths_at(code, prefix)
        .into_iter()
        .map(|(line, _, p)| (line, p))
        .collect()
}

fn paths_at(code: &str, prefix: &str) -> Vec<(usize, usize, Vec<String>)> {
    let b = code.as_bytes();
    let pat = format!("{prefix}::");
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(off) = code[from..].find(&pat) {
        let at = from + off;
        from = at + pat.len();
        let boundary = at == 0 || !(b[at - 1].is_ascii_alphanumeric() || b[at - 1] == b'_');
        // `super::super::x` is taken whole from its first `super`.
        let repeated = prefix == "super" && at >= 2 && &code[at - 2..at] == "::";
        if !boundary || repeated {
            continue;
        }
        let line = code[..at].matches('\n').count() + 1;
        let (paths, _) = tree(b, from);
        out.extend(paths.into_iter().map(|p| (line, at, p)));
    }
    out
}

/// A source file and its module path (`src/io/calcsv.rs` → `io::calcsv`).
struct SrcFile {
    path: PathBuf,
    module: Vec<String>,
}

fn sources() -> Vec<SrcFile> {
    let src = Path::new(ROOT).join("src");
    let mut files = Vec::new();
    for e in walkdir::WalkDir::new(&src).sort_by_file_name() {
        let e = e.expect("walk src/");
        if !e.file_type().is_file() || e.path().extension().is_none_or(|x| x != "rs") {
            continue;
        }
        let rel = e.path().strip_prefix(&src).unwrap();
        let mut module: Vec<String> = rel
            .iter()
            .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string())
            .collect();
        let last = module.last().cloned().unwrap_or_default();
        if matches!(last.as_str(), "mod" | "lib" | "main") {
            module.pop();
        }
        if rel == Path::new("main.rs") {
            // The binary's root is the CLI (`mod cli;`).
            module = vec!["cli".into()];
        }
        files.push(SrcFile {
            path: e.path().to_path_buf(),
            module,
        });
    }
    files
}

/// File module → the file modules it names (not its ancestors or descendants),
/// with where it first names each.
type Edges = BTreeMap<Vec<String>, BTreeMap<Vec<String>, (PathBuf, usize)>>;

/// A break of the rules, as the test prints it.
fn breaks(rules: &Rules) -> (Vec<String>, usize) {
    let files = sources();
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| f.module.clone()).collect();
    let resolve = |segs: &[String]| -> Option<Vec<String>> {
        (1..=segs.len())
            .rev()
            .map(|n| segs[..n].to_vec())
            .find(|m| modules.contains(m))
    };
    let mut out = Vec::new();
    let mut seen = 0;
    // File-level edges between files that are not ancestor and descendant.
    let mut edges: Edges = BTreeMap::new();
    for f in &files {
        let text = std::fs::read_to_string(&f.path).unwrap();
        let code = code_only(&text);
        let inline = inline_modules(&code);
        let rel = f.path.strip_prefix(ROOT).unwrap().display().to_string();
        let Some(top) = f.module.first().cloned() else {
            continue; // lib.rs declares the modules and imports none.
        };
        let prefixes: &[&str] = if top == "cli" {
            &["crate", "fgmcal", "super"]
        } else {
            &["crate", "super"]
        };
        for prefix in prefixes {
            for (line, at, p) in paths_at(&code, prefix) {
                let abs: Vec<String> = match *prefix {
                    "super" => {
                        // The module at this point: the file's, then its inline modules.
                        let mut here = f.module.clone();
                        here.extend(
                            inline
                                .iter()
                                .filter(|(s, e, _)| *s < at && at < *e)
                                .map(|(_, _, n)| n.clone()),
                        );
                        let ups = 1 + p.iter().take_while(|s| *s == "super").count();
                        let keep = here.len().saturating_sub(ups);
                        let mut a = here[..keep].to_vec();
                        a.extend(p.iter().skip_while(|s| *s == "super").cloned());
                        a
                    }
                    "fgmcal" => p.clone(),
                    _ if top == "cli" => {
                        let mut a = vec!["cli".to_string()];
                        a.extend(p.iter().cloned());
                        a
                    }
                    _ => p.clone(),
                };
                let Some(to_top) = abs.first().cloned() else {
                    continue;
                };
                seen += 1;
                if to_top != top {
                    let sub = abs
                        .get(1)
                        .filter(|s| modules.contains(&vec![to_top.clone(), s.to_string()]));
                    if !rules.permits(&top, &to_top, sub.map(String::as_str)) {
                        let what = match sub {
                            Some(s) => format!("{to_top}::{s}"),
                            None => to_top.clone(),
                        };
                        out.push(format!(
                            "{rel}:{line}: `{top}` imports `{what}` ({}), which the table does not allow",
                            abs.join("::")
                        ));
                    }
                }
                if let Some(target) = resolve(&abs) {
                    let related = target.starts_with(&f.module) || f.module.starts_with(&target);
                    if !related {
                        edges
                            .entry(f.module.clone())
                            .or_default()
                            .entry(target)
                            .or_insert((f.path.clone(), line));
                    }
                }
            }
        }
    }
    for cycle in cycles(&edges) {
        let names: Vec<String> = cycle.iter().map(|m| m.join("::")).collect();
        out.push(format!("import cycle between files: {}", names.join(" → ")));
    }
    (out, seen)
}

/// The strongly connected components of more than one file (Tarjan).
fn cycles(edges: &Edges) -> Vec<Vec<Vec<String>>> {
    struct T<'a> {
        edges: &'a Edges,
        index: BTreeMap<Vec<String>, usize>,
        low: BTreeMap<Vec<String>, usize>,
        stack: Vec<Vec<String>>,
        on: BTreeSet<Vec<String>>,
        out: Vec<Vec<Vec<String>>>,
    }
    fn visit(t: &mut T, v: &Vec<String>) {
        let n = t.index.len();
        t.index.insert(v.clone(), n);
        t.low.insert(v.clone(), n);
        t.stack.push(v.clone());
        t.on.insert(v.clone());
        let next: Vec<Vec<String>> = t
            .edges
            .get(v)
            .map(|m| m.keys().cloned().collect())
            .unwrap_or_default();
        for w in next {
            if !t.index.contains_key(&w) {
                visit(t, &w);
                let lw = t.low[&w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if t.on.contains(&w) {
                let iw = t.index[&w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(&w);
                let done = &w == v;
                comp.push(w);
                if done {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.reverse();
                t.out.push(comp);
            }
        }
    }
    let mut t = T {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in edges.keys() {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    t.out
}

fn doc() -> String {
    std::fs::read_to_string(Path::new(ROOT).join("docs/architecture.md")).unwrap()
}

#[test]
fn the_source_follows_the_allowed_imports_table() {
    let rules = rules_from(&doc());
    let (found, seen) = breaks(&rules);
    // Guard against a parser that finds nothing: the crate has hundreds of paths.
    assert!(seen > 500, "only {seen} crate paths found under src/");
    assert!(
        found.is_empty(),
        "{} breaks of docs/architecture.md's rules:\n{}",
        found.len(),
        found.join("\n")
    );
}

#[test]
fn every_module_has_a_row() {
    let rules = rules_from(&doc());
    let tops: BTreeSet<String> = sources()
        .iter()
        .filter_map(|f| f.module.first().cloned())
        .collect();
    let missing: Vec<&String> = tops
        .iter()
        .filter(|m| !rules.allowed.contains_key(*m))
        .collect();
    assert!(
        missing.is_empty(),
        "modules without a row in the allowed-imports table: {missing:?}"
    );
    let unknown: Vec<&String> = rules
        .allowed
        .keys()
        .filter(|m| !tops.contains(*m))
        .collect();
    assert!(
        unknown.is_empty(),
        "rows for modules that do not exist: {unknown:?}"
    );
}

#[test]
fn the_parser_reads_use_trees_and_skips_comments() {
    let code = code_only(
        "use crate::{io::calcsv, pipeline::{plan::plan_orbits, Config}};\n\
         // use crate::sim::x;\n\
         let s = \"crate::cli\"; let c = '\\''; let x = crate::orbit::roi_mask(&y);\n\
         use super::super::table::CalRow;",
    );
    let got: Vec<String> = paths_after(&code, "crate")
        .into_iter()
        .map(|(_, p)| p.join("::"))
        .collect();
    assert_eq!(
        got,
        [
            "io::calcsv",
            "pipeline::plan::plan_orbits",
            "pipeline::Config",
            "orbit::roi_mask"
        ]
    );
    let sup: Vec<String> = paths_after(&code, "super")
        .into_iter()
        .map(|(_, p)| p.join("::"))
        .collect();
    assert_eq!(sup, ["super::table::CalRow"]);
}

/// The longest `fn` items of `code` (comments and literals blanked by [`code_only`]):
/// (lines from its `fn` to its closing brace, the line it starts on, its name).
fn fn_lengths(code: &str) -> Vec<(usize, usize, String)> {
    let b = code.as_bytes();
    let line_at = |i: usize| b[..i].iter().filter(|&&c| c == b'\n').count() + 1;
    let ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut out = Vec::new();
    let mut i = 0;
    while let Some(k) = code[i..].find("fn") {
        let at = i + k;
        i = at + 2;
        if (at > 0 && ident(b[at - 1])) || !b.get(at + 2).is_some_and(|c| c.is_ascii_whitespace()) {
            continue;
        }
        let (name, mut j) = ident_at(b, skip_ws(b, at + 2));
        if name.is_empty() {
            continue;
        }
        // The body's brace, or `;` for a declaration without one (a trait's).
        let mut nest = 0i32;
        while j < b.len() {
            match b[j] {
                b'(' | b'[' | b'<' => nest += 1,
                b')' | b']' => nest -= 1,
                b'>' if b[j - 1] != b'-' => nest -= 1,
                b'{' | b';' if nest <= 0 => break,
                _ => {}
            }
            j += 1;
        }
        if j >= b.len() || b[j] == b';' {
            continue;
        }
        let mut depth = 0;
        let mut end = j;
        for (e, &c) in b.iter().enumerate().skip(j) {
            match c {
                b'{' => depth += 1,
                b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = e;
                        break;
                    }
                }
                _ => {}
            }
        }
        out.push((line_at(end) - line_at(at) + 1, line_at(at), name));
    }
    out
}

/// Rooms with one job each: no file in src/ over 900 lines, no function over 200.
#[test]
fn no_file_over_900_lines_and_no_function_over_200() {
    let mut found = Vec::new();
    let mut fns = 0;
    for f in sources() {
        let src = std::fs::read_to_string(&f.path).unwrap();
        let rel = f.path.strip_prefix(ROOT).unwrap().display().to_string();
        let lines = src.lines().count();
        if lines > 900 {
            found.push(format!("{rel}: {lines} lines (at most 900)"));
        }
        for (n, line, name) in fn_lengths(&code_only(&src)) {
            fns += 1;
            if n > 200 {
                found.push(format!(
                    "{rel}:{line}: fn {name} is {n} lines (at most 200)"
                ));
            }
        }
    }
    assert!(fns > 1000, "only {fns} functions found under src/");
    assert!(found.is_empty(), "{}", found.join("\n"));
}

#[test]
fn the_function_measure_counts_bodies_not_signatures() {
    let long: String = (0..199).map(|k| format!("    let x{k} = {k};\n")).collect();
    let code = format!(
        "pub fn short<T: Fn(u8) -> u8>(f: T) -> Vec<u8> {{\n    vec![f(1)]\n}}\n\
         fn long() {{\n{long}}}\n\
         trait A {{ fn decl(&self); }}\n\
         type P = fn(u64) -> u64;\n"
    );
    let got = fn_lengths(&code_only(&code));
    assert_eq!(
        got,
        [(3, 1, "short".to_string()), (201, 4, "long".to_string())]
    );
}
