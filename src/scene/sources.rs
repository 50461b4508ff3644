//! Inflow hydrographs and polygon CSV files.

use crate::error::{Error, Result};
use glam::DVec2;
use std::path::Path;

/// Discharge Q(t) in m³/s: constant, or piecewise linear through (t, Q) rows and constant beyond
/// the ends.
#[derive(Debug, Clone, PartialEq)]
pub enum Hydrograph {
    Constant(f64),
    Table(Vec<(f64, f64)>),
}

impl Hydrograph {
    pub fn discharge(&self, t: f64) -> f64 {
        match self {
            Hydrograph::Constant(q) => *q,
            Hydrograph::Table(rows) => {
                if t <= rows[0].0 {
                    return rows[0].1;
                }
                for w in rows.windows(2) {
                    if t <= w[1].0 {
                        let s = (t - w[0].0) / (w[1].0 - w[0].0);
                        return w[0].1 + s * (w[1].1 - w[0].1);
                    }
                }
                rows[rows.len() - 1].1
            }
        }
    }

    /// ∫ Q dt over [t0, t1], exact for the piecewise-linear table.
    pub fn volume(&self, t0: f64, t1: f64) -> f64 {
        match self {
            Hydrograph::Constant(q) => q * (t1 - t0),
            Hydrograph::Table(rows) => {
                let mut knots: Vec<f64> = vec![t0];
                knots.extend(rows.iter().map(|r| r.0).filter(|&t| t > t0 && t < t1));
                knots.push(t1);
                knots
                    .windows(2)
                    .map(|w| 0.5 * (self.discharge(w[0]) + self.discharge(w[1])) * (w[1] - w[0]))
                    .sum()
            }
        }
    }

    pub fn max(&self) -> f64 {
        match self {
            Hydrograph::Constant(q) => *q,
            Hydrograph::Table(rows) => rows.iter().map(|r| r.1).fold(0.0, f64::max),
        }
    }

    /// Reads `t,Q` rows; a non-numeric first line is a header. Times must increase, Q ≥ 0.
    pub fn read_csv(path: &Path) -> Result<Hydrograph> {
        let rows = read_pairs(path, "t,Q")?;
        let p = path.display();
        if rows.is_empty() {
            return Err(Error::bad(format!("{p}: hydrograph has no rows")));
        }
        for (k, w) in rows.windows(2).enumerate() {
            if w[1].1 .0 <= w[0].1 .0 {
                return Err(Error::bad(format!(
                    "{p}:{}: times must increase ({} after {})",
                    w[1].0, w[1].1 .0, w[0].1 .0
                )));
            }
            let _ = k;
        }
        if let Some((ln, r)) = rows.iter().find(|(_, r)| r.1 < 0.0) {
            return Err(Error::bad(format!(
                "{p}:{ln}: discharge {} is negative",
                r.1
            )));
        }
        Ok(Hydrograph::Table(
            rows.into_iter().map(|(_, r)| (r.0, r.1)).collect(),
        ))
    }
}

/// Polygon vertices from a CSV file of `x,y[,...]` rows.
pub fn read_polygon_csv(path: &Path) -> Result<Vec<DVec2>> {
    let rows = read_pairs(path, "x,y")?;
    if rows.len() < 3 {
        return Err(Error::bad(format!(
            "{}: a polygon needs at least 3 vertices, found {}",
            path.display(),
            rows.len()
        )));
    }
    Ok(rows
        .into_iter()
        .map(|(_, (x, y))| DVec2::new(x, y))
        .collect())
}

/// Rows of two leading numbers, with their 1-based line numbers. A first line that does not
/// parse is taken for a header; any other line that does not parse is an error.
fn read_pairs(path: &Path, what: &str) -> Result<Vec<(usize, (f64, f64))>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::input_io(path, e))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split([',', ';', ' ', '\t']).filter(|s| !s.is_empty());
        let a = it.next().and_then(|s| s.trim().parse::<f64>().ok());
        let b = it.next().and_then(|s| s.trim().parse::<f64>().ok());
        match (a, b) {
            (Some(a), Some(b)) if a.is_finite() && b.is_finite() => out.push((k + 1, (a, b))),
            _ if out.is_empty() && k == 0 => continue,
            _ => {
                return Err(Error::bad(format!(
                    "{}:{}: expected '{what}' numbers, found '{line}'",
                    path.display(),
                    k + 1
                )))
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hydrograph_volume_is_exact_for_linear_rows() {
        let h = Hydrograph::Table(vec![(0.0, 0.0), (10.0, 10.0), (20.0, 10.0)]);
        assert!((h.discharge(5.0) - 5.0).abs() < 1e-12);
        assert!((h.volume(0.0, 20.0) - 150.0).abs() < 1e-9);
        assert!((h.volume(5.0, 15.0) - (37.5 + 50.0)).abs() < 1e-9);
        assert_eq!(Hydrograph::Constant(2.0).volume(1.0, 4.0), 6.0);
    }
}
