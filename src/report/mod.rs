//! Reports as a folder: `index.md` and a self-contained `index.html` with
//! the same content, written from one list of sections. Figures are SVG
//! files in the folder; the Markdown links them, the HTML inlines them.
//!
//! Text blocks are plain text in which `backticks` mark code; both writers
//! escape everything else.

pub mod plot;

use crate::diag::{Error, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A piece of a section.
#[derive(Clone, Debug)]
pub enum Block {
    /// A paragraph; `code` spans in backticks.
    Text(String),
    /// A bulleted list of paragraphs.
    List(Vec<String>),
    /// Preformatted text (program output, equations, diagnostics).
    Code(String),
    /// A table: header cells and rows (cells are plain text with `code`).
    Table {
        header: Vec<String>,
        rows: Vec<Vec<String>>,
    },
    /// An SVG file in the report folder (path relative to it), with a caption.
    Figure { file: String, caption: String },
}

/// A titled section of the report.
#[derive(Clone, Debug)]
pub struct Section {
    pub title: String,
    pub blocks: Vec<Block>,
}

impl Section {
    pub fn new(title: impl Into<String>) -> Section {
        Section {
            title: title.into(),
            blocks: Vec::new(),
        }
    }
    pub fn text(&mut self, t: impl Into<String>) -> &mut Section {
        self.blocks.push(Block::Text(t.into()));
        self
    }
    pub fn code(&mut self, t: impl Into<String>) -> &mut Section {
        self.blocks.push(Block::Code(t.into()));
        self
    }
    pub fn list(&mut self, items: Vec<String>) -> &mut Section {
        self.blocks.push(Block::List(items));
        self
    }
    pub fn table(&mut self, header: Vec<String>, rows: Vec<Vec<String>>) -> &mut Section {
        self.blocks.push(Block::Table { header, rows });
        self
    }
    pub fn figure(&mut self, file: impl Into<String>, caption: impl Into<String>) -> &mut Section {
        self.blocks.push(Block::Figure {
            file: file.into(),
            caption: caption.into(),
        });
        self
    }
}

/// A whole report: a title, an introduction and numbered sections.
#[derive(Clone, Debug, Default)]
pub struct Report {
    pub title: String,
    pub intro: Vec<Block>,
    pub sections: Vec<Section>,
}

impl Report {
    /// The report as Markdown (figures as image links).
    pub fn markdown(&self) -> String {
        let mut o = String::new();
        let _ = writeln!(o, "# {}\n", self.title);
        for b in &self.intro {
            md_block(&mut o, b);
        }
        if self.sections.len() > 1 {
            for (i, s) in self.sections.iter().enumerate() {
                let _ = writeln!(o, "{}. [{}](#{})", i + 1, s.title, anchor(i, &s.title));
            }
            o.push('\n');
        }
        for (i, s) in self.sections.iter().enumerate() {
            let _ = writeln!(
                o,
                "<a id=\"{}\"></a>\n\n## {}. {}\n",
                anchor(i, &s.title),
                i + 1,
                s.title
            );
            for b in &s.blocks {
                md_block(&mut o, b);
            }
        }
        o
    }

    /// The report as one HTML page; figures are read from `dir` and inlined.
    pub fn html(&self, dir: &Path) -> Result<String> {
        let mut o = String::new();
        let _ = writeln!(
            o,
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{}</title>\n<style>\n{}</style>\n</head>\n<body>\n<main>",
            esc(&self.title),
            CSS
        );
        let _ = writeln!(o, "<h1>{}</h1>", esc(&self.title));
        for b in &self.intro {
            html_block(&mut o, b, dir)?;
        }
        if self.sections.len() > 1 {
            o.push_str("<nav><ol>\n");
            for (i, s) in self.sections.iter().enumerate() {
                let _ = writeln!(
                    o,
                    "<li><a href=\"#{}\">{}</a></li>",
                    anchor(i, &s.title),
                    inline_html(&s.title)
                );
            }
            o.push_str("</ol></nav>\n");
        }
        for (i, s) in self.sections.iter().enumerate() {
            let _ = writeln!(
                o,
                "<section id=\"{}\">\n<h2>{}. {}</h2>",
                anchor(i, &s.title),
                i + 1,
                inline_html(&s.title)
            );
            for b in &s.blocks {
                html_block(&mut o, b, dir)?;
            }
            o.push_str("</section>\n");
        }
        o.push_str("</main>\n</body>\n</html>\n");
        Ok(o)
    }

    /// Writes `index.md` and `index.html` into `dir` (which must hold the
    /// figures already); returns their paths.
    pub fn write(&self, dir: &Path) -> Result<(PathBuf, PathBuf)> {
        let md = dir.join("index.md");
        let html = dir.join("index.html");
        write_file(&md, &self.markdown())?;
        write_file(&html, &self.html(dir)?)?;
        Ok((md, html))
    }
}

/// Writes a file with an error that names it.
pub fn write_file(path: &Path, text: &str) -> Result<()> {
    crate::outfile::write(path, text)
}

const CSS: &str = "body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; line-height: 1.45; color: #1b1b1b; background: #fff; }
main { max-width: 62rem; margin: 1.5rem auto; padding: 0 1rem; }
h1 { font-size: 1.8rem; } h2 { margin-top: 2.2rem; border-bottom: 1px solid #ddd; padding-bottom: .2rem; }
pre { background: #f6f8fa; border: 1px solid #e1e4e8; padding: .7rem; overflow-x: auto; font-size: .82rem; line-height: 1.3; }
code { font-family: ui-monospace, 'SFMono-Regular', Menlo, Consolas, monospace; }
p code, li code, td code { background: #f2f2f2; padding: 0 .2em; border-radius: 3px; }
table { border-collapse: collapse; margin: .8rem 0; font-size: .92rem; }
th, td { border: 1px solid #ccc; padding: .25rem .6rem; text-align: left; }
th { background: #f2f2f2; } .num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1.2rem 0; } figure svg { max-width: 100%; height: auto; display: block; }
figcaption { font-size: .9rem; color: #444; margin-top: .3rem; }
";

/// A stable id for section `i`.
fn anchor(i: usize, title: &str) -> String {
    let slug: String = title
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect::<String>()
        .split('-')
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join("-");
    format!("s{}-{slug}", i + 1)
}

/// Which columns hold only numbers (right-aligned).
fn numeric_columns(n: usize, rows: &[Vec<String>]) -> Vec<bool> {
    (0..n)
        .map(|i| {
            !rows.is_empty()
                && rows
                    .iter()
                    .all(|r| r.get(i).is_some_and(|c| c.trim().parse::<f64>().is_ok()))
        })
        .collect()
}

fn md_block(o: &mut String, b: &Block) {
    match b {
        Block::Text(t) => {
            let _ = writeln!(o, "{t}\n");
        }
        Block::List(items) => {
            for it in items {
                let _ = writeln!(o, "- {it}");
            }
            o.push('\n');
        }
        Block::Code(t) => {
            // A fence longer than any run of backticks in the text.
            let longest = t.split(|c| c != '`').map(str::len).max().unwrap_or(0);
            let fence = "`".repeat(longest.max(2) + 1);
            let _ = writeln!(o, "{fence}text\n{}\n{fence}\n", t.trim_end_matches('\n'));
        }
        Block::Table { header, rows } => {
            let cell = |c: &String| c.replace('|', "\\|").replace('\n', " ");
            let _ = writeln!(
                o,
                "| {} |",
                header.iter().map(cell).collect::<Vec<_>>().join(" | ")
            );
            let num = numeric_columns(header.len(), rows);
            let _ = writeln!(
                o,
                "|{}",
                num.iter()
                    .map(|&n| if n { "---:|" } else { "---|" })
                    .collect::<String>()
            );
            for r in rows {
                let _ = writeln!(
                    o,
                    "| {} |",
                    r.iter().map(cell).collect::<Vec<_>>().join(" | ")
                );
            }
            o.push('\n');
        }
        Block::Figure { file, caption } => {
            let _ = writeln!(
                o,
                "![{}]({file})\n\n*{caption}*\n",
                caption.replace(['[', ']'], "")
            );
        }
    }
}

fn html_block(o: &mut String, b: &Block, dir: &Path) -> Result<()> {
    match b {
        Block::Text(t) => {
            let _ = writeln!(o, "<p>{}</p>", inline_html(t));
        }
        Block::List(items) => {
            o.push_str("<ul>\n");
            for it in items {
                let _ = writeln!(o, "<li>{}</li>", inline_html(it));
            }
            o.push_str("</ul>\n");
        }
        Block::Code(t) => {
            let _ = writeln!(
                o,
                "<pre><code>{}</code></pre>",
                esc(t.trim_end_matches('\n'))
            );
        }
        Block::Table { header, rows } => {
            let num = numeric_columns(header.len(), rows);
            o.push_str("<table>\n<thead><tr>");
            for (i, h) in header.iter().enumerate() {
                let class = if num.get(i) == Some(&true) {
                    " class=\"num\""
                } else {
                    ""
                };
                let _ = write!(o, "<th{class}>{}</th>", inline_html(h));
            }
            o.push_str("</tr></thead>\n<tbody>\n");
            for r in rows {
                o.push_str("<tr>");
                for (i, c) in r.iter().enumerate() {
                    let class = if num.get(i) == Some(&true) {
                        " class=\"num\""
                    } else {
                        ""
                    };
                    let _ = write!(o, "<td{class}>{}</td>", inline_html(c));
                }
                o.push_str("</tr>\n");
            }
            o.push_str("</tbody>\n</table>\n");
        }
        Block::Figure { file, caption } => {
            let path = dir.join(file);
            let svg = std::fs::read_to_string(&path).map_err(|e| {
                Error::msg(format!("{}: cannot read the figure: {e}", path.display()))
            })?;
            // Inline the <svg> element itself, without any XML prologue.
            let start = svg
                .find("<svg")
                .ok_or_else(|| Error::msg(format!("{}: not an SVG file", path.display())))?;
            let _ = writeln!(
                o,
                "<figure>\n{}\n<figcaption>{} (<a href=\"{}\">{}</a>)</figcaption>\n</figure>",
                svg[start..].trim_end(),
                inline_html(caption),
                esc(file),
                esc(file)
            );
        }
    }
    Ok(())
}

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            c => o.push(c),
        }
    }
    o
}

/// Escapes text for HTML, turning `backtick` spans into `<code>`.
fn inline_html(s: &str) -> String {
    let parts: Vec<&str> = s.split('`').collect();
    // An unmatched backtick stays literal.
    if parts.len().is_multiple_of(2) {
        return esc(s);
    }
    let mut o = String::new();
    for (i, p) in parts.iter().enumerate() {
        if i % 2 == 1 {
            let _ = write!(o, "<code>{}</code>", esc(p));
        } else {
            o.push_str(&esc(p));
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report() -> Report {
        let mut s = Section::new("First part");
        s.text("uses `a < b` & more")
            .code("x' = v\n``` fence")
            .table(
                vec!["name".into(), "value".into()],
                vec![vec!["`k|m`".into(), "1".into()]],
            );
        Report {
            title: "T".into(),
            intro: vec![Block::Text("hello".into())],
            sections: vec![s, Section::new("Two")],
        }
    }

    #[test]
    fn markdown_and_html_carry_the_same_text() {
        let r = report();
        let md = r.markdown();
        assert!(md.contains("## 1. First part"));
        assert!(md.contains("````text\nx' = v\n``` fence\n````"), "{md}");
        assert!(md.contains("| `k\\|m` | 1 |"), "{md}");
        let html = r.html(Path::new(".")).unwrap();
        assert!(
            html.contains("<p>uses <code>a &lt; b</code> &amp; more</p>"),
            "{html}"
        );
        assert!(html.contains("<td><code>k|m</code></td>"));
        assert!(html.contains("href=\"#s2-two\""));
    }

    #[test]
    fn missing_figure_is_an_error() {
        let mut s = Section::new("F");
        s.figure("no/such.svg", "c");
        let r = Report {
            sections: vec![s],
            ..Report::default()
        };
        let e = r.html(Path::new("/nonexistent")).unwrap_err();
        assert!(e.message().contains("no/such.svg"), "{}", e.message());
    }
}
