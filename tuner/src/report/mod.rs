//! `ehatune report RUN_DIR`: `report.md`, `report.html` (SVGs inlined) and the SVG plots of a
//! run, rebuilt from the run folder alone (manifest, best.json, evaluations.csv, history.csv)
//! and deterministic re-simulation.
//!
//! [`write_report`] reads as the list of the report's sections: [`sections`] holds the text
//! and tables, [`figures`] the plots, [`render`] turns blocks into Markdown and HTML.

pub mod compare;
pub mod figures;
pub mod fit;
pub mod front;
pub mod render;
mod rerank;
pub mod sections;
pub mod verify;

use std::path::{Path, PathBuf};

use ehatune_objectives::EpisodeMetrics;
use ehatune_sim::prelude::ControllerConfig;

use crate::distribute::Dist;
use crate::eval::{baselines, episodes};
use crate::experiment::Experiment;
use crate::runfolder::{self, Best, Manifest};
use crate::scenarios::draw_set;
use render::{render_html, render_md, Block};

/// What every section reads: the run and the controllers re-simulated on its scenarios.
pub struct Run<'a> {
    /// The run folder.
    pub dir: &'a Path,
    /// The experiment.
    pub exp: &'a Experiment,
    /// Its manifest.
    pub manifest: &'a Manifest,
    /// best.json.
    pub best: &'a Best,
    /// The tuned controller, then the paper's (`p585`, `nl_p`), by name.
    pub ctrls: Vec<(String, ControllerConfig)>,
    /// Each controller's episodes on the tuning scenarios.
    pub per: Vec<Vec<EpisodeMetrics>>,
}

/// Writes the report of a run folder; returns the path of report.md.
pub fn write_report(dir: &Path) -> anyhow::Result<PathBuf> {
    let _lock = runfolder::lock_run(dir, "a report")?;
    let data = runfolder::load(dir)?;
    if let Some(paper_dir) = data.exp.calibration_dir() {
        // a calibration run: its report is the paper table of the best friction set
        let out = dir.join("paper");
        crate::paper::reproduce_paper(&paper_dir, &out, &data.best.calibration_sets)?;
        return Ok(out.join("report.md"));
    }
    if data.manifest.command == runfolder::Mode::Fit {
        let run = Run {
            dir,
            exp: &data.exp,
            manifest: &data.manifest,
            best: &data.best,
            ctrls: vec![],
            per: vec![],
        };
        let doc = fit::blocks(dir, &data, &run)?;
        return write_docs(dir, &data.exp.name, &doc);
    }
    let exp = &data.exp;
    let c = &exp.config;
    let scenarios = draw_set(exp, data.manifest.seed, c.scenarios.count)?;
    let mut ctrls = vec![("tuned".to_owned(), data.controller().clone())];
    // the baselines best.json has (a run made before the experiment's own controller was one
    // has only the paper's)
    ctrls.extend(
        baselines(exp)
            .into_iter()
            .filter(|(n, _)| data.best.baselines.contains_key(*n))
            .map(|(n, c)| (n.to_owned(), c)),
    );
    let all: Vec<ControllerConfig> = ctrls.iter().map(|(_, k)| k.clone()).collect();
    let flat = episodes(Dist::LOCAL, &all, &scenarios, &c.metrics);
    let per = flat.chunks(scenarios.len()).map(<[_]>::to_vec).collect();
    let run = Run {
        dir,
        exp,
        manifest: &data.manifest,
        best: &data.best,
        ctrls,
        per,
    };
    let mut doc: Vec<Block> = vec![];
    sections::title(&run, &mut doc);
    sections::experiment(&run, &mut doc);
    sections::best_controller(&run, &mut doc);
    sections::checks(&run, &mut doc);
    sections::against_baselines(&run, &mut doc);
    doc.push(Block::H(2, "Plots".into()));
    figures::step_response(&run, &mut doc)?;
    figures::settling(&run, &mut doc)?;
    figures::convergence(&run, &mut doc)?;
    figures::pareto(&run, &mut doc)?;
    front::margin_front(&run, &mut doc)?;
    figures::bode(&run, &mut doc)?;
    sections::margins(&run, &mut doc);
    sections::firmware(&run, &mut doc);
    if let Some(v) = runfolder::verify::read(dir)? {
        verify::section(&v, data.best.index, &mut doc);
    }
    sections::reproduce(&run, &mut doc);
    write_docs(dir, &exp.name, &doc)
}

/// Writes report.md and report.html of `doc`; returns the path of report.md.
fn write_docs(dir: &Path, name: &str, doc: &[Block]) -> anyhow::Result<PathBuf> {
    let md_path = dir.join("report.md");
    let html = render_html(doc, dir, name)?;
    let html_path = dir.join("report.html");
    crate::files::write_all_atomic(&[
        (&md_path, render_md(doc).as_bytes()),
        (&html_path, html.as_bytes()),
    ])?;
    Ok(md_path)
}
