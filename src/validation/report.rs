//! `report.md`, `results.csv` and `validate.json`: the sweep's rows as tables a paper can quote.

use super::results::{Convergence, Row};
use super::sweep::Model;
use crate::error::{Error, Result};
use crate::report::write_atomic;
use std::fmt::Write as _;
use std::path::Path;

/// What the report says about how it was made.
pub struct Header {
    pub command: String,
    pub quick: bool,
    pub devices: Vec<String>,
    pub notes: Vec<String>,
    pub wall_s: f64,
    pub plots: Vec<(String, String)>,
}

pub fn write_csv(path: &Path, rows: &[Row]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)
            .map_err(|e| Error::run(format!("results.csv: {e}")))?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::run(format!("results.csv: {e}")))?;
    write_atomic(path, &bytes)
}

pub fn write_json(path: &Path, rows: &[Row], conv: &[Convergence]) -> Result<()> {
    let v = serde_json::json!({ "runs": rows, "convergence": conv });
    write_atomic(path, serde_json::to_string_pretty(&v).unwrap().as_bytes())
}

/// A figure in the report's style: three significant digits, "—" for no value.
fn sci(v: f64) -> String {
    if v.is_nan() {
        "—".into()
    } else if v.is_infinite() {
        "missing".into()
    } else if v == 0.0 {
        "0".into()
    } else {
        format!("{v:.2e}")
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or("—".into(), sci)
}

fn secs(v: f64) -> String {
    if v.is_nan() {
        "—".into()
    } else {
        format!("{v:.2}")
    }
}

fn verdict(p: Option<bool>) -> &'static str {
    match p {
        Some(true) => "pass",
        Some(false) => "**FAIL**",
        None => "report",
    }
}

pub fn markdown(h: &Header, rows: &[Row], conv: &[Convergence]) -> String {
    let mut s = String::new();
    let held: Vec<&Row> = rows.iter().filter(|r| r.pass.is_some()).collect();
    let failed = held.iter().filter(|r| r.pass == Some(false)).count();
    let grows = conv
        .iter()
        .filter(|c| c.model == Model::Freshet && c.trend == Some("grows"))
        .count();
    let _ = writeln!(
        s,
        "# freshet validate: error against run time ({} sweep)\n",
        if h.quick { "quick" } else { "full" }
    );
    let _ = writeln!(
        s,
        "`{}`, {} runs and looks in {:.0} s of wall time.\n",
        h.command,
        rows.len(),
        h.wall_s
    );
    for d in &h.devices {
        let _ = writeln!(s, "- {d}");
    }
    for n in &h.notes {
        let _ = writeln!(s, "- {n}");
    }
    s.push_str("\nfreshet's defaults are held to each case's limits at the scene's own spacing, where they were set, and to a finished run and the ledger (≤ 1e-6) at every spacing; the paper's set is reported, not held.\n");
    let _ = writeln!(
        s,
        "\n**{}**: {} of {} rows held to limits pass. Sequences over spacing in which freshet's error grows: {grows}.\n",
        if failed == 0 { "PASS" } else { "FAIL" },
        held.len() - failed,
        held.len(),
    );

    s.push_str("## 1. freshet's defaults against the paper's parameters\n\n");
    s.push_str("At each scene's own spacing. The paper's set: poly6/spiky kernels, eq 10 smoothing, gas law k = 10 with ρ0 = ρw × the deepest initial water (Table 1's ρ0 = m/r0²), Müller's μ = 0.1, the analytic bed term, dt = 0.02 s sub-stepped to the CFL bound where it breaks it, no mass balancing.\n\n");
    s.push_str("| case | at | backend | L1 freshet | L1 paper | front/shore error freshet (m) | paper (m) | max speed freshet (m/s) | paper (m/s) | wall freshet (s) | paper (s) | paper run |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for f in rows
        .iter()
        .filter(|r| r.model == Model::Freshet && (r.factor - 1.0).abs() < 1e-9)
    {
        let p = rows.iter().find(|p| {
            p.model == Model::Paper
                && p.case == f.case
                && p.at == f.at
                && p.backend == f.backend
                && (p.factor - 1.0).abs() < 1e-9
        });
        let g = |k: fn(&Row) -> String| p.map_or("not run".into(), k);
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            f.case,
            f.at,
            f.backend,
            sci(f.l1),
            g(|r| sci(r.l1)),
            opt(f.front_error_m),
            g(|r| opt(r.front_error_m)),
            sci(f.max_speed),
            g(|r| sci(r.max_speed)),
            secs(f.wall_s),
            g(|r| secs(r.wall_s)),
            g(|r| r.status.clone()),
        );
    }

    s.push_str("\nThe paper's k = 10 is g·d at its own 1 m of water (Table 1: m = 1000 kg at r0 = 1 m): at the millimetres to decimetres of these benchmarks the gas law's sound speed √k ≈ 3.2 m/s is 1.4 to 45 times √(g d), so its pressure waves outrun the water and, with μ = 0.1 as its only dissipation, nothing damps them. A paper run is given up when its speed passes five times the dry-bed front speed 2√(g d) of the deepest water (diverged), when it takes three times the steps it should need where freshet's run at that spacing finished (freshet's steps scaled by √k / √(g d), at least 1000), or when its mean step over 1000 steps falls a thousandfold below the largest before (abandoned). freshet's runs are held to the same speed bound and the collapse of the step.\n");
    s.push_str("\n## 2. Error against run time\n\nOne row per run and look. L1 and L∞ are relative (Σ|d − d_exact| / Σ d_exact, max |d − d_exact| / max d_exact), over the strip's mean profile for the 1D cases and over the field for the bowls. The front is the first and last crossing of the case's threshold along that profile (the largest of the two distances to the exact crossings). Volume vs exact: the particles' volume against the exact solution's integral (how well the initial condition is held); ledger: DESIGN §8's volume error, |V − (V0 + in − out)| / (V0 + in). Wall: the stepping only.\n");
    let mut backends: Vec<&str> = rows.iter().map(|r| r.backend.as_str()).collect();
    backends.dedup();
    backends.sort();
    backends.dedup();
    for b in backends {
        let device = rows
            .iter()
            .find(|r| r.backend == b)
            .map_or("", |r| r.device.as_str());
        let _ = writeln!(s, "\n### {b}: {device}\n");
        s.push_str("| case | at | model | Δx (m) | particles | steps | wall (s) | L1 | L∞ | front (m) | volume vs exact | ledger | max speed (m/s) | status | verdict |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for r in rows.iter().filter(|r| r.backend == b) {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.case,
                r.at,
                r.model.label(),
                r.spacing,
                r.particles,
                r.steps,
                secs(r.wall_s),
                sci(r.l1),
                sci(r.linf),
                opt(r.front_error_m),
                sci(r.volume_vs_exact),
                sci(r.ledger_error),
                sci(r.max_speed),
                r.status,
                verdict(r.pass)
            );
        }
    }

    s.push_str("\n## 3. Observed convergence order\n\np = ln(e_coarse / e_fine) / ln(Δx_coarse / Δx_fine) of the L1 error between consecutive spacings, and whether the error at the finest spacing is below the coarsest (the lakes sit at round-off and have no trend). Reported, not held to a limit. The lakes stand still at every spacing (their max speed in §2); their L1 away from the scene's own spacing is the ripple of the SPH depth sum Σ (m/ρw) W between the particles of a lattice at rest (0.9 to 1.5 % at field cells that are not lattice points; at 0.05 m they are lattice points).\n\n| case | at | backend | model | Δx (m) | L1 | order | finest against coarsest |\n|---|---|---|---|---|---|---|---|\n");
    for c in conv {
        let list = |v: &[f64]| v.iter().map(|&x| sci(x)).collect::<Vec<_>>().join(" / ");
        let orders = c
            .orders
            .iter()
            .map(|p| {
                if p.is_finite() {
                    format!("{p:.2}")
                } else {
                    "—".into()
                }
            })
            .collect::<Vec<_>>()
            .join(" / ");
        let spacings = c
            .spacings
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" / ");
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            c.case,
            c.at,
            c.backend,
            c.model.label(),
            spacings,
            list(&c.l1),
            orders,
            c.trend.unwrap_or("—")
        );
    }
    if !h.plots.is_empty() {
        s.push_str("\n## 4. Plots\n\n");
        for (file, what) in &h.plots {
            let _ = writeln!(s, "- [`{file}`]({file}): {what}");
        }
    }
    s
}

pub fn write_markdown(path: &Path, h: &Header, rows: &[Row], conv: &[Convergence]) -> Result<()> {
    write_atomic(path, markdown(h, rows, conv).as_bytes())
}
