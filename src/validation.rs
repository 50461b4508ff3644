//! Analytic validation (docs/architecture.md §8): runs the shipped validation scenes and measures their error
//! against the exact solutions of `model::analytic`. Used by `freshet validate` and by the tests.

use crate::backend::BackendChoice;
use crate::backend::{Backend, FrameStats};
use crate::cpu::CpuBackend;
use crate::error::{Error, Result};
use crate::model::analytic::{relative_l1, ritter, Stoker, ThackerPlanar, ThackerRadial};
use crate::scene::region::Region;
use crate::scene::{Depth, GridSpec, Override, Scene};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

pub struct Outcome {
    pub field: Vec<f64>,
    pub grid: GridSpec,
    pub stats: FrameStats,
    pub wall_s: f64,
    pub particles: u64,
    /// Largest speed seen at any output frame.
    pub peak_speed: f64,
}

/// Runs `scene` on the CPU backend to time `t` and samples the depth field there.
pub fn simulate(scene: &Scene, t: f64) -> Result<Outcome> {
    simulate_with(Box::new(CpuBackend::new(scene)?), scene, t)
}

/// [`simulate`] on the backend `choice` resolves to.
pub fn simulate_on(scene: &Scene, t: f64, choice: BackendChoice) -> Result<Outcome> {
    let b = crate::backend::make_backend(scene, choice)?;
    simulate_with(b, scene, t).map_err(|e| e.with_context(&format!("(scene {})", scene.name)))
}

/// [`simulate`] on a given backend built from `scene`.
pub fn simulate_with(mut b: Box<dyn Backend>, scene: &Scene, t: f64) -> Result<Outcome> {
    let particles = b.stats()?.active;
    let start = Instant::now();
    let every = scene.spec.time.output_every;
    let mut peak: f64 = 0.0;
    let mut k = 1;
    while (k as f64) * every < t - 1e-12 {
        b.advance_to(k as f64 * every)?;
        peak = peak.max(b.stats()?.max_speed);
        k += 1;
    }
    b.advance_to(t)?;
    let wall_s = start.elapsed().as_secs_f64();
    let stats = b.stats()?;
    peak = peak.max(stats.max_speed);
    Ok(Outcome {
        field: b.depth_field(&scene.field_grid)?,
        grid: scene.field_grid,
        stats,
        wall_s,
        particles,
        peak_speed: peak,
    })
}

/// Depth averaged across the strip (over rows), one value per column.
pub fn column_means(o: &Outcome) -> Vec<f64> {
    let g = &o.grid;
    (0..g.nx)
        .map(|i| (0..g.ny).map(|j| o.field[j * g.nx + i]).sum::<f64>() / g.ny as f64)
        .collect()
}

/// (dam x, upstream depth, downstream depth) of a dam-break scene: the first water block is the
/// reservoir (a rect), an optional second one the downstream water.
/// A scene of another shape (a polygon, a level, no water) is refused as bad input: the
/// analytic solutions need exactly this shape.
pub fn dam_of(scene: &Scene) -> Result<(f64, f64, f64)> {
    let refuse = |what: &str| {
        Error::bad(format!(
            "{}: a dam-break validation case needs water[0] to be a rectangular reservoir of uniform depth (and water[1], if any, of uniform depth); {what}",
            scene.name
        ))
    };
    let first = scene
        .water
        .first()
        .ok_or_else(|| refuse("this scene has no water"))?;
    let (x0, hl) = match (&first.region, first.depth) {
        (Region::Rect { max, .. }, Depth::Uniform(d)) => (max.x, d),
        (Region::Rect { .. }, _) => return Err(refuse("its water[0] is given by a level")),
        _ => return Err(refuse("its water[0] is not a rect")),
    };
    let hr = match scene.water.get(1).map(|w| w.depth) {
        None => 0.0,
        Some(Depth::Uniform(d)) => d,
        Some(_) => return Err(refuse("its water[1] is given by a level")),
    };
    Ok((x0, hl, hr))
}

/// Relative L1 error of a dam break against Ritter (dry) or Stoker (wet) at time t.
pub fn dam_break_l1(scene: &Scene, o: &Outcome, t: f64) -> Result<f64> {
    let (x0, hl, hr) = dam_of(scene)?;
    let g = scene.params.gravity as f64;
    let got = column_means(o);
    let st = Stoker::new(x0, hl, hr.max(1e-300), g);
    let exact: Vec<f64> = (0..o.grid.nx)
        .map(|i| {
            let x = o.grid.center(i, 0).x;
            if hr > 0.0 {
                st.at(x, t).0
            } else {
                ritter(x, t, x0, hl, g).0
            }
        })
        .collect();
    Ok(relative_l1(&got, &exact))
}

/// The furthest x where the strip-averaged depth is above `threshold`.
pub fn front_position(o: &Outcome, threshold: f64) -> f64 {
    let d = column_means(o);
    (0..o.grid.nx)
        .rev()
        .find(|&i| d[i] > threshold)
        .map_or(0.0, |i| {
            // Interpolate between cell centres i and i + 1.
            let x = o.grid.center(i, 0).x;
            if i + 1 < d.len() {
                x + o.grid.dx * (d[i] - threshold) / (d[i] - d[i + 1])
            } else {
                x
            }
        })
        + o.grid.origin.x
}

pub const THACKER_RADIAL: ThackerRadial = ThackerRadial {
    h0: 0.1,
    a: 1.0,
    r0: 0.8,
    g: 9.81,
};
pub const THACKER_PLANAR: ThackerPlanar = ThackerPlanar {
    h0: 0.1,
    a: 1.0,
    eta: 0.5,
    g: 9.81,
};

/// Relative L1 of the SWASHES Thacker cases (bowl centred at (2, 2)) at time t.
pub fn thacker_l1(o: &Outcome, t: f64, planar: bool) -> f64 {
    let g = &o.grid;
    let mut exact = Vec::with_capacity(o.field.len());
    for j in 0..g.ny {
        for i in 0..g.nx {
            let p = g.center(i, j) - glam::DVec2::new(2.0, 2.0);
            exact.push(if planar {
                THACKER_PLANAR.depth(p.x, p.y, t)
            } else {
                THACKER_RADIAL.depth(p.length(), t)
            });
        }
    }
    relative_l1(&o.field, &exact)
}

#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    pub case: String,
    pub spacing: f64,
    pub particles: u64,
    pub metric: String,
    pub value: f64,
    pub threshold: f64,
    pub pass: bool,
    pub wall_s: f64,
    pub ledger_error: f64,
}

fn case(
    name: &str,
    s: &Scene,
    o: &Outcome,
    metric: &str,
    value: f64,
    threshold: f64,
) -> CaseResult {
    CaseResult {
        case: name.into(),
        spacing: s.spacing,
        particles: o.particles,
        metric: metric.into(),
        value,
        threshold,
        pass: value <= threshold,
        wall_s: o.wall_s,
        ledger_error: o.stats.ledger_error,
    }
}

fn load(dir: &Path, file: &str, sets: &[&str]) -> Result<Scene> {
    let o: Vec<Override> = sets
        .iter()
        .map(|s| Override::parse(s))
        .collect::<Result<_>>()?;
    Scene::load(&dir.join(file), &o)
}

/// Every analytic case on the backend `choice` resolves to; spacing sweeps for Ritter.
pub fn all_cases(
    dir: &Path,
    choice: BackendChoice,
    mut progress: impl FnMut(&CaseResult),
) -> Result<Vec<CaseResult>> {
    let sim = |s: &Scene, t: f64| simulate_on(s, t, choice);
    let mut out = Vec::new();
    let mut push = |r: CaseResult, out: &mut Vec<CaseResult>| {
        progress(&r);
        out.push(r);
    };
    let base = load(dir, "ritter.toml", &[])?;
    for k in 0..3 {
        let dx = base.spacing * 2f64.powi(1 - k);
        let s = load(dir, "ritter.toml", &[&format!("particles.spacing={dx}")])?;
        dam_of(&s)?;
        let o = sim(&s, 6.0)?;
        push(
            case(
                "ritter",
                &s,
                &o,
                "relative L1 depth at t = 6 s",
                dam_break_l1(&s, &o, 6.0)?,
                0.03,
            ),
            &mut out,
        );
    }
    let s = load(dir, "stoker.toml", &[])?;
    let (x0, hl, hr) = dam_of(&s)?;
    let o = sim(&s, 6.0)?;
    push(
        case(
            "stoker",
            &s,
            &o,
            "relative L1 depth at t = 6 s",
            dam_break_l1(&s, &o, 6.0)?,
            0.03,
        ),
        &mut out,
    );
    let st = Stoker::new(x0, hl, hr, s.params.gravity as f64);
    let shock = front_position(&o, 0.5 * (hr + st.middle_depth()));
    push(
        case(
            "stoker",
            &s,
            &o,
            "|shock − 6.2598 m| (m)",
            (shock - st.shock(6.0)).abs(),
            0.1,
        ),
        &mut out,
    );
    for (name, period, planar) in [
        ("thacker_radial", THACKER_RADIAL.period(), false),
        ("thacker_planar", THACKER_PLANAR.period(), true),
    ] {
        let s = load(dir, &format!("{name}.toml"), &[])?;
        // At T the exact state equals the initial one, so a run in which nothing moves would
        // pass there: T/2, where the water stands furthest from where it started, is checked
        // with the same limit. Later periods of the radial bowl are reported.
        let mut times = vec![(0.5, "T/2", 0.10), (1.0, "T", 0.10)];
        if !planar {
            times.extend([(2.0, "2T", f64::INFINITY), (3.0, "3T", f64::INFINITY)]);
        }
        for (k, label, limit) in times {
            let o = sim(&s, k * period)?;
            let metric = format!("relative L1 depth at t = {label}");
            let value = thacker_l1(&o, k * period, planar);
            push(case(name, &s, &o, &metric, value, limit), &mut out);
        }
    }
    for (file, lim) in [("lake_immersed.toml", 1e-4), ("lake_emerged.toml", 1e-3)] {
        for bed in ["balanced", "analytic"] {
            let s = load(dir, file, &[&format!("model.bed=\"{bed}\"")])?;
            let o = sim(&s, s.spec.time.end)?;
            let name = format!("{} ({bed})", file.trim_end_matches(".toml"));
            let threshold = if bed == "balanced" {
                lim
            } else {
                f64::INFINITY
            };
            push(
                case(
                    &name,
                    &s,
                    &o,
                    "max speed at t = 100 s (m/s)",
                    o.stats.max_speed,
                    threshold,
                ),
                &mut out,
            );
        }
    }
    Ok(out)
}

pub fn cmd_validate(
    dir: &Path,
    out: &Path,
    json: Option<&Path>,
    choice: BackendChoice,
) -> Result<()> {
    println!(
        "{:<24} {:>9} {:>9} {:<34} {:>11} {:>9} {:>5} {:>8}",
        "case", "spacing", "particles", "metric", "value", "limit", "ok", "wall s"
    );
    let results = all_cases(dir, choice, |r| {
        println!(
            "{:<24} {:>9} {:>9} {:<34} {:>11.4e} {:>9} {:>5} {:>8.2}",
            r.case,
            r.spacing,
            r.particles,
            r.metric,
            r.value,
            if r.threshold.is_finite() {
                format!("{:.0e}", r.threshold)
            } else {
                "report".into()
            },
            if r.pass { "yes" } else { "NO" },
            r.wall_s
        )
    })?;
    std::fs::create_dir_all(out).map_err(|e| Error::output_io(out, e))?;
    let text = serde_json::to_string_pretty(&results).unwrap();
    crate::report::write_atomic(&out.join("validate.json"), text.as_bytes())?;
    if let Some(j) = json {
        crate::report::write_atomic(j, text.as_bytes())?;
    }
    if results.iter().any(|r| !r.pass) {
        return Err(Error::run("some validation cases failed their limits"));
    }
    Ok(())
}
