//! `freshet paper`: the experiments of Shao, Mei & Chen (2021) as measured tables, each from one
//! command: Fig. 8 (the terrain-difference restraint on and off over noisy terrain with a pit),
//! Fig. 9 (flow past static-boundary obstacles: penetration and the flow around them) and
//! Table 3 (steps per second on the real-terrain scenes at 12k and 60k particles, with and
//! without rendering every step). Each writes `<name>.md`, `<name>.csv` and `<name>.json`, and
//! states whether the paper's claims are reproduced; the command fails (exit 1) only where one of
//! freshet's own guarantees (no NaN, the ledger, no particle inside an obstacle) does not hold.

pub mod fig8;
pub mod fig9;
pub mod table3;

use crate::backend::BackendChoice;
use crate::error::{Error, Result};
use crate::scene::{Override, Scene};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One of the paper's experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Experiment {
    /// Fig. 8: restraint on/off on `noisy_restraint.toml`.
    Fig8,
    /// Fig. 9: obstacles on `obstacles.toml`.
    Fig9,
    /// Table 3: steps/s on `jacksboro.toml` and `zurich.toml`.
    Table3,
}

impl Experiment {
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Fig8 => "fig8",
            Experiment::Fig9 => "fig9",
            Experiment::Table3 => "table3",
        }
    }
}

/// What `freshet paper` was asked for.
#[derive(Debug, Clone)]
pub struct Request {
    pub experiments: Vec<Experiment>,
    pub backends: Vec<BackendChoice>,
    /// Where the paper's scenes are (`scenes/`).
    pub scenes: PathBuf,
    pub out: PathBuf,
    pub table3: table3::Options,
}

/// What an experiment checks: one of freshet's guarantees (the command fails without it: no
/// NaN, the ledger, no particle inside an obstacle), or one of the paper's comparative claims
/// (reported as reproduced or not; a model can honestly fail to reproduce one).
#[derive(Debug, Clone, Serialize)]
pub struct Claim {
    pub what: String,
    pub holds: bool,
    /// A guarantee of freshet's (true) or a claim of the paper's (false).
    pub guarantee: bool,
}

impl Claim {
    pub fn guarantee(what: impl Into<String>, holds: bool) -> Claim {
        Claim {
            what: what.into(),
            holds,
            guarantee: true,
        }
    }

    pub fn paper(what: impl Into<String>, holds: bool) -> Claim {
        Claim {
            what: what.into(),
            holds,
            guarantee: false,
        }
    }

    fn verdict(&self) -> &'static str {
        match (self.guarantee, self.holds) {
            (true, true) => "holds",
            (true, false) => "**does not hold**",
            (false, true) => "reproduced",
            (false, false) => "**not reproduced**",
        }
    }
}

/// An experiment's result as it is written: the table (markdown and CSV) and the claims.
pub struct Written {
    pub markdown: String,
    pub csv: String,
    pub json: serde_json::Value,
    pub claims: Vec<Claim>,
}

/// Loads one of the paper's scenes from the scenes directory, with overrides.
pub fn load(scenes: &Path, file: &str, sets: &[String]) -> Result<Scene> {
    let path = scenes.join(file);
    if !path.is_file() {
        return Err(Error::bad(format!(
            "{}: the paper's scene is missing (--scenes names the directory of freshet's scenes)",
            path.display()
        )));
    }
    let overrides: Vec<Override> = sets
        .iter()
        .map(|s| Override::parse(s))
        .collect::<Result<_>>()?;
    Scene::load(&path, &overrides)
}

pub fn cmd_paper(req: &Request) -> Result<()> {
    if req.backends.is_empty() {
        return Err(Error::bad("--backend: name at least one backend"));
    }
    let mut experiments = Vec::new();
    for e in &req.experiments {
        if !experiments.contains(e) {
            experiments.push(*e);
        }
    }
    if experiments.is_empty() {
        experiments = vec![Experiment::Fig8, Experiment::Fig9, Experiment::Table3];
    }
    // The scenes are looked for before anything is written.
    for e in &experiments {
        let files: &[&str] = match e {
            Experiment::Fig8 => &[fig8::SCENE],
            Experiment::Fig9 => &[fig9::SCENE],
            Experiment::Table3 => &table3::SCENES,
        };
        for f in files {
            load(&req.scenes, f, &[])?;
        }
    }
    std::fs::create_dir_all(&req.out)
        .map_err(|e| Error::bad(format!("--out {}: {e}", req.out.display())))?;
    let mut failed = Vec::new();
    for e in experiments {
        let w = match e {
            Experiment::Fig8 => fig8::run(req)?.written()?,
            Experiment::Fig9 => fig9::run(req)?.written()?,
            Experiment::Table3 => table3::run(req)?.written()?,
        };
        let mut md = w.markdown.clone();
        md.push_str(
            "\nChecks (the paper's claims are reported; freshet's guarantees must hold):\n\n",
        );
        for c in &w.claims {
            let whose = if c.guarantee { "freshet" } else { "paper" };
            md.push_str(&format!("- {whose}: {}: {}\n", c.what, c.verdict()));
            if c.guarantee && !c.holds {
                failed.push(format!("{}: {}", e.name(), c.what));
            }
        }
        let json = serde_json::json!({ "experiment": e, "result": w.json, "claims": w.claims });
        let text = serde_json::to_vec_pretty(&json).map_err(|e| Error::run(e.to_string()))?;
        let base = req.out.join(e.name());
        crate::report::write_atomic(&base.with_extension("md"), md.as_bytes())?;
        crate::report::write_atomic(&base.with_extension("csv"), w.csv.as_bytes())?;
        crate::report::write_atomic(&base.with_extension("json"), &text)?;
        println!("{md}");
    }
    println!("written to {}", req.out.display());
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Error::run(format!(
            "freshet's guarantees that do not hold: {}",
            failed.join("; ")
        )))
    }
}

/// Rows as CSV: a header of the fields' names, one line per row (the csv crate, through serde).
fn csv_of<T: Serialize>(rows: &[T]) -> Result<String> {
    let fail = |e: &dyn std::fmt::Display| Error::run(format!("CSV: {e}"));
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(|e| fail(&e))?;
    }
    let bytes = w.into_inner().map_err(|e| fail(&e))?;
    String::from_utf8(bytes).map_err(|e| fail(&e))
}

/// Mean of the values, NaN for none.
fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// std/mean of the values (the "spread" of a figure over the particles), 0 for none.
fn spread(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let m = mean(v.iter().copied());
    let var = mean(v.iter().map(|x| (x - m) * (x - m)));
    if m.abs() > 0.0 {
        var.sqrt() / m.abs()
    } else {
        0.0
    }
}
