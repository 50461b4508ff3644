//! The analytic cases of `freshet validate`: which shipped scene, when to look at it, the exact
//! depth there, the profile a front or shoreline is read from, and the limits freshet's defaults
//! must meet at the scene's own spacing.

use super::measure::{dam_of, THACKER_PLANAR, THACKER_RADIAL};
use crate::error::{Error, Result};
use crate::model::analytic::{ritter, Stoker};
use crate::scene::{Depth, Scene};
use glam::DVec2;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Ritter,
    Stoker,
    ThackerRadial,
    ThackerPlanar,
    Lake,
}

/// One analytic benchmark (SWASHES, Delestre et al. 2013).
#[derive(Debug, Clone, Copy)]
pub struct Case {
    pub name: &'static str,
    pub file: &'static str,
    pub kind: Kind,
    /// Largest admissible max speed at rest (lakes only): the balanced bed's round-off, with the
    /// GPU's f32 in mind.
    pub rest_speed: f64,
}

pub const CASES: [Case; 6] = [
    Case::new("ritter", "ritter.toml", Kind::Ritter),
    Case::new("stoker", "stoker.toml", Kind::Stoker),
    Case::new("thacker_radial", "thacker_radial.toml", Kind::ThackerRadial),
    Case::new("thacker_planar", "thacker_planar.toml", Kind::ThackerPlanar),
    Case {
        rest_speed: 1e-4,
        ..Case::new("lake_immersed", "lake_immersed.toml", Kind::Lake)
    },
    Case {
        rest_speed: 1e-3,
        ..Case::new("lake_emerged", "lake_emerged.toml", Kind::Lake)
    },
];

/// What a run at the scene's own spacing must meet, per look; None is reported only.
#[derive(Debug, Clone, Copy, Default)]
pub struct Limits {
    pub l1: Option<f64>,
    pub front: Option<f64>,
    pub max_speed: Option<f64>,
}

/// A time at which a run is compared with the exact solution.
#[derive(Debug, Clone)]
pub struct Look {
    pub label: String,
    pub t: f64,
    pub limits: Limits,
}

/// Where a front or shoreline is read: the strip's mean over its width (the 1D cases), or the
/// row of field cells through `y` (the bowls).
#[derive(Debug, Clone, Copy)]
pub enum Profile {
    Strip,
    Row { y: f64 },
}

/// The exact depth at a local point and time.
pub type Exact = Box<dyn Fn(DVec2, f64) -> f64 + Send + Sync>;

impl Case {
    const fn new(name: &'static str, file: &'static str, kind: Kind) -> Case {
        Case {
            name,
            file,
            kind,
            rest_speed: 0.0,
        }
    }

    pub fn by_name(name: &str) -> Option<Case> {
        CASES.iter().copied().find(|c| c.name == name)
    }

    /// The times to compare at. Thacker is looked at T/2 as well as T: at T the exact state
    /// equals the initial one, so a run in which nothing moved would pass there.
    pub fn looks(&self, scene: &Scene) -> Vec<Look> {
        let accuracy = |l1: f64| Limits {
            l1: Some(l1),
            ..Limits::default()
        };
        match self.kind {
            Kind::Ritter => vec![look("6 s", 6.0, accuracy(0.03))],
            Kind::Stoker => vec![look(
                "6 s",
                6.0,
                Limits {
                    front: Some(0.1),
                    ..accuracy(0.03)
                },
            )],
            Kind::ThackerRadial | Kind::ThackerPlanar => {
                let period = match self.kind {
                    Kind::ThackerRadial => THACKER_RADIAL.period(),
                    _ => THACKER_PLANAR.period(),
                };
                vec![
                    look("T/2", 0.5 * period, accuracy(0.10)),
                    look("T", period, accuracy(0.10)),
                ]
            }
            Kind::Lake => {
                let end = scene.spec.time.end;
                let rest = Limits {
                    max_speed: Some(self.rest_speed),
                    ..Limits::default()
                };
                vec![look(&format!("{end} s"), end, rest)]
            }
        }
    }

    /// The exact depth of this case over `scene`'s terrain.
    pub fn exact(&self, scene: &Scene) -> Result<Exact> {
        let g = scene.params.gravity as f64;
        Ok(match self.kind {
            Kind::Ritter => {
                let (x0, hl, _) = dam_of(scene)?;
                Box::new(move |p: DVec2, t| ritter(p.x, t, x0, hl, g).0)
            }
            Kind::Stoker => {
                let (x0, hl, hr) = dam_of(scene)?;
                let st = Stoker::new(x0, hl, hr.max(1e-300), g);
                Box::new(move |p: DVec2, t| st.at(p.x, t).0)
            }
            Kind::ThackerRadial => {
                Box::new(|p: DVec2, t| THACKER_RADIAL.depth((p - BOWL).length(), t))
            }
            Kind::ThackerPlanar => Box::new(|p: DVec2, t| {
                let q = p - BOWL;
                THACKER_PLANAR.depth(q.x, q.y, t)
            }),
            Kind::Lake => {
                let surface = self.lake_surface(scene)?;
                let terrain = scene.terrain.clone();
                Box::new(move |p: DVec2, _| surface.at(p, terrain.height_at(p)).max(0.0))
            }
        })
    }

    fn lake_surface(&self, scene: &Scene) -> Result<Depth> {
        match scene.water.as_slice() {
            [w] if matches!(w.depth, Depth::Surface { .. }) => Ok(w.depth),
            _ => Err(Error::bad(format!(
                "{}: a lake-at-rest validation case needs exactly one water block given by a level",
                scene.name
            ))),
        }
    }

    pub fn profile(&self) -> Profile {
        match self.kind {
            Kind::ThackerRadial | Kind::ThackerPlanar => Profile::Row { y: BOWL.y },
            _ => Profile::Strip,
        }
    }

    /// The depth whose first and last crossing along the profile is the front (or shoreline),
    /// and what it is called: the Ritter front at 5 % of the reservoir depth, Stoker's shock
    /// half-way up its step, the bowls' and the emerged lake's shorelines at 1 % of the
    /// deepest water.
    pub fn front(&self, scene: &Scene) -> Result<(f64, &'static str)> {
        let g = scene.params.gravity as f64;
        Ok(match self.kind {
            Kind::Ritter => (0.05 * dam_of(scene)?.1, "front (5 % of hl)"),
            Kind::Stoker => {
                let (x0, hl, hr) = dam_of(scene)?;
                let hm = Stoker::new(x0, hl, hr, g).middle_depth();
                (0.5 * (hr + hm), "shock (half-way up the step)")
            }
            Kind::ThackerRadial | Kind::ThackerPlanar | Kind::Lake => (
                0.01 * self.reference_depth(scene)?,
                "shoreline (1 % of the deepest water)",
            ),
        })
    }

    /// The deepest water at the start (m): it sets the physical speed bound and, for the
    /// paper's gas law, the rest density ρ0 = ρw · depth.
    pub fn reference_depth(&self, scene: &Scene) -> Result<f64> {
        Ok(match self.kind {
            Kind::Ritter | Kind::Stoker => dam_of(scene)?.1,
            Kind::ThackerRadial => THACKER_RADIAL.depth(0.0, 0.0),
            Kind::ThackerPlanar => THACKER_PLANAR.depth(0.0, 0.0, 0.0),
            Kind::Lake => {
                let exact = self.exact(scene)?;
                let grid = scene.field_grid;
                let mut deepest: f64 = 0.0;
                for j in 0..grid.ny {
                    for i in 0..grid.nx {
                        deepest = deepest.max(exact(grid.center(i, j), 0.0));
                    }
                }
                deepest
            }
        })
    }

    /// A speed no run of this case can reach without having gone wrong: five times the
    /// dry-bed front speed 2√(g d) of the deepest water.
    pub fn speed_bound(&self, scene: &Scene) -> Result<f64> {
        let g = scene.params.gravity as f64;
        Ok(5.0 * 2.0 * (g * self.reference_depth(scene)?).sqrt())
    }

    /// Whether the error must fall with the spacing (the lakes sit at round-off instead).
    pub fn converges(&self) -> bool {
        self.kind != Kind::Lake
    }
}

/// The centre of the Thacker bowls in the shipped scenes.
const BOWL: DVec2 = DVec2::new(2.0, 2.0);

fn look(label: &str, t: f64, limits: Limits) -> Look {
    Look {
        label: label.into(),
        t,
        limits,
    }
}
