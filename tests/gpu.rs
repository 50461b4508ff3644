//! The GPU backend against the CPU reference (issue 3): every WGSL module validates without an
//! adapter (naga); under CI an adapter exists (lavapipe) and these tests fail rather than skip
//! without one; from the same initial state the two backends agree on the shipped scenes.

mod common;
use freshet::backend::{Backend, FrameStats};
use freshet::cpu::CpuBackend;
use freshet::gpu::{GpuBackend, GpuContext};
use freshet::scene::Scene;

#[test]
fn every_shader_validates_without_an_adapter() {
    for (name, src) in freshet::gpu::shader_sources() {
        let module = naga::front::wgsl::parse_str(&src)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {e:?}"));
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

/// Runs the CPU backend `steps` steps, the GPU backend to the same time, and compares.
struct Parity {
    depth_l1: f64,
    cpu: FrameStats,
    gpu: FrameStats,
}

fn parity(file: &str, sets: &[&str], steps: u64) -> Option<Parity> {
    let s = common::scene(file, sets);
    let mut g = gpu(&s)?;
    let mut c = CpuBackend::new(&s);
    c.advance(s.spec.time.end, steps).unwrap();
    g.advance_to(c.time()).unwrap();
    let grid = s.field_grid;
    let p = Parity {
        depth_l1: rel_l1(&g.depth_field(&grid), &c.depth_field(&grid)),
        cpu: c.stats(),
        gpu: g.stats(),
    };
    eprintln!(
        "{file}: t = {:.4} s, cpu {} steps, gpu {} steps, depth rel L1 {:.3e}\n  cpu {:?}\n  gpu {:?}",
        c.time(),
        c.steps(),
        g.steps(),
        p.depth_l1,
        p.cpu,
        p.gpu
    );
    Some(p)
}

#[test]
fn ritter_parity() {
    let Some(p) = parity("ritter.toml", &[], 200) else {
        return;
    };
    assert!(p.depth_l1 <= 1e-3, "{}", p.depth_l1);
    assert_eq!(p.gpu.active, p.cpu.active);
}

#[test]
#[ignore]
fn debug_steps() {
    let s = common::scene("ritter.toml", &[]);
    let Some(mut g) = gpu(&s) else { return };
    let mut c = CpuBackend::new(&s);
    for k in 0..40 {
        c.advance(s.spec.time.end, 1).unwrap();
        g.advance_to(c.time()).unwrap();
        let grid = s.field_grid;
        let l1 = rel_l1(&g.depth_field(&grid), &c.depth_field(&grid));
        let (cs, gs) = (c.stats(), g.stats());
        eprintln!("{k}: t {:.5} cpu dt {:.5e} gpu dt {:.5e} steps {} L1 {:.3e} maxv {:.5} {:.5} spread {:.6} {:.6}", c.time(), cs.dt, gs.dt, g.steps(), l1, cs.max_speed, gs.max_speed, cs.density_spread, gs.density_spread);
    }
}

#[test]
#[ignore]
fn debug_worst() {
    let s = common::scene("ritter.toml", &[]);
    let Some(mut g) = gpu(&s) else { return };
    let mut c = CpuBackend::new(&s);
    c.advance(s.spec.time.end, 36).unwrap();
    g.advance_to(c.time()).unwrap();
    let (a, b) = (c.snapshot(), g.snapshot());
    let mut w: Vec<(f64, usize)> = (0..a.id.len()).map(|i| ((a.vel[i] - b.vel[i]).length(), i)).collect();
    w.sort_by(|x, y| y.0.total_cmp(&x.0));
    for &(d, i) in w.iter().take(12) {
        eprintln!("id {} dv {:.4} cpu pos {:?} vel {:?} rho {:.4} h {:.5} | gpu pos {:?} vel {:?} rho {:.4} h {:.5}", a.id[i], d, a.pos[i], a.vel[i], a.rho[i], a.h[i], b.pos[i], b.vel[i], b.rho[i], b.h[i]);
    }
}
