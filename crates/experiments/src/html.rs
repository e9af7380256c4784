//! A result directory's report as one self-contained HTML page: the provenance, the tables
//! (sortable by a click on a column's header), the figures' SVGs inline and links to the files
//! beside it. No server, no network, no script from elsewhere: the page opens from the disk.
//!
//! The page records what a browser test reads back (ci/browser-check.py): `data-loaded` on the
//! body once the page has loaded, `data-figures` the rendered width and height of every figure
//! (a JSON list), and `data-errors` every script error and `console.error` message.
//!
//! ```
//! use experiments::html::{Block, Page, page};
//! let p = Page {
//!     title: "quadpinn run 1",
//!     provenance: &[("config", "configs/star.toml".into())],
//!     blocks: &[
//!         Block::Figure {
//!             file: "summary.svg".into(),
//!             caption: "Summary".into(),
//!             svg: "<svg width=\"10\" height=\"10\"></svg>".into(),
//!         },
//!         Block::Table { caption: "MAE".into(), markdown: "| model | x |\n| --- | --- |\n| PID | 0.1 |\n".into() },
//!     ],
//!     files: &["metrics.csv".into()],
//! };
//! let html = page(&p);
//! assert!(html.contains("<td>PID</td>") && html.contains("<svg width=\"10\""));
//! ```

/// A part of a report page.
#[derive(Debug, Clone)]
pub enum Block {
    /// A Markdown pipe table under a heading (sortable in the page).
    Table {
        /// The heading.
        caption: String,
        /// The table.
        markdown: String,
    },
    /// A figure, its SVG inline, its caption linking to its file.
    Figure {
        /// The SVG file beside the page.
        file: String,
        /// The caption.
        caption: String,
        /// The SVG text.
        svg: String,
    },
}

/// What a report page shows.
#[derive(Debug, Clone, Copy)]
pub struct Page<'a> {
    /// The page's title and heading.
    pub title: &'a str,
    /// Provenance: (what, value), e.g. config, vehicle, seed, git revision, times.
    pub provenance: &'a [(&'a str, String)],
    /// Tables and figures, in the page's order.
    pub blocks: &'a [Block],
    /// Other files of the directory to link to (relative names).
    pub files: &'a [String],
}

/// Escapes text for HTML.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

/// A Markdown pipe table (a header row, a `---` row, body rows) as an HTML table; lines that are
/// not table rows are left out.
pub fn markdown_table(md: &str) -> String {
    let rows: Vec<Vec<String>> = md
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with('|'))
        .map(|l| l.trim_matches('|').split('|').map(|c| c.trim().to_string()).collect())
        .collect();
    let is_rule =
        |r: &Vec<String>| r.iter().all(|c| !c.is_empty() && c.chars().all(|ch| matches!(ch, '-' | ':')));
    let mut out = String::from("<table class=\"sortable\">\n");
    let mut body = false;
    for (i, r) in rows.iter().enumerate() {
        if is_rule(r) {
            continue;
        }
        let tag = if i == 0 { "th" } else { "td" };
        if i == 0 {
            out.push_str("<thead>");
        } else if !body {
            out.push_str("<tbody>\n");
            body = true;
        }
        out.push_str("<tr>");
        for c in r {
            out.push_str(&format!("<{tag}>{}</{tag}>", escape(c)));
        }
        out.push_str("</tr>");
        out.push_str(if i == 0 { "</thead>\n" } else { "\n" });
    }
    if body {
        out.push_str("</tbody>\n");
    }
    out.push_str("</table>\n");
    out
}

/// Markdown with `#` headings split into (heading, text under it) pairs; text before the first
/// heading has the heading `default`.
pub fn sections(md: &str, default: &str) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = Vec::new();
    for line in md.lines() {
        if let Some(h) = line.strip_prefix('#') {
            out.push((h.trim_start_matches('#').trim().to_string(), String::new()));
        } else {
            if out.is_empty() {
                out.push((default.to_string(), String::new()));
            }
            let last = out.last_mut().expect("a section");
            last.1.push_str(line);
            last.1.push('\n');
        }
    }
    out.retain(|(_, text)| text.lines().any(|l| l.trim_start().starts_with('|')));
    out
}

/// The tables of Markdown with `#` headings ([`sections`]) as table blocks, each under its heading.
pub fn table_blocks(md: &str, default: &str) -> Vec<Block> {
    sections(md, default).into_iter().map(|(caption, markdown)| Block::Table { caption, markdown }).collect()
}

/// The SVG of a figure as an inline element (an XML declaration, if any, dropped).
fn inline_svg(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em auto;max-width:1500px;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:14px}th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f3f3;cursor:pointer}td:first-child,th:first-child{text-align:left}
figure{margin:2em 0}figure svg{max-width:100%;height:auto;display:block}figcaption{font-weight:bold;margin-bottom:.5em}
dl{display:grid;grid-template-columns:max-content auto;gap:2px 1em}dt{font-weight:bold}";

/// Sorting by a header click (numbers as numbers), and what the browser test reads.
const SCRIPT: &str = "(function(){var b=document.body;function err(m){b.dataset.errors=(b.dataset.errors||'')+m+'\\n';}
window.addEventListener('error',function(e){err(e.message);});var ce=console.error;console.error=function(){err(Array.prototype.join.call(arguments,' '));ce.apply(console,arguments);};
document.querySelectorAll('table.sortable').forEach(function(t){var h=t.tHead;if(!h)return;Array.prototype.forEach.call(h.rows[0].cells,function(th,i){th.addEventListener('click',function(){
var tb=t.tBodies[0],rs=Array.prototype.slice.call(tb.rows),asc=th.dataset.asc!=='1';th.dataset.asc=asc?'1':'0';
rs.sort(function(a,c){var x=a.cells[i].textContent,y=c.cells[i].textContent,nx=parseFloat(x),ny=parseFloat(y);var r=(isNaN(nx)||isNaN(ny))?x.localeCompare(y):nx-ny;return asc?r:-r;});
rs.forEach(function(r){tb.appendChild(r);});});});});
window.addEventListener('load',function(){var f=Array.prototype.map.call(document.querySelectorAll('figure svg'),function(s){var r=s.getBoundingClientRect();return [Math.round(r.width),Math.round(r.height)];});
b.dataset.figures=JSON.stringify(f);b.dataset.loaded='1';});})();";

/// The page (see the module docs).
pub fn page(p: &Page<'_>) -> String {
    let mut out = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{}</h1>\n<dl>\n",
        escape(p.title),
        escape(p.title)
    );
    for (k, v) in p.provenance {
        out.push_str(&format!("<dt>{}</dt><dd>{}</dd>\n", escape(k), escape(v)));
    }
    out.push_str("</dl>\n");
    for block in p.blocks {
        match block {
            Block::Table { caption, markdown } => {
                out.push_str(&format!("<h2>{}</h2>\n", escape(caption)));
                out.push_str(&markdown_table(markdown));
            }
            Block::Figure { file, caption, svg } => out.push_str(&format!(
                "<figure id=\"{}\"><figcaption>{} (<a href=\"{}\">{}</a>)</figcaption>\n{}\n</figure>\n",
                escape(file),
                escape(caption),
                escape(file),
                escape(file),
                inline_svg(svg)
            )),
        }
    }
    if !p.files.is_empty() {
        out.push_str("<h2>Files</h2>\n<ul>\n");
        for f in p.files {
            out.push_str(&format!("<li><a href=\"{}\">{}</a></li>\n", escape(f), escape(f)));
        }
        out.push_str("</ul>\n");
    }
    out.push_str(&format!("<script>{SCRIPT}</script>\n</body>\n</html>\n"));
    out
}
