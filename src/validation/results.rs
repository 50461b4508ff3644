//! From runs to the report's numbers: one row per run and look (errors, front, volume, cost,
//! pass or report-only), the depth profile behind each row, and the observed convergence order
//! between spacings.

use super::cases::{Case, Exact, Look, Profile};
use super::measure::{outer_crossings, relative_linf, strip_means};
use super::sweep::{Engine, Model, Run, Sample};
use crate::error::Result;
use crate::model::analytic::relative_l1;
use crate::scene::{GridSpec, Scene};
use glam::DVec2;
use serde::Serialize;

/// The ledger bound every run must meet.
pub const LEDGER_LIMIT: f64 = 1e-6;

/// One run at one look: what `results.csv` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub case: String,
    pub at: String,
    pub t: f64,
    pub backend: String,
    pub device: String,
    pub model: Model,
    /// The spacing as a multiple of the scene's own.
    pub factor: f64,
    pub spacing: f64,
    pub particles: u64,
    pub steps: u64,
    /// Wall time of the stepping to `t` (s).
    pub wall_s: f64,
    /// Relative L1 and L∞ of depth (strip means for the 1D cases, the field for the bowls).
    pub l1: f64,
    pub linf: f64,
    pub front: String,
    /// Largest distance between simulated and exact front or shoreline crossings (m); None
    /// where the exact solution has none (the immersed lake), infinite where only one has.
    pub front_error_m: Option<f64>,
    /// (particle volume − exact volume) / exact volume: how well the particles hold the exact
    /// initial condition (the ledger keeps it after that).
    pub volume_vs_exact: f64,
    /// DESIGN §8's volume error: |current − (initial + in − out)| / (initial + in).
    pub ledger_error: f64,
    pub max_speed: f64,
    /// "ok", or how the run ended before this look.
    pub status: String,
    /// What this row was held to; empty when reported only.
    pub limits: String,
    /// None: reported only (the paper's parameters).
    pub pass: Option<bool>,
}

/// A depth profile beside its exact solution, for the plots.
#[derive(Debug, Clone)]
pub struct Trace {
    pub case: String,
    pub at: String,
    pub backend: String,
    pub model: Model,
    pub spacing: f64,
    pub x: Vec<f64>,
    pub depth: Vec<f64>,
    pub exact_x: Vec<f64>,
    pub exact: Vec<f64>,
}

/// What a run is measured by, fixed per case and scene.
pub struct Yardstick<'a> {
    pub case: &'a Case,
    pub scene: &'a Scene,
    pub exact: &'a Exact,
    pub engine: &'a Engine,
    pub model: Model,
    pub factor: f64,
}

impl Yardstick<'_> {
    /// One row (and trace, where sampled) per look of `run`.
    pub fn rows(&self, looks: &[Look], run: &Run) -> Result<Vec<(Row, Option<Trace>)>> {
        let mut out = Vec::new();
        for (k, look) in looks.iter().enumerate() {
            out.push(match run.samples.get(k) {
                Some(sample) => {
                    let (row, trace) = self.measure(look, run, sample)?;
                    (row, Some(trace))
                }
                None => (self.missing(look, run), None),
            });
        }
        Ok(out)
    }

    fn base_row(&self, look: &Look, run: &Run) -> Row {
        Row {
            case: self.case.name.into(),
            at: look.label.clone(),
            t: look.t,
            backend: self.engine.label().into(),
            device: run.device.clone(),
            model: self.model,
            factor: self.factor,
            spacing: self.scene.spacing,
            particles: run.particles,
            steps: run.steps,
            wall_s: run.wall_s,
            l1: f64::NAN,
            linf: f64::NAN,
            front: String::new(),
            front_error_m: None,
            volume_vs_exact: f64::NAN,
            ledger_error: f64::NAN,
            max_speed: f64::NAN,
            status: run.ended.describe(),
            limits: String::new(),
            pass: None,
        }
    }

    /// A look the run did not reach: it fails where it is held to limits.
    fn missing(&self, look: &Look, run: &Run) -> Row {
        let mut row = self.base_row(look, run);
        if self.model == Model::Freshet {
            row.limits = "reach the look".into();
            row.pass = Some(false);
        }
        row
    }

    fn measure(&self, look: &Look, run: &Run, s: &Sample) -> Result<(Row, Trace)> {
        let grid = &self.scene.field_grid;
        let t = s.t;
        let (x, depth, y) = profile(self.case.profile(), grid, &s.field);
        let (got, want): (&[f64], Vec<f64>) = match self.case.profile() {
            Profile::Strip => (
                &depth,
                x.iter()
                    .map(|&x| (self.exact)(DVec2::new(x, y), t))
                    .collect(),
            ),
            Profile::Row { .. } => (&s.field, exact_field(grid, self.exact, t)),
        };
        // The exact profile eight times finer than the field, for crossings and plots.
        let n = 8 * x.len();
        let (x0, x1) = (0.0, grid.dx * grid.nx as f64);
        let exact_x: Vec<f64> = (0..=n)
            .map(|i| x0 + (x1 - x0) * i as f64 / n as f64)
            .collect();
        let exact: Vec<f64> = exact_x
            .iter()
            .map(|&x| (self.exact)(DVec2::new(x, y), t))
            .collect();
        let (threshold, front) = self.case.front(self.scene)?;
        let front_error_m = match (
            outer_crossings(&x, &depth, threshold),
            outer_crossings(&exact_x, &exact, threshold),
        ) {
            (Some(a), Some(b)) => Some((a.0 - b.0).abs().max((a.1 - b.1).abs())),
            (None, None) => None,
            _ => Some(f64::INFINITY),
        };
        let exact_volume = volume(grid, self.exact, t);
        let mut row = Row {
            steps: s.stats.step,
            wall_s: s.wall_s,
            l1: relative_l1(got, &want),
            linf: relative_linf(got, &want),
            front: front.into(),
            front_error_m,
            volume_vs_exact: (s.stats.volume - exact_volume) / exact_volume,
            ledger_error: s.stats.ledger_error,
            max_speed: s.stats.max_speed,
            status: "ok".into(),
            ..self.base_row(look, run)
        };
        self.judge(&mut row, look);
        let trace = Trace {
            case: row.case.clone(),
            at: row.at.clone(),
            backend: row.backend.clone(),
            model: self.model,
            spacing: row.spacing,
            x,
            depth,
            exact_x,
            exact,
        };
        Ok((row, trace))
    }

    /// freshet's defaults are held to the case's limits at the scene's own spacing (where the
    /// limits were set), and to a finished run and the ledger at every spacing; the paper's
    /// set is reported only.
    fn judge(&self, row: &mut Row, look: &Look) {
        if self.model != Model::Freshet {
            return;
        }
        let mut held = vec![format!("ledger ≤ {LEDGER_LIMIT:.0e}")];
        let mut pass = row.ledger_error <= LEDGER_LIMIT && row.l1.is_finite();
        if self.factor == 1.0 {
            let lim = look.limits;
            if let Some(l) = lim.l1 {
                held.push(format!("L1 ≤ {l}"));
                pass &= row.l1 <= l;
            }
            if let Some(l) = lim.front {
                held.push(format!("front ≤ {l} m"));
                pass &= row.front_error_m.is_some_and(|e| e <= l);
            }
            if let Some(l) = lim.max_speed {
                held.push(format!("max speed ≤ {l:.0e} m/s"));
                pass &= row.max_speed <= l;
            }
        }
        row.limits = held.join(", ");
        row.pass = Some(pass);
    }
}

/// The profile a front is read from: (x, depth, y of the profile), local coordinates.
fn profile(p: Profile, g: &GridSpec, field: &[f64]) -> (Vec<f64>, Vec<f64>, f64) {
    let x: Vec<f64> = (0..g.nx).map(|i| g.center(i, 0).x).collect();
    match p {
        Profile::Strip => (x, strip_means(g, field), 0.5 * g.dy * g.ny as f64),
        Profile::Row { y } => {
            let j = ((y / g.dy - 0.5).round().max(0.0) as usize).min(g.ny - 1);
            let d = (0..g.nx).map(|i| field[j * g.nx + i]).collect();
            (x, d, g.center(0, j).y)
        }
    }
}

fn exact_field(g: &GridSpec, exact: &Exact, t: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(g.nx * g.ny);
    for j in 0..g.ny {
        for i in 0..g.nx {
            out.push(exact(g.center(i, j), t));
        }
    }
    out
}

/// ∫ exact depth over the grid's extent: the midpoint rule on 4 × 4 points per cell.
fn volume(g: &GridSpec, exact: &Exact, t: f64) -> f64 {
    const SUB: usize = 4;
    let (sx, sy) = (g.dx / SUB as f64, g.dy / SUB as f64);
    let mut sum = 0.0;
    for j in 0..g.ny * SUB {
        for i in 0..g.nx * SUB {
            sum += exact(DVec2::new((i as f64 + 0.5) * sx, (j as f64 + 0.5) * sy), t);
        }
    }
    sum * sx * sy
}

/// The error of one sequence of runs (case, look, backend, model) against its spacing.
#[derive(Debug, Clone, Serialize)]
pub struct Convergence {
    pub case: String,
    pub at: String,
    pub backend: String,
    pub model: Model,
    pub spacings: Vec<f64>,
    pub l1: Vec<f64>,
    /// Observed order ln(e_coarse/e_fine)/ln(Δx_coarse/Δx_fine) between consecutive spacings.
    pub orders: Vec<f64>,
    /// On a case with an error to converge (not the lakes at round-off): whether the finest
    /// error is below the coarsest. Reported, not held: SPH errors at these resolutions are
    /// not monotone (see the report).
    pub trend: Option<&'static str>,
}

/// Groups `rows` into sequences over spacing (coarse to fine).
pub fn convergence(rows: &[Row]) -> Vec<Convergence> {
    let mut out: Vec<Convergence> = Vec::new();
    for r in rows {
        let key = |c: &Convergence| {
            c.case == r.case && c.at == r.at && c.backend == r.backend && c.model == r.model
        };
        let k = match out.iter().position(key) {
            Some(k) => k,
            None => {
                out.push(Convergence {
                    case: r.case.clone(),
                    at: r.at.clone(),
                    backend: r.backend.clone(),
                    model: r.model,
                    spacings: vec![],
                    l1: vec![],
                    orders: vec![],
                    trend: None,
                });
                out.len() - 1
            }
        };
        out[k].spacings.push(r.spacing);
        out[k].l1.push(r.l1);
    }
    for c in &mut out {
        let mut pairs: Vec<(f64, f64)> = c.spacings.iter().copied().zip(c.l1.clone()).collect();
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
        (c.spacings, c.l1) = pairs.into_iter().unzip();
        c.orders = c
            .spacings
            .windows(2)
            .zip(c.l1.windows(2))
            .map(|(dx, e)| (e[0] / e[1]).ln() / (dx[0] / dx[1]).ln())
            .collect();
        let converging = super::cases::Case::by_name(&c.case).is_some_and(|k| k.converges());
        if converging && c.l1.len() >= 2 {
            let (first, last) = (c.l1[0], c.l1[c.l1.len() - 1]);
            c.trend = Some(if !(first.is_finite() && last.is_finite()) {
                "not all runs finished"
            } else if last < first {
                "falls"
            } else {
                "grows"
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(case: &str, spacing: f64, l1: f64) -> Row {
        Row {
            case: case.into(),
            at: "6 s".into(),
            t: 6.0,
            backend: "cpu".into(),
            device: "cpu".into(),
            model: Model::Freshet,
            factor: 1.0,
            spacing,
            particles: 1,
            steps: 1,
            wall_s: 1.0,
            l1,
            linf: l1,
            front: String::new(),
            front_error_m: None,
            volume_vs_exact: 0.0,
            ledger_error: 0.0,
            max_speed: 0.0,
            status: "ok".into(),
            limits: String::new(),
            pass: Some(true),
        }
    }

    #[test]
    fn convergence_orders_come_from_consecutive_spacings() {
        // Second order, then first, given out of order.
        let rows = [
            row("ritter", 0.005, 0.02),
            row("ritter", 0.02, 0.16),
            row("ritter", 0.01, 0.04),
            row("lake_emerged", 0.1, 1e-13),
            row("lake_emerged", 0.05, 2e-13),
        ];
        let c = convergence(&rows);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].spacings, vec![0.02, 0.01, 0.005]);
        assert!((c[0].orders[0] - 2.0).abs() < 1e-12 && (c[0].orders[1] - 1.0).abs() < 1e-12);
        assert_eq!(c[0].trend, Some("falls"));
        // The lakes have no trend to hold.
        assert_eq!(c[1].trend, None);
    }
}
