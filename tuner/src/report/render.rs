//! The report as blocks, rendered to Markdown and to self-contained HTML (SVGs inlined).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;

/// One block of the report.
pub enum Block {
    /// A heading of this level.
    H(u8, String),
    /// A paragraph (`code` and **bold** allowed).
    P(String),
    /// A table: header and rows.
    Table(Vec<String>, Vec<Vec<String>>),
    /// An image of the run folder and its caption.
    Img(String, String),
}

/// The report as Markdown.
pub fn render_md(doc: &[Block]) -> String {
    let mut s = String::new();
    for b in doc {
        match b {
            Block::H(l, t) => {
                let _ = writeln!(s, "{} {t}\n", "#".repeat(*l as usize));
            }
            Block::P(t) => {
                let _ = writeln!(s, "{t}\n");
            }
            Block::Table(h, rows) => {
                let _ = writeln!(s, "| {} |", h.join(" | "));
                let _ = writeln!(s, "|{}|", vec!["---"; h.len()].join("|"));
                for r in rows {
                    let _ = writeln!(s, "| {} |", r.join(" | "));
                }
                s.push('\n');
            }
            Block::Img(file, cap) => {
                let _ = writeln!(s, "![{cap}]({file})\n\n*{cap}*\n");
            }
        }
    }
    s
}

fn esc(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn inline_md(t: &str) -> String {
    // `code` and **bold** only
    let mut out = String::new();
    let mut code = false;
    for (i, part) in esc(t).split('`').enumerate() {
        if i > 0 {
            out.push_str(if code { "</code>" } else { "<code>" });
            code = !code;
        }
        out.push_str(part);
    }
    let mut res = String::new();
    for (i, part) in out.split("**").enumerate() {
        if i > 0 {
            res.push_str(if i % 2 == 1 { "<b>" } else { "</b>" });
        }
        res.push_str(part);
    }
    res
}

/// The report as HTML, with the SVG plots of `dir` inlined.
pub fn render_html(doc: &[Block], dir: &Path, name: &str) -> anyhow::Result<String> {
    let mut s = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>ehatune report: {}</title>\n<style>body{{font-family:sans-serif;max-width:960px;margin:2em auto;color:#222}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #bbb;padding:4px 8px;text-align:right}}th{{background:#f2f2f2}}figure{{margin:1.5em 0}}figcaption{{color:#555;font-style:italic}}code{{background:#f4f4f4;padding:0 3px}}</style></head><body>\n",
        esc(name)
    );
    for b in doc {
        match b {
            Block::H(l, t) => {
                let _ = writeln!(s, "<h{l}>{}</h{l}>", inline_md(t));
            }
            Block::P(t) => {
                let _ = writeln!(s, "<p>{}</p>", inline_md(t));
            }
            Block::Table(h, rows) => {
                s.push_str("<table><tr>");
                for x in h {
                    let _ = write!(s, "<th>{}</th>", inline_md(x));
                }
                s.push_str("</tr>\n");
                for r in rows {
                    s.push_str("<tr>");
                    for x in r {
                        let _ = write!(s, "<td>{}</td>", inline_md(x));
                    }
                    s.push_str("</tr>\n");
                }
                s.push_str("</table>\n");
            }
            Block::Img(file, cap) => {
                let svg = std::fs::read_to_string(dir.join(file))
                    .with_context(|| format!("cannot read {}", dir.join(file).display()))?;
                let svg = svg.trim_start_matches(|c| c != '<');
                let svg = if svg.starts_with("<?xml") {
                    svg.split_once("?>").map(|x| x.1).unwrap_or(svg)
                } else {
                    svg
                };
                let _ = writeln!(
                    s,
                    "<figure>{svg}<figcaption>{}</figcaption></figure>",
                    inline_md(cap)
                );
            }
        }
    }
    s.push_str("</body></html>\n");
    Ok(s)
}
