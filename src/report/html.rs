//! One self-contained HTML report: inline CSS, inline SVG figures, no scripts, fonts or network.
//!
//! [`Report::to_html`] gives the page; [`Report::write`] also saves every figure as
//! `figures/<file_stem>.svg` beside it, so that documentation can embed the same pictures.
//! All text (titles, paragraphs, captions, table cells) is escaped; figure SVG markup is inserted
//! as it is, so it must come from [`crate::report::plot`] or another trusted source.

use std::collections::HashSet;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use super::ReportError;
use super::table::{Table, escape_html};

/// A report: a title, an introduction and numbered sections.
///
/// ```
/// use mmnarx::report::html::{Block, Report, Section};
///
/// let report = Report {
///     title: "Engine AFR".into(),
///     intro: "Closed-loop results.".into(),
///     sections: vec![Section {
///         heading: "Summary".into(),
///         blocks: vec![Block::Paragraph("λ stayed within ±10 %.".into())],
///     }],
/// };
/// let html = report.to_html();
/// assert!(html.starts_with("<!DOCTYPE html>") && html.contains("Summary"));
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// Page title and top heading.
    pub title: String,
    /// Text under the title; blank lines separate paragraphs.
    pub intro: String,
    /// Sections, listed in the table of contents.
    pub sections: Vec<Section>,
}

/// A headed section of a [`Report`].
///
/// ```
/// use mmnarx::report::html::{Block, Report, Section};
///
/// let data = Section { heading: "Data".into(), blocks: vec![Block::Preformatted("n = 1000".into())] };
/// let fit = Section { heading: "Fit".into(), blocks: vec![] };
/// let html = Report { sections: vec![data, fit], ..Report::default() }.to_html();
/// assert!(html.contains("<h2>1. Data</h2>") && html.contains("<h2>2. Fit</h2>"));
/// assert!(html.contains("<li><a href=\"#sec-2\">Fit</a></li>")); // the table of contents
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Section {
    /// Section heading (numbered in the page).
    pub heading: String,
    /// Content, in order.
    pub blocks: Vec<Block>,
}

/// One piece of section content.
///
/// ```
/// use mmnarx::report::html::{Block, Report, Section};
/// use mmnarx::report::table::Table;
///
/// let blocks = vec![
///     Block::Paragraph("Text; blank lines\n\nseparate paragraphs.".into()),
///     Block::Table(Table::default()),
///     Block::Preformatted("a < b".into()),
/// ];
/// let section = Section { heading: "Notes".into(), blocks };
/// let html = Report { sections: vec![section], ..Report::default() }.to_html();
/// assert!(html.contains("<pre>a &lt; b</pre>"));
/// assert!(html.contains("Table 1."));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    /// Plain text (escaped); blank lines separate paragraphs.
    Paragraph(String),
    /// An SVG figure, numbered, with a caption.
    Figure {
        /// SVG markup, inserted verbatim (from [`crate::report::plot`]).
        svg: String,
        /// Caption (escaped).
        caption: String,
        /// File name without extension for [`Report::write`]: `A-Z a-z 0-9 _ - .`, no leading
        /// dot, unique within the report.
        file_stem: String,
    },
    /// A table, numbered, with its caption.
    Table(Table),
    /// Monospaced text kept as it is (escaped), e.g. a terminal table or a command line.
    Preformatted(String),
}

const CSS: &str = "\
:root{color-scheme:light}
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,'DejaVu Sans',Helvetica,Arial,sans-serif;
 color:#222;background:#fff;line-height:1.55;max-width:58rem;margin:2rem auto;padding:0 1.25rem}
h1{font-size:1.9rem;line-height:1.2;margin:0 0 .75rem}
h2{font-size:1.35rem;margin:2.2rem 0 .6rem;padding-bottom:.2rem;border-bottom:1px solid #ddd}
p{margin:.6rem 0}
a{color:#0b5cad}
nav.toc{background:#f7f7f7;border:1px solid #e3e3e3;border-radius:4px;padding:.6rem 1.2rem;margin:1.2rem 0}
nav.toc h2{font-size:1rem;margin:.2rem 0;border:0}
nav.toc ol{margin:.2rem 0;padding-left:1.4rem}
figure{margin:1.4rem 0;break-inside:avoid;page-break-inside:avoid}
figure svg{display:block;max-width:100%;height:auto;margin:0 auto}
figcaption,caption{font-size:.92rem;color:#444;margin:.4rem 0}
figcaption{text-align:center}
caption{caption-side:top;text-align:left}
.label{font-weight:600}
table{border-collapse:collapse;margin:1.2rem 0;font-size:.92rem;break-inside:avoid;page-break-inside:avoid}
th,td{padding:.25rem .7rem;border-bottom:1px solid #e3e3e3;text-align:left;vertical-align:top}
thead th{border-bottom:2px solid #999}
tbody tr:nth-child(even){background:#fafafa}
.num{text-align:right;font-variant-numeric:tabular-nums}
pre{background:#f6f8fa;border:1px solid #e3e3e3;border-radius:4px;padding:.7rem;overflow-x:auto;
 font-family:'DejaVu Sans Mono',Menlo,Consolas,monospace;font-size:.85rem;line-height:1.4}
footer{margin-top:3rem;font-size:.8rem;color:#777}
@media print{body{max-width:none;margin:0;font-size:10.5pt}a{color:inherit;text-decoration:none}
 pre{white-space:pre-wrap}h2{break-after:avoid;page-break-after:avoid}}
";

impl Report {
    /// The whole report as one HTML5 document: inline stylesheet, a table of contents, numbered
    /// sections, figures and tables, and escaped text. Opens offline and prints cleanly.
    ///
    /// ```
    /// use mmnarx::report::html::{Block, Report, Section};
    ///
    /// let report = Report {
    ///     title: "R".into(),
    ///     intro: String::new(),
    ///     sections: vec![Section {
    ///         heading: "Fig".into(),
    ///         blocks: vec![Block::Figure {
    ///             svg: "<svg xmlns=\"http://www.w3.org/2000/svg\"></svg>".into(),
    ///             caption: "<script>alert(1)</script>".into(),
    ///             file_stem: "fig".into(),
    ///         }],
    ///     }],
    /// };
    /// let html = report.to_html();
    /// assert!(html.contains("Figure 1."));
    /// assert!(!html.contains("<script>"));
    /// ```
    pub fn to_html(&self) -> String {
        let mut out =
            String::with_capacity(4096 + self.figures().map(|(svg, _)| svg.len()).sum::<usize>());
        let title = escape_html(&self.title);
        let _ = write!(
            out,
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
             <title>{title}</title>\n<style>\n{CSS}</style>\n</head>\n<body>\n<main>\n\
             <h1>{title}</h1>\n"
        );
        push_paragraphs(&mut out, &self.intro);
        if !self.sections.is_empty() {
            out.push_str("<nav class=\"toc\">\n<h2>Contents</h2>\n<ol>\n");
            for (i, s) in self.sections.iter().enumerate() {
                let _ = writeln!(
                    out,
                    "<li><a href=\"#sec-{}\">{}</a></li>",
                    i + 1,
                    escape_html(&s.heading)
                );
            }
            out.push_str("</ol>\n</nav>\n");
        }
        let (mut figure_no, mut table_no) = (0, 0);
        for (i, s) in self.sections.iter().enumerate() {
            let n = i + 1;
            let _ = writeln!(
                out,
                "<section id=\"sec-{n}\">\n<h2>{n}. {}</h2>",
                escape_html(&s.heading)
            );
            for block in &s.blocks {
                match block {
                    Block::Paragraph(text) => push_paragraphs(&mut out, text),
                    Block::Figure { svg, caption, .. } => {
                        figure_no += 1;
                        let _ = write!(
                            out,
                            "<figure id=\"fig-{figure_no}\">\n{}\n<figcaption>\
                             <span class=\"label\">Figure {figure_no}.</span> {}</figcaption>\n\
                             </figure>\n",
                            svg.trim(),
                            escape_html(caption)
                        );
                    }
                    Block::Table(table) => {
                        table_no += 1;
                        let numbered = Table {
                            caption: if table.caption.is_empty() {
                                format!("Table {table_no}.")
                            } else {
                                format!("Table {table_no}. {}", table.caption)
                            },
                            ..table.clone()
                        };
                        out.push_str(&numbered.to_html());
                    }
                    Block::Preformatted(text) => {
                        let _ = writeln!(out, "<pre>{}</pre>", escape_html(text));
                    }
                }
            }
            out.push_str("</section>\n");
        }
        let _ = write!(
            out,
            "</main>\n<footer>Generated by mmnarx {}.</footer>\n</body>\n</html>\n",
            env!("CARGO_PKG_VERSION")
        );
        out
    }

    /// Writes `dir/report.html` and every figure as `dir/figures/<file_stem>.svg`, creating the
    /// directories, and returns the path of `report.html`. File stems are checked before
    /// anything is written.
    ///
    /// # Errors
    /// [`ReportError::InvalidFileStem`], [`ReportError::DuplicateFileStem`], or
    /// [`ReportError::Io`] naming the directory or file that could not be written.
    ///
    /// ```
    /// use mmnarx::report::html::{Block, Report, Section};
    ///
    /// let dir = std::env::temp_dir().join(format!("mmnarx-doc-write-{}", std::process::id()));
    /// let report = Report {
    ///     title: "R".into(),
    ///     intro: String::new(),
    ///     sections: vec![Section {
    ///         heading: "S".into(),
    ///         blocks: vec![Block::Figure { svg: "<svg></svg>".into(), caption: "c".into(), file_stem: "step".into() }],
    ///     }],
    /// };
    /// let page = report.write(&dir)?;
    /// assert!(page.ends_with("report.html"));
    /// assert!(dir.join("figures/step.svg").is_file());
    /// # std::fs::remove_dir_all(&dir).ok();
    /// # Ok::<(), mmnarx::report::ReportError>(())
    /// ```
    pub fn write(&self, dir: &Path) -> Result<PathBuf, ReportError> {
        let mut seen = HashSet::new();
        for (_, stem) in self.figures() {
            if !valid_stem(stem) {
                return Err(ReportError::InvalidFileStem {
                    stem: stem.to_string(),
                });
            }
            if !seen.insert(stem) {
                return Err(ReportError::DuplicateFileStem {
                    stem: stem.to_string(),
                });
            }
        }
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| ReportError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        if !seen.is_empty() {
            let figures = dir.join("figures");
            std::fs::create_dir_all(&figures).map_err(io(&figures))?;
            for (svg, stem) in self.figures() {
                let path = figures.join(format!("{stem}.svg"));
                crate::output_file::write(&path, |out| out.write_all(svg.as_bytes()))
                    .map_err(io(&path))?;
            }
        }
        let page = dir.join("report.html");
        let html = self.to_html();
        crate::output_file::write(&page, |out| out.write_all(html.as_bytes()))
            .map_err(io(&page))?;
        Ok(page)
    }

    /// Every figure's SVG and file stem, in order.
    fn figures(&self) -> impl Iterator<Item = (&str, &str)> {
        self.sections
            .iter()
            .flat_map(|s| &s.blocks)
            .filter_map(|b| match b {
                Block::Figure { svg, file_stem, .. } => Some((svg.as_str(), file_stem.as_str())),
                _ => None,
            })
    }
}

fn valid_stem(stem: &str) -> bool {
    !stem.is_empty()
        && !stem.starts_with('.')
        && stem
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}

/// Escaped `<p>` elements, one per blank-line-separated paragraph.
fn push_paragraphs(out: &mut String, text: &str) {
    let mut paragraph = Vec::new();
    let flush = |lines: &mut Vec<&str>, out: &mut String| {
        if !lines.is_empty() {
            let _ = writeln!(out, "<p>{}</p>", escape_html(&lines.join("\n")));
            lines.clear();
        }
    };
    for line in text.lines() {
        if line.trim().is_empty() {
            flush(&mut paragraph, out);
        } else {
            paragraph.push(line.trim_end());
        }
    }
    flush(&mut paragraph, out);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::plot::{Band, Chart, Series, render_svg};

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("mmnarx-test-{name}-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        dir
    }

    fn figure(stem: &str, caption: &str) -> Block {
        let chart = Chart::new("λ", "time [s]", "λ [-]")
            .with_series(Series::new("λ", vec![0.0, 1.0, 2.0], vec![1.0, 1.05, 0.98]))
            .with_band(Band::new("±10 %", 0.9, 1.1));
        Block::Figure {
            svg: render_svg(&chart, 480, 270).unwrap(),
            caption: caption.into(),
            file_stem: stem.into(),
        }
    }

    fn sample() -> Report {
        Report {
            title: "Report <b>&</b>".into(),
            intro: "First paragraph\nstill first.\n\nSecond <i>.".into(),
            sections: vec![
                Section {
                    heading: "Figures & <tables>".into(),
                    blocks: vec![
                        figure("lambda", "<script>alert('x')</script>"),
                        Block::Table(Table {
                            caption: "J per mode".into(),
                            header: vec!["mode".into(), "J".into()],
                            rows: vec![vec!["<lean>".into(), "0.1".into()]],
                        }),
                        Block::Table(Table::default()),
                    ],
                },
                Section {
                    heading: "Log".into(),
                    blocks: vec![
                        Block::Preformatted("a  <b>\n  c".into()),
                        figure("u-step.v2", "second"),
                    ],
                },
            ],
        }
    }

    #[test]
    fn html_escapes_all_text() {
        let html = sample().to_html();
        assert!(!html.contains("<script>"), "caption not escaped");
        assert!(html.contains("&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;"));
        assert!(html.contains("<title>Report &lt;b&gt;&amp;&lt;/b&gt;</title>"));
        assert!(html.contains("Figures &amp; &lt;tables&gt;"));
        assert!(html.contains("&lt;lean&gt;"));
        assert!(html.contains("<pre>a  &lt;b&gt;\n  c</pre>"));
        assert!(html.contains("<p>Second &lt;i&gt;.</p>"));
    }

    #[test]
    fn html_is_self_contained_and_structured() {
        let html = sample().to_html();
        for needle in ["src=", "href=\"http", "<script", "<link", "@import", "url("] {
            assert!(!html.contains(needle), "external reference {needle}");
        }
        assert_eq!(html.matches("<svg").count(), 2);
        assert!(html.contains("<a href=\"#sec-1\">") && html.contains("id=\"sec-2\""));
        assert!(html.contains("Figure 1.") && html.contains("Figure 2."));
        assert!(html.contains("<caption>Table 1. J per mode</caption>"));
        assert!(html.contains("<caption>Table 2.</caption>"));
        assert!(html.contains("<p>First paragraph\nstill first.</p>"));
        assert!(html.contains("@media print"));
    }

    #[test]
    fn empty_report_is_valid() {
        let html = Report::default().to_html();
        assert!(html.contains("<h1></h1>") && !html.contains("<nav"));
        assert!(html.ends_with("</html>\n"));
    }

    #[test]
    fn write_creates_page_and_figures() {
        let dir = temp_dir("write").join("nested/out");
        let page = sample().write(&dir).unwrap();
        assert_eq!(page, dir.join("report.html"));
        let html = std::fs::read_to_string(&page).unwrap();
        assert_eq!(html, sample().to_html());
        for stem in ["lambda", "u-step.v2"] {
            let svg = std::fs::read_to_string(dir.join("figures").join(format!("{stem}.svg")));
            assert!(svg.unwrap().starts_with("<svg"));
        }
        std::fs::remove_dir_all(temp_dir("write")).ok();
    }

    #[test]
    fn write_without_figures_makes_no_figure_dir() {
        let dir = temp_dir("nofig");
        Report::default().write(&dir).unwrap();
        assert!(dir.join("report.html").is_file() && !dir.join("figures").exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn write_rejects_bad_and_duplicate_stems_before_writing() {
        for bad in ["", "../evil", "a/b", ".hidden", "sp ace"] {
            let dir = temp_dir("badstem");
            let mut r = sample();
            r.sections[0].blocks[0] = figure(bad, "c");
            assert!(
                matches!(r.write(&dir), Err(ReportError::InvalidFileStem { ref stem }) if stem == bad)
            );
            assert!(!dir.exists(), "nothing written for {bad:?}");
        }
        let mut r = sample();
        r.sections[1].blocks[1] = figure("lambda", "again");
        assert!(matches!(
            r.write(&temp_dir("dup")),
            Err(ReportError::DuplicateFileStem { ref stem }) if stem == "lambda"
        ));
    }

    #[test]
    fn unwritable_directory_names_the_path() {
        let base = temp_dir("unwritable");
        std::fs::create_dir_all(&base).unwrap();
        let file = base.join("plain-file");
        std::fs::write(&file, "x").unwrap();
        let target = file.join("sub");
        let err = sample().write(&target).unwrap_err();
        assert!(
            matches!(&err, ReportError::Io { path, .. } if *path == target),
            "{err:?}"
        );
        assert!(err.to_string().contains("plain-file/sub"), "{err}");
        std::fs::remove_dir_all(&base).ok();
    }
}
