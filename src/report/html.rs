//! The page itself: static HTML with its own CSS and a few lines of plain
//! JavaScript to sort the tables. Relative links only, no network.

use super::orbits::{OrbitRow, Thresholds};
use super::products::Products;
use super::{InstrumentPart, RunRecord};
use crate::time::Tt2000;
use std::fmt::Write as _;

pub(crate) struct Page<'a> {
    pub record: Option<&'a RunRecord>,
    pub parts: &'a [InstrumentPart],
    pub products: &'a Products,
    pub thresholds: &'a Thresholds,
    pub problems: &'a [String],
}

/// `&`, `<`, `>`, `"` and `'` escaped.
pub(crate) fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

/// A link target relative to `report/`: each path segment percent-encoded where
/// it must be.
fn href(rel: &str) -> String {
    let mut o = String::new();
    for b in rel.bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'/' | b'~' => {
                o.push(b as char)
            }
            _ => {
                let _ = write!(o, "%{b:02X}");
            }
        }
    }
    esc(&o)
}

const CSS: &str = r#"
:root { --fg: #1b1b1b; --muted: #555; --line: #c8c8c8; --mark: #fff1d6; --mark-line: #b35900; --head: #f2f2f2; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; color: var(--fg); margin: 0 auto; padding: 0 1rem 3rem; max-width: 1600px; }
header { border-bottom: 2px solid var(--fg); margin-bottom: 1rem; }
h1 { font-size: 1.6rem; margin: 1rem 0 0.3rem; }
h2 { font-size: 1.3rem; margin: 2rem 0 0.5rem; border-bottom: 1px solid var(--line); }
h3 { font-size: 1.1rem; margin: 1.4rem 0 0.4rem; }
h4 { font-size: 1rem; margin: 1rem 0 0.3rem; }
nav ul { list-style: none; padding: 0; display: flex; flex-wrap: wrap; gap: 0.3rem 1rem; }
code, pre { font-family: "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 0.85em; }
pre { white-space: pre-wrap; word-break: break-all; background: var(--head); padding: 0.5rem; }
dl.facts { display: grid; grid-template-columns: max-content 1fr; gap: 0.2rem 1rem; }
dl.facts dt { font-weight: 600; }
dl.facts dd { margin: 0; overflow-wrap: anywhere; }
.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; margin: 0.3rem 0 1rem; }
caption { text-align: left; color: var(--muted); padding: 0.2rem 0; caption-side: top; }
th, td { border: 1px solid var(--line); padding: 0.2rem 0.45rem; text-align: left; vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
thead th { background: var(--head); position: sticky; top: 0; }
th button { font: inherit; font-weight: 600; background: none; border: 0; padding: 0; cursor: pointer; color: inherit; text-align: left; }
th button::after { content: " \2195"; color: var(--muted); }
th[aria-sort="ascending"] button::after { content: " \2191"; color: var(--fg); }
th[aria-sort="descending"] button::after { content: " \2193"; color: var(--fg); }
tr.marked td { background: var(--mark); }
tr.marked td.status { font-weight: 600; border-left: 4px solid var(--mark-line); }
td.status { min-width: 12rem; }
.hash { font-family: "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 0.8em; overflow-wrap: anywhere; max-width: 22rem; }
.badges { display: flex; flex-wrap: wrap; gap: 0.5rem; padding: 0; list-style: none; }
.badges li { border: 1px solid var(--line); padding: 0.3rem 0.6rem; }
.badges li.warn { border: 2px solid var(--mark-line); font-weight: 600; }
.figs { display: grid; grid-template-columns: repeat(auto-fill, minmax(min(100%, 360px), 1fr)); gap: 0.8rem; }
figure { margin: 0; border: 1px solid var(--line); padding: 0.3rem; }
figure img { width: 100%; height: auto; display: block; }
figcaption { font-size: 0.85em; color: var(--muted); }
ul.warnings li { overflow-wrap: anywhere; }
footer { margin-top: 3rem; color: var(--muted); font-size: 0.85em; }
"#;

/// Sort a table by the column of the header button clicked: numbers by their
/// `data-value`, text by itself, empty values last; the order again reverses it.
const JS: &str = r#"
(function () {
  function key(cell) {
    var v = cell.getAttribute('data-value');
    if (v === null) { return [1, cell.textContent.trim().toLowerCase()]; }
    if (v === '') { return [2, 0]; }
    return [0, parseFloat(v)];
  }
  function cmp(a, b) {
    if (a[0] !== b[0]) { return a[0] - b[0]; }
    return a[1] < b[1] ? -1 : (a[1] > b[1] ? 1 : 0);
  }
  var tables = document.querySelectorAll('table.sortable');
  Array.prototype.forEach.call(tables, function (table) {
    var heads = table.tHead ? table.tHead.rows[0].cells : [];
    Array.prototype.forEach.call(heads, function (th, col) {
      var b = th.querySelector('button');
      if (!b) { return; }
      b.addEventListener('click', function () {
        var asc = th.getAttribute('aria-sort') !== 'ascending';
        Array.prototype.forEach.call(heads, function (h) { h.removeAttribute('aria-sort'); });
        th.setAttribute('aria-sort', asc ? 'ascending' : 'descending');
        var body = table.tBodies[0];
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (r, s) {
          var c = cmp(key(r.cells[col]), key(s.cells[col]));
          return asc ? c : -c;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });
})();
"#;

fn utc(t: i64) -> String {
    Tt2000(t)
        .format_utc()
        .map(|s| s.get(..16).unwrap_or(&s).replace('T', " "))
        .unwrap_or_else(|_| t.to_string())
}

/// A numeric cell: shown with `digits`, sorted by the value (empty where none).
fn num(v: Option<f64>, digits: usize) -> String {
    match v.filter(|x| x.is_finite()) {
        Some(x) => format!("<td class=\"num\" data-value=\"{x}\">{x:.digits$}</td>"),
        None => "<td class=\"num\" data-value=\"\">–</td>".to_string(),
    }
}

fn int(v: usize) -> String {
    format!("<td class=\"num\" data-value=\"{v}\">{v}</td>")
}

fn sort_head(cols: &[&str]) -> String {
    let mut s = String::from("<thead><tr>");
    for c in cols {
        let _ = write!(
            s,
            "<th scope=\"col\"><button type=\"button\">{}</button></th>",
            esc(c)
        );
    }
    s + "</tr></thead>"
}

fn plain_head(cols: &[&str]) -> String {
    let mut s = String::from("<thead><tr>");
    for c in cols {
        let _ = write!(s, "<th scope=\"col\">{}</th>", esc(c));
    }
    s + "</tr></thead>"
}

fn anchor(sc: &str, inst: &str) -> String {
    format!("{sc}-{inst}")
}

pub(crate) fn render(p: &Page) -> String {
    let mut s = String::with_capacity(64 * 1024);
    let sw = crate::provenance::Software::this();
    let out_root = p.record.map_or("", |r| r.out_root.as_str());
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>fgmcal run report{}</title>\n<style>{CSS}</style>\n</head>\n<body>\n",
        if out_root.is_empty() {
            String::new()
        } else {
            format!(": {}", esc(out_root))
        }
    );
    header(&mut s, p);
    s += "<main>\n";
    summary(&mut s, p);
    run_section(&mut s, p);
    for part in p.parts {
        instrument_section(&mut s, part);
    }
    products_section(&mut s, p.products);
    changes_section(&mut s, p);
    thresholds_section(&mut s, p.thresholds);
    let _ = write!(
        s,
        "</main>\n<footer><p>Written by {} {} ({}). The page is described in docs/products.md, \"Run report\".</p></footer>\n<script>{JS}</script>\n</body>\n</html>\n",
        esc(&sw.name),
        esc(&sw.version),
        esc(&sw.revision)
    );
    s
}

fn header(s: &mut String, p: &Page) {
    s.push_str("<header>\n<h1>fgmcal run report</h1>\n");
    if let Some(r) = p.record {
        let _ = writeln!(
            s,
            "<p>Output tree <code>{}</code>, run finished {} UTC.</p>",
            esc(&r.out_root),
            esc(&r.finished_utc)
        );
    } else {
        s.push_str("<p>No run record (<code>report/run.json</code>): the page shows the tree as it stands.</p>\n");
    }
    s.push_str("<nav aria-label=\"Sections\"><ul>\n<li><a href=\"#summary\">Summary</a></li>\n<li><a href=\"#run\">The run</a></li>\n");
    for part in p.parts {
        let o = &part.orbits;
        let _ = writeln!(
            s,
            "<li><a href=\"#instrument-{}\">{} {}</a></li>",
            anchor(&o.sc.to_string(), o.inst.as_str()),
            o.sc,
            o.inst.as_str().to_uppercase()
        );
    }
    s.push_str("<li><a href=\"#products\">Products</a></li>\n<li><a href=\"#changes\">What changed</a></li>\n<li><a href=\"#thresholds\">Thresholds</a></li>\n</ul></nav>\n</header>\n");
}

fn summary(s: &mut String, p: &Page) {
    let orbits: Vec<(&InstrumentPart, &OrbitRow)> = p
        .parts
        .iter()
        .flat_map(|part| part.orbits.orbits.iter().map(move |o| (part, o)))
        .collect();
    let marked: Vec<&(&InstrumentPart, &OrbitRow)> =
        orbits.iter().filter(|(_, o)| !o.marks.is_empty()).collect();
    let errors = p.record.map_or(0, |r| r.report.errors.len());
    let uncertain: usize = p.record.map_or(0, |r| {
        r.report
            .instruments
            .iter()
            .map(|i| i.uncertain_days.len())
            .sum()
    });
    s.push_str("<section id=\"summary\">\n<h2>Summary</h2>\n<ul class=\"badges\">\n");
    let _ = writeln!(s, "<li>{} instrument(s)</li>", p.parts.len());
    let _ = writeln!(s, "<li>{} orbits</li>", orbits.len());
    let _ = writeln!(
        s,
        "<li{}>{} orbit(s) to check</li>",
        if marked.is_empty() {
            ""
        } else {
            " class=\"warn\""
        },
        marked.len()
    );
    let _ = writeln!(
        s,
        "<li{}>{} day(s) with uncertain samples (bit 12)</li>",
        if uncertain == 0 {
            ""
        } else {
            " class=\"warn\""
        },
        uncertain
    );
    let _ = writeln!(
        s,
        "<li{}>{} error(s)</li>",
        if errors == 0 { "" } else { " class=\"warn\"" },
        errors
    );
    let _ = writeln!(s, "<li>{} current day products</li>", p.products.rows.len());
    s.push_str("</ul>\n");
    if !marked.is_empty() {
        s.push_str("<h3>Orbits to check</h3>\n<ul>\n");
        for (part, o) in marked {
            let a = anchor(&part.orbits.sc.to_string(), part.orbits.inst.as_str());
            let _ = writeln!(
                s,
                "<li><a href=\"#orbit-{a}-{}\">{} {} orbit {}</a>: {}</li>",
                o.orbit,
                part.orbits.sc,
                part.orbits.inst.as_str().to_uppercase(),
                o.orbit,
                esc(&o.marks.join("; "))
            );
        }
        s.push_str("</ul>\n");
    }
    if !p.problems.is_empty() {
        s.push_str("<h3>Not shown</h3>\n<ul class=\"warnings\">\n");
        for e in p.problems {
            let _ = writeln!(s, "<li>{}</li>", esc(e));
        }
        s.push_str("</ul>\n");
    }
    s.push_str("</section>\n");
}

fn run_section(s: &mut String, p: &Page) {
    s.push_str("<section id=\"run\">\n<h2>The run</h2>\n");
    let Some(r) = p.record else {
        s.push_str("<p>No record of the run that made this tree: run <code>fgmcal reprocess</code> to keep one.</p>\n</section>\n");
        return;
    };
    let command = r
        .command
        .as_array()
        .map(|v| {
            v.iter()
                .map(|x| x.as_str().map_or_else(|| x.to_string(), str::to_string))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .unwrap_or_else(|| r.command.to_string());
    s.push_str("<dl class=\"facts\">\n");
    let mut fact = |k: &str, v: String| {
        let _ = writeln!(s, "<dt>{}</dt><dd>{}</dd>", esc(k), v);
    };
    fact(
        "Software",
        format!(
            "fgmcal {} (revision <code>{}</code>)",
            esc(&r.software_version),
            esc(&r.software_revision)
        ),
    );
    fact("Command", format!("<code>{}</code>", esc(&command)));
    fact("L1 archive", format!("<code>{}</code>", esc(&r.l1_root)));
    fact("Output tree", format!("<code>{}</code>", esc(&r.out_root)));
    fact("Selection", esc(&r.selection));
    fact("Started (UTC)", esc(&r.started_utc));
    fact("Finished (UTC)", esc(&r.finished_utc));
    fact(
        "Wall time",
        format!(
            "{:.1} s on {} thread(s), {} job(s)",
            r.report.total_s, r.report.threads, r.jobs
        ),
    );
    s.push_str("</dl>\n");
    s.push_str("<div class=\"scroll\"><table class=\"sortable\" id=\"stages\"><caption>Time per stage and files per instrument (w: written, s: up to date, skipped)</caption>\n");
    s.push_str(&sort_head(&[
        "Instrument",
        "Offsets (s)",
        "Tables (s)",
        "Products (s)",
        "Orbits",
        "Days",
        "Products w",
        "Products s",
        "Blocks fitted",
        "Blocks reused",
        "Vectors",
    ]));
    s.push_str("<tbody>\n");
    for i in &r.report.instruments {
        let _ = writeln!(
            s,
            "<tr><th scope=\"row\">{} {}</th>{}{}{}{}{}{}{}{}{}{}</tr>",
            esc(&i.spacecraft),
            esc(&i.instrument.to_uppercase()),
            num(Some(i.times.offsets_s), 1),
            num(Some(i.times.tables_s), 1),
            num(Some(i.times.products_s), 1),
            int(i.orbits),
            int(i.days),
            int(i.products_written),
            int(i.products_skipped),
            int(i.blocks_fitted),
            int(i.blocks_reused),
            int(i.vectors)
        );
    }
    s.push_str("</tbody></table></div>\n");
    warnings(s, r);
    let params = serde_json::to_string_pretty(&r.parameters).unwrap_or_default();
    let _ = writeln!(
        s,
        "<details><summary>Parameters of the run</summary><pre>{}</pre></details>",
        esc(&params)
    );
    s.push_str("</section>\n");
}

/// Every warning, note and error of the run, in full.
fn warnings(s: &mut String, r: &RunRecord) {
    let mut lines: Vec<String> = Vec::new();
    for e in &r.report.errors {
        lines.push(format!("error: {e}"));
    }
    for i in &r.report.instruments {
        let who = format!("{} {}", i.spacecraft, i.instrument);
        for f in &i.inputs.rejected {
            for e in &f.errors {
                lines.push(format!("{who}: refused {}: {e}", f.path.display()));
            }
        }
        for w in &i.inputs.warnings {
            lines.push(format!("{who}: warning: {w}"));
        }
        for d in &i.uncertain_days {
            lines.push(format!(
                "{who}: {} {}: {} of {} samples flagged uncertain (bit 12, σ > {:.0} pT){}",
                d.level,
                d.date,
                d.uncertain,
                d.samples,
                d.threshold_nt * 1e3,
                if d.whole_roi_pass {
                    "; uncertain over a whole ROI pass"
                } else {
                    ""
                }
            ));
        }
        for n in &i.notes {
            lines.push(format!("{who}: note: {n}"));
        }
        for a in i.accounting.iter().filter(|a| !a.balanced) {
            lines.push(format!(
                "{who}: {}: the samples read and written do not balance",
                a.level
            ));
        }
    }
    let _ = writeln!(s, "<h3>Warnings, notes and errors ({})</h3>", lines.len());
    if lines.is_empty() {
        s.push_str("<p>None.</p>\n");
        return;
    }
    // Every line, folded when there are many and none is an error.
    let open = lines.len() <= 8 || !r.report.errors.is_empty();
    let _ = writeln!(
        s,
        "<details{}><summary>All {} lines</summary>\n<ul class=\"warnings\">",
        if open { " open" } else { "" },
        lines.len()
    );
    for l in lines {
        let _ = writeln!(s, "<li>{}</li>", esc(&l));
    }
    s.push_str("</ul>\n</details>\n");
}

fn instrument_section(s: &mut String, part: &InstrumentPart) {
    let o = &part.orbits;
    let (sc, inst) = (o.sc.to_string(), o.inst.as_str().to_string());
    let a = anchor(&sc, &inst);
    let marked = o.orbits.iter().filter(|r| !r.marks.is_empty()).count();
    let _ = writeln!(
        s,
        "<section class=\"instrument\" id=\"instrument-{a}\">\n<h2>{sc} {}</h2>",
        inst.to_uppercase()
    );
    let _ = writeln!(
        s,
        "<p>{} orbits, {marked} to check; {} final-table blocks; flags counted in the {} products.</p>",
        o.orbits.len(),
        o.blocks.len(),
        o.level.as_str()
    );
    for n in &o.notes {
        let _ = writeln!(s, "<p>Note: {}</p>", esc(n));
    }
    in_flight_table(s, &a, &o.in_flight);
    let _ = writeln!(s, "<h3>Orbits</h3>\n<div class=\"scroll\"><table class=\"orbits sortable\" id=\"orbits-{a}\"><caption>One row per orbit with a dynamic-offset product. Residual: rms of the good dynamic offsets about the final table; σ: the final table's largest 1σ; marks against the thresholds below.</caption>");
    s.push_str(&sort_head(&[
        "Orbit",
        "Start (UTC)",
        "Intervals",
        "Good",
        "Good (%)",
        "Rows",
        "Residual (pT)",
        "σ max (pT)",
        "Table − model (pT)",
        "Eclipses",
        "Jumps",
        "Samples",
        "Flagged",
        "Uncertain",
        "Status",
    ]));
    s.push_str("<tbody>\n");
    for r in &o.orbits {
        orbit_row(s, &a, r);
    }
    s.push_str("</tbody></table></div>\n");
    figures_of(s, part);
    s.push_str("</section>\n");
}

/// The in-flight parameters' change from the prior (docs/spin-harmonics.md).
fn in_flight_table(s: &mut String, a: &str, v: &[crate::pipeline::ParamChange]) {
    let Some(first) = v.first() else {
        return;
    };
    let _ = writeln!(
        s,
        "<h3>In-flight parameters</h3>\n<div class=\"scroll\"><table class=\"in-flight\" id=\"in-flight-{a}\"><caption>The final table's spin-harmonic values against the prior: in flight in {} of {} orbits; change at each orbit's reference T_S, the largest slope along T_S used, the median 1σ. The prior keeps the other parameters.</caption>",
        first.orbits_in_flight, first.orbits
    );
    s.push_str(&plain_head(&[
        "Value",
        "Prior",
        "Change from the prior",
        "Largest slope (per °C)",
        "σ (median)",
    ]));
    s.push_str("<tbody>\n");
    for p in v {
        let unit = if p.unit == "deg" { " °" } else { "" };
        let e = |x: Option<f64>| x.map_or("–".to_string(), |x| format!("{x:+.2e}{unit}"));
        let _ = writeln!(
            s,
            "<tr><th scope=\"row\">{}</th><td>{}</td><td>{} … {}</td><td>{:.2e}{unit}</td><td>{}</td></tr>",
            esc(&p.name),
            p.prior.map_or("–".to_string(), |x| format!("{x:.7}{unit}")),
            e(p.change_min),
            e(p.change_max),
            p.slope_max_abs,
            p.sigma_median.map_or("–".to_string(), |x| format!("{x:.2e}{unit}")),
        );
    }
    s.push_str("</tbody></table></div>\n");
}

fn orbit_row(s: &mut String, a: &str, r: &OrbitRow) {
    let good_pct = 100.0 * r.good as f64 / r.intervals.max(1) as f64;
    let ecl = r
        .eclipses
        .iter()
        .map(|e| {
            format!(
                "{} UTC, {:.1} h",
                e.start_utc.get(11..16).unwrap_or(&e.start_utc),
                e.duration_s / 3600.0
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
    let ecl_total: f64 = r.eclipses.iter().map(|e| e.duration_s).sum();
    let jumps = r
        .jumps
        .iter()
        .map(|j| {
            format!(
                "{} UTC, {:.0} pT",
                j.utc.get(11..16).unwrap_or(&j.utc),
                j.amplitude_pt
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
    let jump_max = r.jumps.iter().map(|j| j.amplitude_pt).fold(0.0, f64::max);
    let (class, status) = if r.marks.is_empty() {
        ("orbit", "ok".to_string())
    } else {
        ("orbit marked", format!("check: {}", r.marks.join("; ")))
    };
    let _ = writeln!(
        s,
        "<tr class=\"{class}\" id=\"orbit-{a}-{o}\" data-orbit=\"{o}\"><th scope=\"row\" data-value=\"{o}\">{o}</th><td data-value=\"{t}\">{start}</td>{}{}{}{}{}{}{}<td data-value=\"{ecl_total}\">{}</td><td data-value=\"{jump_max}\">{}</td>{}{}{}<td class=\"status\">{}</td></tr>",
        int(r.intervals),
        int(r.good),
        num(Some(good_pct), 0),
        r.rows.map_or_else(|| num(None, 0), int),
        num(r.residual_pt, 1),
        num(r.sigma_max_pt, 1),
        num(r.deviation_pt, 1),
        esc(&ecl),
        esc(&jumps),
        int(r.samples),
        int(r.flagged),
        int(r.uncertain),
        esc(&status),
        o = r.orbit,
        t = r.start,
        start = esc(&utc(r.start)),
    );
}

fn figures_of(s: &mut String, part: &InstrumentPart) {
    let f = &part.figures;
    s.push_str("<h3>Figures by final-table block</h3>\n");
    if f.figures.is_empty() {
        s.push_str("<p>No figures.</p>\n");
    }
    for e in &f.errors {
        let _ = writeln!(s, "<p>Figure not drawn: {}</p>", esc(e));
    }
    for b in &part.orbits.blocks {
        let figs: Vec<_> = f
            .figures
            .iter()
            .filter(|x| x.block_path == b.path)
            .collect();
        if figs.is_empty() {
            continue;
        }
        let name = b
            .first_day
            .map_or_else(|| "whole span".to_string(), |d| d.to_string());
        let _ = writeln!(
            s,
            "<h4>Block {name}: orbits {}, table v{} (<a href=\"../{}\">{}</a>)</h4>\n<div class=\"figs\">",
            esc(&span_text(&b.own_orbits)),
            esc(&b.version),
            href(&b.path),
            esc(b.path.rsplit('/').next().unwrap_or(&b.path))
        );
        for x in figs {
            let notes = if x.notes.is_empty() {
                String::new()
            } else {
                format!(" Notes: {}", x.notes.join("; "))
            };
            let _ = writeln!(
                s,
                "<figure><a href=\"{h}\"><img src=\"{h}\" alt=\"{}\" width=\"{}\" height=\"{}\"></a><figcaption>{} (full size: click).{}</figcaption></figure>",
                esc(&x.alt),
                x.width,
                x.height,
                esc(&x.kind),
                esc(&notes),
                h = href(&x.rel),
            );
        }
        s.push_str("</div>\n");
    }
}

fn span_text(v: &[i64]) -> String {
    match (v.first(), v.last()) {
        (Some(a), Some(z)) if a != z => format!("{a}–{z}"),
        (Some(a), _) => a.to_string(),
        _ => "none".into(),
    }
}

fn products_section(s: &mut String, p: &Products) {
    s.push_str("<section id=\"products\">\n<h2>Products</h2>\n");
    let _ = writeln!(
        s,
        "<p>{} current day products. Audit one (lineage with every file hashed again) with the command beside it.</p>",
        p.rows.len()
    );
    s.push_str("<div class=\"scroll\"><table class=\"sortable\" id=\"products\"><caption>Current L2pre and L2 products: version, the table blocks they were made with, SHA-256 of the file</caption>\n");
    s.push_str(&sort_head(&[
        "Product", "Level", "Format", "Day", "Version", "Tables", "SHA-256", "Audit", "This run",
    ]));
    s.push_str("<tbody>\n");
    for l in &p.rows {
        let r = &l.row;
        let name = r.path.rsplit('/').next().unwrap_or(&r.path);
        let tables = l
            .tables
            .iter()
            .map(|t| {
                format!(
                    "<a href=\"../{}\">{}</a> v{} ({})",
                    href(&t.path),
                    esc(&t.table_id),
                    esc(&t.version),
                    esc(&t.kind)
                )
            })
            .collect::<Vec<_>>()
            .join("<br>");
        let _ = writeln!(
            s,
            "<tr class=\"product\"><td><a href=\"../{}\">{}</a></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"hash\">{}</td><td><code>fgmcal audit {}</code></td><td>{}</td></tr>",
            href(&r.path),
            esc(name),
            esc(&r.kind),
            esc(&r.format),
            esc(r.day.as_deref().unwrap_or("")),
            esc(&r.version),
            tables,
            esc(&r.file_sha256),
            esc(&r.path),
            if l.written_now { "written" } else { "up to date" }
        );
    }
    s.push_str("</tbody></table></div>\n</section>\n");
}

fn changes_section(s: &mut String, p: &Page) {
    s.push_str("<section id=\"changes\">\n<h2>What changed since the previous run</h2>\n");
    let prods = p.products;
    let written: Vec<_> = prods.rows.iter().filter(|l| l.written_now).collect();
    let _ = writeln!(
        s,
        "<p>Run started {}: {} day products written, {} older versions superseded (moved to <code>superseded/</code>).</p>",
        esc(prods.run_started.as_deref().unwrap_or("(unknown)")),
        written.len(),
        prods.superseded.len()
    );
    if let Some(r) = p.record {
        s.push_str("<ul>\n");
        for i in &r.report.instruments {
            let _ = writeln!(
                s,
                "<li>{} {}: {} table blocks written, {} final blocks fitted, {} taken as stored; {} offsets products written, {} up to date.</li>",
                esc(&i.spacecraft),
                esc(&i.instrument.to_uppercase()),
                i.tables_written,
                i.blocks_fitted,
                i.blocks_reused,
                i.offsets_written,
                i.offsets_skipped
            );
        }
        s.push_str("</ul>\n");
    }
    if !prods.superseded.is_empty() {
        s.push_str("<div class=\"scroll\"><table id=\"superseded\"><caption>Superseded by this run</caption>\n");
        s.push_str(&plain_head(&["Old version", "Replaced by"]));
        s.push_str("<tbody>\n");
        for (old, new) in &prods.superseded {
            let _ = writeln!(
                s,
                "<tr><td><a href=\"../{}\">{}</a></td><td><a href=\"../{}\">{}</a></td></tr>",
                href(old),
                esc(old),
                href(new),
                esc(new)
            );
        }
        s.push_str("</tbody></table></div>\n");
    }
    s.push_str("<p>The next run's plan, file by file with the reasons: <code>fgmcal stale --out OUT</code>; two trees compared: <code>fgmcal diff</code>.</p>\n</section>\n");
}

fn thresholds_section(s: &mut String, th: &Thresholds) {
    s.push_str("<section id=\"thresholds\">\n<h2>Thresholds</h2>\n<div class=\"scroll\"><table id=\"threshold-table\"><caption>An orbit's row is marked (status \"check: …\") when any of these holds</caption>\n");
    s.push_str(&plain_head(&["What", "Marked when"]));
    s.push_str("<tbody>\n");
    let rows = [
        (
            "Good intervals",
            format!(
                "fewer than {} good, or under {:.0} % of the orbit's",
                th.min_good_intervals,
                100.0 * th.min_good_fraction
            ),
        ),
        (
            "Residual",
            format!(
                "rms of (good dynamic offset − final table) over {:.0} × the median orbit's of the instrument, and over {:.0} pT",
                th.residual_rel, th.residual_floor_pt
            ),
        ),
        ("σ max", format!("over {:.0} pT", th.sigma_pt)),
        (
            "Table − model",
            format!("over {:.1} pT", th.deviation_pt),
        ),
        (
            "Uncertain samples",
            "any sample with flag bit 12".to_string(),
        ),
    ];
    for (k, v) in rows {
        let _ = writeln!(
            s,
            "<tr><th scope=\"row\">{}</th><td>{}</td></tr>",
            esc(k),
            esc(&v)
        );
    }
    s.push_str("</tbody></table></div>\n</section>\n");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_and_hrefs() {
        assert_eq!(
            esc("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
        assert_eq!(href("mms1/afg/cal/a b#.csv"), "mms1/afg/cal/a%20b%23.csv");
    }
}
