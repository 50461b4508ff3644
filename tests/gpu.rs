//! The GPU backend against the CPU reference (issue 3): every WGSL module validates without an
//! adapter (naga); under CI an adapter exists (lavapipe) and these tests fail rather than skip
//! without one; from the same initial state the two backends agree on the shipped scenes.

mod common;
use freshet::backend::BackendChoice;
use freshet::backend::{Backend, FrameStats};
use freshet::cpu::CpuBackend;
use freshet::gpu::{GpuBackend, GpuContext};
use freshet::model::analytic::Stoker;
use freshet::scene::Scene;
use freshet::validation::{
    dam_break_l1, dam_of, front_position, simulate_on, thacker_l1, Outcome, THACKER_PLANAR,
    THACKER_RADIAL,
};

#[test]
fn every_shader_validates_without_an_adapter() {
    for (name, src) in freshet::gpu::shader_sources() {
        common::validate_wgsl(name, &src);
    }
}

/// The GPU context, or None outside CI when there is no adapter. Under CI no adapter is a failure.
fn context() -> Option<GpuContext> {
    match GpuContext::new().expect("GPU device") {
        Some(c) => {
            eprintln!("adapter: {}", c.describe());
            Some(c)
        }
        None => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI: no GPU adapter found; lavapipe (mesa-vulkan-drivers) must be installed"
            );
            eprintln!("skipping: no GPU adapter");
            None
        }
    }
}

fn gpu(scene: &Scene) -> Option<GpuBackend> {
    context().map(|c| GpuBackend::with_context(c, scene).expect("GPU backend"))
}

/// Relative L1 difference of two depth fields.
fn rel_l1(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum();
    let den: f64 = b.iter().map(|y| y.abs()).sum();
    num / den.max(1e-300)
}

fn close(what: &str, a: f64, b: f64, rel: f64, abs: f64) {
    assert!(
        (a - b).abs() <= rel * b.abs() + abs,
        "{what}: gpu {a} vs cpu {b}"
    );
}

/// GPU and CPU runs of a scene from the same initial state with the same fixed step, and, as
/// the control, a CPU run from that state perturbed at f32 resolution: how far the scene itself
/// carries a rounding-level difference in `steps` steps.
struct Parity {
    depth_l1: f64,
    control_l1: f64,
    cpu: FrameStats,
    gpu: FrameStats,
}

fn fixed_step_scene(file: &str) -> Scene {
    // A third of the initial stable step, sub-stepped if the flow speeds up, so that both
    // backends take the same steps.
    let probe = CpuBackend::new(&common::scene(file, &[])).unwrap();
    let dt = format!("time.dt={:.6e}", probe.stable_dt().0 / 3.0);
    common::scene(file, &[dt.as_str(), "time.substep=true"])
}

/// The CPU backend from the scene's initial state perturbed at f32 resolution (each position,
/// velocity, density and h moved by up to one f32 rounding step, 2⁻²⁴ relative).
fn perturbed_at_f32(s: &Scene) -> CpuBackend {
    let mut c = CpuBackend::new(s).unwrap();
    let mut p = c.particles().clone();
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut jitter = |x: f64| {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
        x * (1.0 + u * 2f64.powi(-24))
    };
    for v in [&mut p.pos, &mut p.vel] {
        for q in v.iter_mut() {
            *q = glam::DVec2::new(jitter(q.x), jitter(q.y));
        }
    }
    for v in [&mut p.rho, &mut p.h] {
        for q in v.iter_mut() {
            *q = jitter(*q);
        }
    }
    c.set_particles(p);
    c
}

fn parity(file: &str, steps: u64) -> Option<Parity> {
    let s = fixed_step_scene(file);
    let mut g = gpu(&s)?;
    let mut c = CpuBackend::new(&s).unwrap();
    let mut k = perturbed_at_f32(&s);
    c.advance(s.spec.time.end, steps).unwrap();
    g.advance(s.spec.time.end, steps).unwrap();
    k.advance(s.spec.time.end, steps).unwrap();
    // The GPU's clock sums f32 steps; a difference at that level is not realigned (a sliver
    // step would apply a whole step's restraint). Sub-stepping may split a step differently
    // where the stable step is right at a threshold: then finish all runs at the same time.
    let t = c.time().max(g.time()).max(k.time());
    if t - c.time().min(g.time()).min(k.time()) > 1e-6 * t.max(1.0) {
        c.advance_to(t).unwrap();
        g.advance_to(t).unwrap();
        k.advance_to(t).unwrap();
    }
    let grid = s.field_grid;
    let cf = c.depth_field(&grid).unwrap();
    let p = Parity {
        depth_l1: rel_l1(&g.depth_field(&grid).unwrap(), &cf),
        control_l1: rel_l1(&k.depth_field(&grid).unwrap(), &cf),
        cpu: c.stats().unwrap(),
        gpu: g.stats().unwrap(),
    };
    eprintln!(
        "{file}: t = {:.4} s after {} steps: depth rel L1 gpu {:.3e}, cpu perturbed at f32 resolution {:.3e}",
        c.time(),
        c.steps(),
        p.depth_l1,
        p.control_l1
    );
    Some(p)
}

/// The shipped scenes that run without the shared data.
const SHIPPED: &[&str] = &[
    "ritter.toml",
    "stoker.toml",
    "thacker_radial.toml",
    "thacker_planar.toml",
    "lake_immersed.toml",
    "lake_emerged.toml",
    "obstacles.toml",
    "noisy_restraint.toml",
    "default.toml",
];

/// Pass-level parity: one step from the same mid-run state (the CPU state after 60 steps,
/// loaded into the GPU backend through the shared checkpoint format).
#[test]
fn one_step_from_the_same_state_agrees_on_every_shipped_scene() {
    if context().is_none() {
        return;
    }
    for file in SHIPPED {
        let s = fixed_step_scene(file);
        let mut g = gpu(&s).unwrap();
        let mut c = CpuBackend::new(&s).unwrap();
        c.advance(s.spec.time.end, 60).unwrap();
        g.load_state(&c.save_state().unwrap()).unwrap();
        c.advance(s.spec.time.end, 1).unwrap();
        g.advance(s.spec.time.end, 1).unwrap();
        let (a, b) = (c.snapshot().unwrap(), g.snapshot().unwrap());
        assert_eq!(a.id, b.id, "{file}: same particles");
        // Velocity scale: the fastest particle, or a tenth of the wave speed of the deepest
        // water (a lake at rest has no fast particle).
        let dmax = a.rho.iter().fold(0.0f64, |m, &r| m.max(r)) / 1000.0;
        let vmax = a
            .vel
            .iter()
            .map(|v| v.length())
            .fold(0.1 * (9.81 * dmax).sqrt(), f64::max);
        let (mut drho, mut dv, mut dx) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..a.id.len() {
            drho = drho.max((a.rho[i] - b.rho[i]).abs() / a.rho[i].max(1e-9));
            dv = dv.max((a.vel[i] - b.vel[i]).length() / vmax);
            dx = dx.max((a.pos[i] - b.pos[i]).length() / s.spacing);
        }
        eprintln!(
            "{file}: one step at t = {:.3} s: max rel Δρ {drho:.2e}, max |Δv|/v_max {dv:.2e}, max |Δx|/Δx {dx:.2e}",
            c.time()
        );
        assert!(drho < 1e-4 && dv < 1e-4 && dx < 1e-4, "{file}");
        let (cs, gs) = (c.stats().unwrap(), g.stats().unwrap());
        assert_eq!(cs.active, gs.active, "{file}");
        assert_eq!(cs.removed, gs.removed, "{file}");
        close(
            "neighbours",
            gs.neighbours_mean,
            cs.neighbours_mean,
            1e-6,
            0.0,
        );
        close("spread", gs.density_spread, cs.density_spread, 1e-3, 1e-7);
        close("volume", gs.volume, cs.volume, 1e-6, 0.0);
        close("energy", gs.energy, cs.energy, 1e-5, 0.0);
        assert!(gs.ledger_error < 1e-6, "{file}: ledger {}", gs.ledger_error);
    }
}

/// 200 steps: the depth fields agree within 1e-3 relative L1, or, where the scene amplifies
/// rounding (dry fronts, impacts), within 4 × what one f32-level perturbation of the initial
/// state does to the CPU run (the GPU rounds at every step, the control once). Particle
/// counts agree exactly; volume, neighbours, density spread and energy each within a fixed
/// bound of their own (relative), whatever the depth fields do.
#[test]
fn shipped_scenes_agree_after_200_steps() {
    if context().is_none() {
        return;
    }
    // Relative bounds per quantity, each about 3–5 × the worst difference measured on lavapipe
    // (issue 13's note lists them): one set where the flow is smooth, a wider one for the two
    // scenes whose dry front (Ritter) or impacts (obstacles) amplify rounding, as the control
    // run shows. Volume is a sum of the same f32 masses and stays tight everywhere.
    let bounds = |file: &str| -> [(&str, f64); 4] {
        if matches!(file, "ritter.toml" | "obstacles.toml") {
            [
                ("volume", 1e-6),
                ("neighbours", 5e-2),
                ("density spread", 0.25),
                ("energy", 3e-2),
            ]
        } else {
            [
                ("volume", 1e-6),
                ("neighbours", 2e-3),
                ("density spread", 5e-4),
                ("energy", 2e-4),
            ]
        }
    };
    for file in SHIPPED {
        let p = parity(file, 200).unwrap();
        let limit = 1e-3f64.max(4.0 * p.control_l1);
        assert!(p.depth_l1 <= limit, "{file}: L1 {} > {limit}", p.depth_l1);
        let (c, g) = (&p.cpu, &p.gpu);
        assert_eq!(g.active, c.active, "{file}");
        assert_eq!(g.removed, c.removed, "{file}");
        assert!(g.ledger_error <= 1e-6 && g.nan_count == 0, "{file}");
        let values = [
            (g.volume, c.volume),
            (g.neighbours_mean, c.neighbours_mean),
            (g.density_spread, c.density_spread),
            (g.energy, c.energy),
        ];
        for ((what, bound), (a, b)) in bounds(file).iter().zip(values) {
            let rel = (a - b).abs() / b.abs().max(1e-300);
            eprintln!("{file}: {what}: gpu {a:.6e} cpu {b:.6e} relative difference {rel:.2e} (bound {bound:.0e})");
            assert!(
                rel <= *bound,
                "{file}: {what}: gpu {a} vs cpu {b}: {rel:.2e} > {bound:.0e}"
            );
        }
    }
}

/// A validation scene on the GPU backend (None without an adapter outside CI).
fn on_gpu(file: &str, sets: &[&str], t: f64) -> Option<(Scene, Outcome)> {
    context()?;
    let s = common::scene(file, sets);
    let o = simulate_on(&s, t, BackendChoice::Gpu).unwrap();
    assert!(
        o.stats.ledger_error <= 1e-6 && o.stats.nan_count == 0,
        "{file}"
    );
    Some((s, o))
}

/// The analytic acceptance limits of the CPU backend hold on the GPU backend.
#[test]
fn gpu_dam_breaks_meet_the_acceptance_limits() {
    let Some((s, o)) = on_gpu("ritter.toml", &[], 6.0) else {
        return;
    };
    let e = dam_break_l1(&s, &o, 6.0).unwrap();
    eprintln!("gpu ritter: relative L1 {e:.5} ({:.1} s)", o.wall_s);
    assert!(e <= 0.03, "ritter L1 {e}");
    let (s, o) = on_gpu("stoker.toml", &[], 6.0).unwrap();
    let e = dam_break_l1(&s, &o, 6.0).unwrap();
    let (x0, hl, hr) = dam_of(&s).unwrap();
    let st = Stoker::new(x0, hl, hr, 9.81);
    let shock = front_position(&o, 0.5 * (hr + st.middle_depth()));
    eprintln!(
        "gpu stoker: relative L1 {e:.5}, shock at {shock:.4} m ({:.1} s)",
        o.wall_s
    );
    assert!(e <= 0.03, "stoker L1 {e}");
    assert!((shock - st.shock(6.0)).abs() <= 0.1, "shock at {shock}");
}

/// Thacker at T/2 (where the exact state is furthest from the initial one, so a run that does
/// not move fails) and at T.
#[test]
fn gpu_thacker_meets_the_acceptance_limits() {
    for (file, period, planar) in [
        ("thacker_radial.toml", THACKER_RADIAL.period(), false),
        ("thacker_planar.toml", THACKER_PLANAR.period(), true),
    ] {
        let Some((_, start)) = on_gpu(file, &["time.fields=[]"], 1e-9) else {
            return;
        };
        let still = thacker_l1(&start, 0.5 * period, planar);
        for k in [0.5, 1.0] {
            let (_, o) = on_gpu(file, &[], k * period).unwrap();
            let e = thacker_l1(&o, k * period, planar);
            eprintln!(
                "gpu {file}: relative L1 at {k} T {e:.5} ({:.1} s); the initial state against T/2: {still:.5}",
                o.wall_s
            );
            assert!(e <= 0.10, "{file} at {k} T: {e}");
            if k == 0.5 {
                assert!(
                    still > 3.0 * e,
                    "{file}: the motion matters: {still} vs {e}"
                );
            }
        }
    }
}

/// The balanced bed keeps the SWASHES lakes at rest for 100 s in f32: the residual is f32
/// round-off of positions on a 25 m domain (measured 5.9e-5 and 2.5e-5 m/s), bounded at 1e-4
/// m/s; the CPU's own bound, in tests/analytic.rs, is 1e-10.
#[test]
fn gpu_lakes_stay_at_rest() {
    for (file, limit) in [("lake_immersed.toml", 1e-4), ("lake_emerged.toml", 1e-4)] {
        let Some((_, o)) = on_gpu(file, &[], 100.0) else {
            return;
        };
        eprintln!(
            "gpu {file}: max speed at 100 s {:.3e} m/s ({:.1} s)",
            o.stats.max_speed, o.wall_s
        );
        assert!(o.stats.max_speed <= limit, "{file}: {}", o.stats.max_speed);
    }
}

/// A lake 25 km from the origin of a 32 km bowl: there f32 positions are 2 mm apart, so the
/// lattice is placed on the f32 grid before it is balanced, and the bed is sampled from the
/// position's offset to its terrain node rather than from x / dx. Without the two the lake
/// reached p99 1.5e-4 m/s by 120 s (max 1.9e-4); with them 1.05e-5 (1.3e-5).
#[test]
fn a_lake_far_from_the_origin_stays_at_rest_in_f32() {
    let text = "[terrain]\nkind = \"bowl\"\nsize = [31937.3, 31937.3]\ncell = 74.3\n\
        bowl_depth = 60.0\nbowl_radius = 6000.0\ncenter = [25000.0, 25000.0]\n\
        [particles]\nspacing = 237.0\n[time]\nend = 120.0\noutput_every = 20.0\n\
        [[water]]\nregion = { rect = [-1e9, -1e9, 1e9, 1e9] }\nlevel = -10.0\n";
    let s = Scene::from_text(text, "far.toml", "far", std::path::Path::new("."), &[]).unwrap();
    let Some(mut g) = gpu(&s) else {
        return;
    };
    g.advance_to(120.0).unwrap();
    let st = g.stats().unwrap();
    eprintln!(
        "far lake at 120 s: max {:.2e}, p99 {:.2e} m/s ({} particles)",
        st.max_speed, st.p99_speed, st.active
    );
    assert!(st.active > 1500, "{} particles", st.active);
    assert!(
        st.p99_speed <= 5e-5 && st.max_speed <= 6e-5,
        "p99 {:.2e}, max {:.2e} m/s",
        st.p99_speed,
        st.max_speed
    );
}

/// The up-front limits check names the buffer that does not fit, its size, the limit, and the
/// largest particle count that would fit (WebGPU's default limits: 128 MiB per storage buffer).
#[test]
fn scenes_too_large_for_the_adapter_are_refused_with_the_number() {
    use freshet::gpu::resident::Sizes;
    let small = Sizes {
        capacity: 1000,
        max_cells: 100,
        batch: 64,
        terrain_cells: 100,
        boundary: 0,
        boundary_cells: 1,
        geo: 0,
        emit_words: 0,
    };
    // Every pipeline fits WebGPU's default of 8 storage buffers per stage; the downlevel
    // minimum of 4 is refused, naming the widest entry point.
    let limits = wgpu::Limits::default();
    assert!(small.check(&limits).is_ok());
    let e = small
        .check(&wgpu::Limits::downlevel_defaults())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("up to 8 storage buffers") && e.contains("allows 4"),
        "{e}"
    );
    let sizes = |capacity| Sizes {
        capacity,
        max_cells: 10_000,
        batch: 64,
        terrain_cells: 10_000,
        boundary: 0,
        boundary_cells: 1,
        geo: 0,
        emit_words: 0,
    };
    assert!(sizes(1_000_000).check(&limits).is_ok());
    let e = sizes(20_000_000).check(&limits).unwrap_err().to_string();
    eprintln!("{e}");
    assert!(e.contains("320000000 bytes"), "{e}");
    assert!(e.contains("134217728"), "{e}");
    assert!(e.contains("at most 8388608 particles"), "{e}");
    // The neighbour views hold 2048 slots per texture row: the downlevel 2048 rows hold 4 Mi.
    let short_rows = wgpu::Limits {
        max_texture_dimension_2d: 2048,
        ..limits
    };
    assert!(sizes(4_194_304).check(&short_rows).is_ok());
    let e = sizes(5_000_000).check(&short_rows).unwrap_err().to_string();
    assert!(
        e.contains("neighbour views need 2442 rows")
            && e.contains("allows 2048 (max_texture_dimension_2d)")
            && e.contains("at most 4194304 particles"),
        "{e}"
    );
    // The static tables are textures of the same layout: a DEM of 5 M cells needs 2442 rows.
    let big_dem = Sizes {
        terrain_cells: 5_000_000,
        ..sizes(1000)
    };
    assert!(big_dem.check(&limits).is_ok());
    let e = big_dem.check(&short_rows).unwrap_err().to_string();
    assert!(
        e.contains("terrain table has 5000000 entries") && e.contains("2048 rows"),
        "{e}"
    );
    // A DEM larger than one storage buffer (20 M cells, 160 MB) fits a texture of 16384 rows.
    let huge_dem = Sizes {
        terrain_cells: 20_000_000,
        ..sizes(1000)
    };
    let tall = wgpu::Limits {
        max_texture_dimension_2d: 16384,
        ..limits
    };
    assert!(
        huge_dem.check(&tall).is_ok(),
        "{:?}",
        huge_dem.check(&tall).err()
    );
}

fn assert_same_particles(
    what: &str,
    a: &freshet::backend::Snapshot,
    b: &freshet::backend::Snapshot,
) {
    assert_eq!(a.id, b.id, "{what}: ids");
    for i in 0..a.id.len() {
        assert!(
            a.pos[i] == b.pos[i]
                && a.vel[i] == b.vel[i]
                && a.rho[i] == b.rho[i]
                && a.h[i] == b.h[i],
            "{what}: particle {} differs: {:?} {:?} vs {:?} {:?}",
            a.id[i],
            a.pos[i],
            a.vel[i],
            b.pos[i],
            b.vel[i]
        );
    }
}

/// GPU runs are reproducible bit for bit: cells are ordered by particle id, so the order of
/// the neighbour sums does not depend on the atomics. The same calls give the same particles,
/// and a checkpointed run resumed on a new backend continues exactly. (Batches must begin at the
/// same steps: the device's time left is an f32 chain, restarted from the host's f64 clock at
/// each batch.) Obstacles: boundary particles, push-out and an open edge that removes water.
#[test]
fn gpu_runs_are_reproducible_and_resume_bit_for_bit() {
    let s = common::scene("obstacles.toml", &[]);
    let run = |b: &mut GpuBackend, until: &[f64]| {
        for &t in until {
            while !b.advance(t, 5).unwrap() {}
        }
    };
    let Some(mut a) = gpu(&s) else {
        return;
    };
    run(&mut a, &[5.0, 10.0]);
    let mut a2 = gpu(&s).unwrap();
    run(&mut a2, &[5.0, 10.0]);
    assert_same_particles(
        "the same run twice",
        &a.snapshot().unwrap(),
        &a2.snapshot().unwrap(),
    );
    let mut c = gpu(&s).unwrap();
    run(&mut c, &[5.0]);
    let state = c.save_state().unwrap();
    let mut d = gpu(&s).unwrap();
    d.load_state(&state).unwrap();
    run(&mut d, &[10.0]);
    assert_eq!(d.steps(), a.steps());
    assert_same_particles(
        "resumed at 5 s",
        &a.snapshot().unwrap(),
        &d.snapshot().unwrap(),
    );
    let st = a.stats().unwrap();
    assert!(st.removed > 0, "water left through the open edge");
    assert_eq!(d.stats().unwrap().removed, st.removed);
}

/// The neighbour grid is a window over the water, not the domain: a 20 m pool on a 2 km
/// plain stores a few hundred cells where the whole domain has some 200 000, and the run
/// agrees with the CPU reference as on any scene (the window moves no cell boundary).
#[test]
fn the_gpu_grid_spans_the_water_not_the_domain() {
    let text =
        "name = \"pool\"\n[terrain]\nkind = \"flat\"\nsize = [2000.0, 2000.0]\ncell = 10.0\n\
                [particles]\nspacing = 1.0\n[time]\nend = 2.0\noutput_every = 1.0\n\
                [[water]]\nregion = { rect = [990.0, 990.0, 1010.0, 1010.0] }\ndepth = 0.5\n";
    let dir = tempfile::tempdir().unwrap();
    let s = Scene::from_text(text, "pool.toml", "pool", dir.path(), &[]).unwrap();
    let Some(mut g) = gpu(&s) else { return };
    let mut c = CpuBackend::new(&s).unwrap();
    g.advance_to(2.0).unwrap();
    c.advance_to(2.0).unwrap();
    let (stored, domain) = g.grid_cells();
    eprintln!("grid: {stored} cells stored of {domain}");
    assert!(domain > 100_000, "{domain}");
    assert!(stored > 0 && stored * 100 < domain, "{stored} of {domain}");
    let (gs, cs) = (g.stats().unwrap(), c.stats().unwrap());
    close("volume", gs.volume, cs.volume, 1e-5, 0.0);
    close("max speed", gs.max_speed, cs.max_speed, 2e-2, 1e-3);
    let grid = s.field_grid;
    let l1 = rel_l1(
        &g.depth_field(&grid).unwrap(),
        &c.depth_field(&grid).unwrap(),
    );
    assert!(l1 < 1e-2, "depth fields differ by {l1}");
}

/// The stress case deep_beside_shallow's scene: a bore of 100 m running over 1 cm, to 3 s, with
/// `model` keys added.
fn bore(model: &str) -> Scene {
    let text = format!(
        "[terrain]\nkind = \"flat\"\nsize = [400.0, 40.0]\ncell = 2.0\n\
        [particles]\nspacing = 4.0\n[model]\n{model}\n[time]\nend = 3.0\noutput_every = 1.0\n\
        [[water]]\nregion = {{ rect = [0.0, 0.0, 100.0, 40.0] }}\ndepth = 100.0\n\
        [[water]]\nregion = {{ rect = [100.0, 0.0, 400.0, 40.0] }}\ndepth = 0.01\n"
    );
    Scene::from_text(&text, "bore.toml", "bore", std::path::Path::new("."), &[]).unwrap()
}

/// The bore without the momentum-conserving depth gradient, which would push the light
/// particles ahead instead of letting it overrun them: the light particles it overruns are
/// absorbed on both backends alike (docs/architecture.md §4.13), mass is kept, and they no
/// longer pile up ahead of it (528 neighbours without the absorption).
#[test]
fn overrun_particles_are_absorbed_alike_on_both_backends() {
    let s = bore("momentum_ratio = 0.0");
    let run = |b: &mut dyn Backend| {
        b.advance_to(3.0).unwrap();
        let st = b.stats().unwrap();
        assert!(st.ledger_error <= 1e-6 && st.nan_count == 0, "{st:?}");
        assert_eq!(st.active + st.merged, 1000, "{st:?}");
        assert!(st.neighbours_max <= 64, "{st:?}");
        st
    };
    let cpu = run(&mut CpuBackend::new(&s).unwrap());
    eprintln!("cpu: {} merged, max speed {:.2}", cpu.merged, cpu.max_speed);
    assert!(cpu.merged >= 100, "{cpu:?}");
    let Some(mut g) = gpu(&s) else { return };
    let gpu = run(&mut g);
    eprintln!("gpu: {} merged, max speed {:.2}", gpu.merged, gpu.max_speed);
    close("merged", gpu.merged as f64, cpu.merged as f64, 0.1, 0.0);
    close("max speed", gpu.max_speed, cpu.max_speed, 0.05, 0.0);
}

/// The bore with the default model: between the heavy and the light particles the depth
/// gradient is the momentum-conserving pair (docs/architecture.md §4.6), alike on both
/// backends. Its front stays below the dam break's 2√(g d) = 62.6 m/s at every step, and
/// energy does not grow (14.2 and 14.9 m/s by 3 s); without it the front reached 44.1 m/s by 3 s and went on
/// accelerating (74.8 m/s by 7 s).
#[test]
fn the_bore_conserves_momentum_between_unequal_masses_alike_on_both_backends() {
    let s = bore("");
    let run = |b: &mut dyn Backend| {
        let e0 = b.stats().unwrap().energy;
        b.advance_to(3.0).unwrap();
        let st = b.stats().unwrap();
        assert!(st.ledger_error <= 1e-6 && st.nan_count == 0, "{st:?}");
        assert!(st.peak_speed < 62.6, "{st:?}");
        assert!(
            st.energy <= e0 * (1.0 + 1e-6),
            "energy {e0} -> {}",
            st.energy
        );
        st
    };
    let cpu = run(&mut CpuBackend::new(&s).unwrap());
    eprintln!(
        "cpu: peak speed {:.2}, neighbours {}",
        cpu.peak_speed, cpu.neighbours_max
    );
    let Some(mut g) = gpu(&s) else { return };
    let gpu = run(&mut g);
    eprintln!(
        "gpu: peak speed {:.2}, neighbours {}",
        gpu.peak_speed, gpu.neighbours_max
    );
    close("peak speed", gpu.peak_speed, cpu.peak_speed, 0.1, 0.0);
    close("energy", gpu.energy, cpu.energy, 1e-3, 0.0);
}

/// The guard keeps water `GUARD_CLEARANCE` Δx out of obstacles (docs/architecture.md §4.5), alike
/// on both backends: a sheet thrown at 4 m/s at a box, a square 0.1 m beside it (so that a push
/// out of one can land in the other and must be undone), a diamond turned the other way round
/// with a corner toward the flow, and a cylinder. No particle is ever inside one, or closer than
/// the clearance (closest 0.032 m on the CPU and 0.030 on the GPU at the frames, clearance
/// 0.03; with the clearance at 0.05 Δx it fails at 0.005).
#[test]
fn the_guard_keeps_its_clearance_from_obstacles_alike_on_both_backends() {
    let text = "[terrain]\nkind = \"flat\"\nsize = [6.0, 4.0]\ncell = 0.05\n\
        [particles]\nspacing = 0.1\n[time]\nend = 1.5\noutput_every = 0.5\n\
        [[water]]\nregion = { rect = [0.5, 0.5, 2.0, 3.5] }\ndepth = 0.1\nvelocity = [4.0, 0.0]\n\
        [[obstacle]]\nkind = \"box\"\nrect = [3.0, 0.6, 3.5, 1.6]\n\
        [[obstacle]]\nkind = \"polygon\"\nvertices = [[3.6, 0.6], [4.1, 0.6], [4.1, 1.6], [3.6, 1.6]]\n\
        [[obstacle]]\nkind = \"polygon\"\nvertices = [[3.0, 2.5], [3.3, 2.8], [3.6, 2.5], [3.3, 2.2]]\n\
        [[obstacle]]\nkind = \"cylinder\"\ncenter = [3.3, 3.4]\nradius = 0.3\n";
    let s = Scene::from_text(text, "guard.toml", "guard", std::path::Path::new("."), &[]).unwrap();
    let clearance = freshet::cpu::integrate::GUARD_CLEARANCE * 0.1;
    let check = |b: &mut dyn Backend| {
        let mut closest = f64::INFINITY;
        for t in [0.25, 0.5, 0.75, 1.0, 1.25, 1.5] {
            b.advance_to(t).unwrap();
            let snap = b.snapshot().unwrap();
            for p in &snap.pos {
                for o in &s.obstacles {
                    assert!(!o.contains(*p), "{} inside at {t} s: {p}", b.name());
                    closest = closest.min(o.outline_distance(*p));
                }
            }
        }
        assert!(closest > 0.99 * clearance, "{}: {closest}", b.name());
        closest
    };
    let cpu = check(&mut CpuBackend::new(&s).unwrap());
    eprintln!("cpu: closest {cpu:.5} m (clearance {clearance} m)");
    let Some(mut g) = gpu(&s) else { return };
    let gpu = check(&mut g);
    eprintln!("gpu: closest {gpu:.5} m");
}

/// The sort keeps falling water in the order it had, as the CPU's grid does, not in the order
/// its atomics ran in: sums over falling water (the statistics' energy and mass) are then the
/// same bits in every run. The water starts in id order and only falls, so its bin stays so.
#[test]
fn the_sort_keeps_falling_water_in_order() {
    let s = common::scene(
        "default.toml",
        &["water.0.drop_height=5.0", "time.fields=[]"],
    );
    let Some(mut g) = gpu(&s) else {
        return;
    };
    let first = g.stats().unwrap();
    g.advance_to(0.3).unwrap();
    let ids = g.falling_ids().unwrap();
    assert_eq!(
        ids.len() as u64,
        first.airborne,
        "all still falling at 0.3 s"
    );
    assert!(ids.len() > 1000, "{} falling", ids.len());
    let out_of_order = ids.windows(2).filter(|w| w[0] >= w[1]).count();
    assert_eq!(
        out_of_order, 0,
        "falling water out of id order after the sort"
    );
    let mut again = gpu(&s).unwrap();
    again.advance_to(0.3).unwrap();
    let (a, b) = (g.stats().unwrap(), again.stats().unwrap());
    assert_eq!(
        a.energy.to_bits(),
        b.energy.to_bits(),
        "energy {} vs {}",
        a.energy,
        b.energy
    );
}

/// Outflow regions and friction zones act alike on both backends, polygons that the shape
/// grid lists as holding whole cells (flagged, answered without the polygon test) and as
/// crossing them (the band edges' test) included: a sheet runs east through an L-shaped zone
/// into a C-shaped outflow.
#[test]
fn outflows_and_friction_zones_act_alike_on_both_backends() {
    let text = "[terrain]\nkind = \"flat\"\nsize = [12.0, 4.0]\ncell = 0.1\n\
        [particles]\nspacing = 0.1\n\
        [friction]\nmanning = 0.0\n\
        zone = [{ region = { polygon = [[3.0, 0.0], [6.0, 0.0], [6.0, 4.0], [5.0, 4.0], [5.0, 1.0], [3.0, 1.0]] }, manning = 0.03 }]\n\
        [time]\nend = 2.0\noutput_every = 0.5\n\
        [[water]]\nregion = { rect = [0.5, 0.3, 3.0, 3.7] }\ndepth = 0.1\nvelocity = [4.0, 0.0]\n\
        [[outflow]]\nregion = { polygon = [[8.0, 0.0], [12.0, 0.0], [12.0, 4.0], [8.0, 4.0], [8.0, 2.5], [10.0, 2.5], [10.0, 1.5], [8.0, 1.5]] }\n";
    let s = Scene::from_text(text, "sinks.toml", "sinks", std::path::Path::new("."), &[]).unwrap();
    let zone = &s.friction_zones[0].0;
    let run = |b: &mut dyn Backend| {
        // Mean eastward speed at 1 s of the water in the zone and of the water beside it.
        let mut vx = (0.0, 0.0);
        for t in [0.5, 1.0, 1.5, 2.0] {
            b.advance_to(t).unwrap();
            let snap = b.snapshot().unwrap();
            for p in &snap.pos {
                assert!(
                    !s.outflows[0].contains(*p),
                    "{}: live in the outflow at {t} s: {p}",
                    b.name()
                );
            }
            if t == 1.0 {
                let mean = |inside: bool| {
                    let v: Vec<f64> = (0..snap.pos.len())
                        .filter(|&k| zone.contains(snap.pos[k]) == inside)
                        .map(|k| snap.vel[k].x)
                        .collect();
                    v.iter().sum::<f64>() / v.len().max(1) as f64
                };
                vx = (mean(true), mean(false));
            }
        }
        let st = b.stats().unwrap();
        (st.volume_out, vx.0, vx.1, st.ledger_error)
    };
    let cpu = run(&mut CpuBackend::new(&s).unwrap());
    eprintln!(
        "cpu: out {:.4} m³, vx in zone {:.3}, beside {:.3} m/s",
        cpu.0, cpu.1, cpu.2
    );
    assert!(cpu.0 > 0.1 && cpu.3 <= 1e-6, "{cpu:?}");
    assert!(cpu.1 < cpu.2 - 0.1, "the zone slows the sheet: {cpu:?}");
    let Some(mut g) = gpu(&s) else { return };
    let gpu = run(&mut g);
    eprintln!(
        "gpu: out {:.4} m³, vx in zone {:.3}, beside {:.3} m/s",
        gpu.0, gpu.1, gpu.2
    );
    close("volume out", gpu.0, cpu.0, 0.05, 1e-3);
    close("vx in zone", gpu.1, cpu.1, 0.05, 0.02);
    close("vx beside", gpu.2, cpu.2, 0.05, 0.02);
}

/// Finer grid cells change which cells hold the particles and so the order of the sums, not
/// who neighbours whom. On Ritter's dam break the dry front's h is far above the bulk's, so by
/// 3 s the device picks more than two cells per search radius; one step from that state, held
/// at two and left free, gives the same neighbour counts and the same particles to f32
/// round-off. (A search that missed a cell of its disc would change the counts.)
#[test]
fn finer_cells_leave_every_neighbour_set_as_it_was() {
    let s = common::scene("ritter.toml", &[]);
    let Some(mut a) = gpu(&s) else {
        return;
    };
    a.advance_to(3.0).unwrap();
    assert!(a.grid_reach() > 2, "reach {} at 3 s", a.grid_reach());
    let state = a.save_state().unwrap();
    let step = |max_reach: Option<i32>| {
        let mut b = gpu(&s).unwrap();
        b.load_state(&state).unwrap();
        if let Some(r) = max_reach {
            b.set_max_reach(r);
        }
        assert!(!b.advance(10.0, 1).unwrap());
        (b.grid_reach(), b.stats().unwrap(), b.snapshot().unwrap())
    };
    let (fine_reach, fine, fs) = step(None);
    let (coarse_reach, coarse, cs) = step(Some(2));
    assert!(
        fine_reach > 2 && coarse_reach == 2,
        "{fine_reach} {coarse_reach}"
    );
    assert_eq!(fine.neighbours_min, coarse.neighbours_min);
    assert_eq!(fine.neighbours_max, coarse.neighbours_max);
    assert_eq!(fine.neighbours_mean, coarse.neighbours_mean);
    let by_id = |s: &freshet::backend::Snapshot| {
        let mut k: Vec<usize> = (0..s.id.len()).collect();
        k.sort_by_key(|&i| s.id[i]);
        k
    };
    let (fk, ck) = (by_id(&fs), by_id(&cs));
    let mut differ = 0;
    for (&i, &j) in fk.iter().zip(&ck) {
        assert_eq!(fs.id[i], cs.id[j]);
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-3);
        assert!(
            (fs.pos[i] - cs.pos[j]).length() < 1e-5
                && rel(fs.rho[i], cs.rho[j]) < 1e-4
                && rel(fs.h[i], cs.h[j]) < 1e-4,
            "particle {}: {:?} ρ {} h {} against {:?} ρ {} h {}",
            fs.id[i],
            fs.pos[i],
            fs.rho[i],
            fs.h[i],
            cs.pos[j],
            cs.rho[j],
            cs.h[j]
        );
        differ += usize::from(fs.rho[i] != cs.rho[j]);
    }
    eprintln!(
        "reach {fine_reach} against 2: {differ} of {} densities differ in round-off",
        fk.len()
    );
}
