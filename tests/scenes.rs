//! Every shipped scene, on the CPU and (with an adapter) the GPU backend: runs, conserves volume
//! to 1e-6, produces no NaN, keeps particles out of obstacles; falling water, inflows and open
//! edges; the plan only holds what a scene uses. (The paper's Figs. 8 and 9: tests/paper.rs.)

mod common;
use common::{backend, backends, scene};
use freshet::backend::BackendChoice;
use freshet::cpu::CpuBackend;
use freshet::model::plan::Plan;

/// How far the integral of the depth field may be from the particles' volume (relative): the
/// kernel's mass beyond closed walls and open edges (measured at most 9.2e-3, on the lakes and
/// the dam breaks, whose water touches the walls).
const FIELD_VOLUME_TOLERANCE: f64 = 1.5e-2;

/// Runs frame by frame and checks the invariants at each frame. Returns mean density spread and
/// mean p99 speed over frames after the first.
fn run_checked(file: &str, sets: &[&str], until: Option<f64>, on: BackendChoice) -> (f64, f64) {
    let s = scene(file, sets);
    let started = std::time::Instant::now();
    let mut b = backend(&s, on);
    let end = until.unwrap_or(s.spec.time.end).min(s.spec.time.end);
    eprintln!("{file} ({on:?}): running to t = {end} s");
    let every = s.spec.time.output_every;
    let (mut spread, mut p99, mut n) = (0.0, 0.0, 0);
    let mut worst_field = 0.0f64;
    let mut t = 0.0;
    while t < end - 1e-9 {
        t = (t + every).min(end);
        b.advance_to(t).unwrap_or_else(|e| panic!("{file}: {e}"));
        let st = b.stats().unwrap();
        assert_eq!(st.nan_count, 0, "{file}: NaN at t = {t}");
        assert!(
            st.ledger_error <= 1e-6,
            "{file}: ledger error {} at t = {t}",
            st.ledger_error
        );
        // Conservation that can fail: the depth field integrated over the field grid against
        // the volume the particles carry (Σ m/ρw). The ledger is bookkeeping over the same
        // masses; this sees kernel mass lost at open edges, walls, obstacles and NoData.
        // Only where the field grid resolves the particle lattice: on a grid coarser than the
        // spacing (Jacksboro's 74 × 92 m DEM cells under 27 m particles whose h falls to 20 m
        // where the water collects) the cell-centre sum is a quadrature of a kernel it cannot
        // see (7 % off there), not a conservation check.
        let g = s.field_grid;
        if g.dx.max(g.dy) <= s.spacing {
            let field = b.depth_field(&g).unwrap();
            let integral: f64 = field.iter().sum::<f64>() * g.dx * g.dy;
            let rel = (integral - st.volume).abs() / st.volume.max(1e-300);
            worst_field = worst_field.max(rel);
            assert!(
                rel <= FIELD_VOLUME_TOLERANCE,
                "{file} ({on:?}): ∫ depth dA = {integral:.6e} m³ but the particles carry {:.6e} m³ ({rel:.2e}) at t = {t}",
                st.volume
            );
        }
        let snap = b.snapshot().unwrap();
        for (k, p) in snap.pos.iter().enumerate() {
            for o in &s.obstacles {
                assert!(
                    !o.contains(*p),
                    "{file}: particle #{} inside an obstacle at t = {t}",
                    snap.id[k]
                );
            }
        }
        spread += st.density_spread;
        p99 += st.p99_speed;
        n += 1;
    }
    eprintln!(
        "{file} ({on:?}): {} steps in {:.1} s; worst |∫ depth dA − Σ m/ρw| / V = {worst_field:.2e}",
        b.steps(),
        started.elapsed().as_secs_f64()
    );
    (spread / n as f64, p99 / n as f64)
}

#[test]
fn every_shipped_scene_keeps_its_invariants() {
    let files = common::shipped_scene_files();
    for name in [
        "ritter",
        "stoker",
        "thacker_radial",
        "thacker_planar",
        "lake_immersed",
        "lake_emerged",
        "noisy_restraint",
        "obstacles",
        "default",
    ] {
        assert!(
            files.contains(&format!("{name}.toml")),
            "scenes/{name}.toml is part of the contract"
        );
    }
    for f in &files {
        // The long lakes are covered in full by the analytic tests; the real-terrain scenes
        // are long benchmarks (their first 20 s here: the Jacksboro drop has landed by then),
        // and need the shared data.
        let until = if f.starts_with("lake") {
            Some(10.0)
        } else if ["merewether.toml", "jacksboro.toml", "zurich.toml"].contains(&f.as_str()) {
            if common::data_dir().is_none() {
                continue;
            }
            Some(20.0)
        } else {
            None
        };
        for on in backends() {
            run_checked(f, &[], until, on);
        }
    }
}

/// A checkpoint continues every shipped scene exactly, on each backend: the state saved after
/// three output frames, loaded into a fresh backend and run on, ends bit for bit where the
/// uninterrupted run does (inflows too: their pending volume, random stream and the points a
/// GPU had drawn ahead are part of the state).
#[test]
fn every_shipped_scene_resumes_bit_for_bit() {
    let files = common::shipped_scene_files();
    for f in &files {
        if f == "merewether.toml" && common::data_dir().is_none() {
            continue;
        }
        let s = scene(f, &[]);
        let every = s.spec.time.output_every;
        let (t1, t2) = (
            (3.0 * every).min(s.spec.time.end),
            (5.0 * every).min(s.spec.time.end),
        );
        for on in backends() {
            let mut a = backend(&s, on);
            a.advance_to(t1).unwrap();
            let saved = a.save_state().unwrap();
            a.advance_to(t2).unwrap();
            let mut b = backend(&s, on);
            b.load_state(&saved).unwrap();
            b.advance_to(t2).unwrap();
            let (sa, sb) = (a.stats().unwrap(), b.stats().unwrap());
            eprintln!(
                "{f} ({on:?}): resumed at {t1} s, compared at {t2} s: {} particles, {} emitted",
                sa.active, sa.emitted
            );
            assert!(
                a.save_state().unwrap() == b.save_state().unwrap(),
                "{f} ({on:?}): the resumed state differs from the uninterrupted one"
            );
            assert_eq!(sa, sb, "{f} ({on:?}): statistics differ");
        }
    }
}

#[test]
fn the_plan_holds_only_what_a_scene_uses() {
    let plan = |f: &str| {
        let s = scene(f, &[]);
        let b = CpuBackend::new(&s).unwrap();
        Plan::for_scene(&s, b.boundary_count(), b.merge_rule().as_ref())
    };
    let ritter = plan("ritter.toml");
    let names = ritter.names();
    for absent in ["restraint", "emission", "removal", "airborne", "gauges"] {
        assert!(
            !names.contains(&absent),
            "ritter has no {absent} pass: {names:?}"
        );
    }
    let forces = &ritter
        .passes
        .iter()
        .find(|p| p.name == "forces")
        .unwrap()
        .detail;
    assert!(
        !forces.contains("bed") && !forces.contains("boundary"),
        "flat bed, no obstacles: {forces}"
    );
    let obstacles = plan("obstacles.toml");
    assert!(obstacles.names().contains(&"removal") && obstacles.names().contains(&"gauges"));
    assert!(obstacles
        .passes
        .iter()
        .any(|p| p.name == "forces" && p.detail.contains("boundary particles")));
    let noisy = plan("noisy_restraint.toml");
    assert!(noisy.names().contains(&"restraint"));
    assert!(noisy
        .passes
        .iter()
        .any(|p| p.name == "forces" && p.detail.contains("Analytic bed")));
}

#[test]
fn airborne_water_falls_and_joins_the_sheet() {
    for on in backends() {
        airborne_on(on);
    }
}

fn airborne_on(on: BackendChoice) {
    let s = scene(
        "default.toml",
        &["water.0.drop_height=5.0", "time.end=4.0", "time.fields=[]"],
    );
    let mut b = backend(&s, on);
    let st0 = b.stats().unwrap();
    assert!(st0.airborne > 0 && st0.active == 0);
    b.advance_to(0.5).unwrap();
    assert!(
        b.stats().unwrap().airborne == st0.airborne,
        "still falling after 0.5 s (5 m takes 1 s)"
    );
    b.advance_to(4.0).unwrap();
    let st = b.stats().unwrap();
    assert_eq!(st.airborne, 0, "all landed after 4 s");
    assert!(st.ledger_error <= 1e-6 && st.nan_count == 0);
}

#[test]
fn inflow_emits_its_discharge_and_open_edges_remove_water() {
    for on in backends() {
        inflow_on(on);
    }
}

fn inflow_on(on: BackendChoice) {
    let text = r#"
[terrain]
kind = "slope"
size = [20.0, 4.0]
cell = 0.25
slope = [-0.2, 0.0]
[boundary]
east = "open"
[particles]
spacing = 0.2
[time]
end = 20.0
output_every = 1.0
[[inflow]]
region = { circle = [2.0, 2.0, 1.0] }
discharge = 0.5
emit_depth = 0.1
"#;
    let s = inline_scene(text, "inflow");
    let mut b = backend(&s, on);
    b.advance_to(20.0).unwrap();
    let st = b.stats().unwrap();
    eprintln!(
        "{on:?}: in {} m³ ({} particles), out {} m³ ({}), ledger {:.1e}",
        st.volume_in, st.emitted, st.volume_out, st.removed, st.ledger_error
    );
    // 10 m³ asked for; emitted to within one particle volume (0.004 m³).
    assert!(
        (st.volume_in - 10.0).abs() <= 0.004 + 1e-9,
        "inflow volume {}",
        st.volume_in
    );
    assert!(
        st.volume_out > 0.0 && st.removed > 0,
        "water left through the open east edge"
    );
    assert!(st.ledger_error <= 1e-6);
}

#[test]
fn a_supercritical_jet_leaves_its_inflow_as_a_lattice() {
    for on in backends() {
        jet_on(on);
    }
}

/// A Froude 5 jet (4.95 m/s, 0.1 m deep) on open, flat ground: nothing in its way, so no
/// particle may go much faster than it was emitted. Points drawn at random in the inflow's
/// region put particles a fraction of Δx apart, and shot some out at 19.9 m/s within 0.2 s.
fn jet_on(on: BackendChoice) {
    let text = r#"
[terrain]
kind = "flat"
size = [12.0, 4.0]
cell = 0.05
[particles]
spacing = 0.1
[boundary]
west = "open"
east = "open"
[time]
end = 1.0
output_every = 0.1
[[inflow]]
region = { rect = [0.2, 1.6, 0.6, 2.4] }
discharge = 0.4
emit_depth = 0.1
velocity = [4.95, 0.0]
"#;
    let s = inline_scene(text, "jet");
    let mut b = backend(&s, on);
    let mut fastest: f64 = 0.0;
    for k in 1..=10 {
        b.advance_to(0.1 * k as f64).unwrap();
        fastest = fastest.max(b.stats().unwrap().max_speed);
    }
    let st = b.stats().unwrap();
    eprintln!("{on:?}: fastest {fastest:.3} m/s, {} particles", st.emitted);
    assert!(fastest <= 1.25 * 4.95, "a particle reached {fastest} m/s");
    assert!((st.volume_in - 0.4).abs() <= 0.001 + 1e-9);
    assert!(st.ledger_error <= 1e-6 && st.nan_count == 0);
}

/// A scene written out in the test, named `name`.
fn inline_scene(text: &str, name: &str) -> freshet::scene::Scene {
    let file = format!("{name}.toml");
    freshet::scene::Scene::from_text(text, &file, name, std::path::Path::new("."), &[]).unwrap()
}
