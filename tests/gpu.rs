//! The wgpu side: every WGSL module validates without an adapter (naga), an adapter exists under
//! CI (lavapipe), and the density pass agrees with the CPU backend's.

mod common;
use freshet::backend::Backend;
use freshet::cpu::{density, Boundary, CpuBackend};
use freshet::gpu::context::GpuContext;
use freshet::gpu::density::{DensityInput, DensityParams, DensityPass};

#[test]
fn every_shader_validates_without_an_adapter() {
    for (name, src) in freshet::gpu::SHADERS {
        let module = naga::front::wgsl::parse_str(src)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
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

/// ρ and h from the GPU density pass and from the CPU twin, for the real particles of `file`
/// after `t` seconds. Returns the largest relative differences.
fn parity(ctx: &GpuContext, file: &str, sets: &[&str], t: f64) -> (f64, f64, usize) {
    let s = common::scene(file, sets);
    let mut b = CpuBackend::new(&s);
    b.advance_to(t).unwrap();
    let prm = *b.params();
    let sheet = b.sheet();
    let (h, rho) = b.h_rho();
    let (origin, cell, nx, ny, start, items) = sheet.grid.raw();
    let n = sheet.n_real;
    let empty = Boundary {
        pos: vec![],
        volume: vec![],
        grid: None,
    };
    let input = DensityInput {
        params: DensityParams {
            n: n as u32,
            nx: nx as u32,
            ny: ny as u32,
            smoothing: prm.smoothing,
            origin: [origin.x as f32, origin.y as f32],
            cell: cell as f32,
            kappa: prm.kappa,
            h_min: prm.h_min,
            h_max: prm.h_max,
            tol: prm.newton_tol,
            iters: prm.newton_iters,
        },
        pos: sheet.pos.iter().map(|p| [p.x as f32, p.y as f32]).collect(),
        mass: sheet.mass.iter().map(|&m| m as f32).collect(),
        cell_start: start.to_vec(),
        cell_items: items.to_vec(),
        h_prev: (0..n).map(|k| h[sheet.src[k] as usize] as f32).collect(),
    };
    let (rho_gpu, h_gpu) = DensityPass::new(ctx)
        .unwrap()
        .run_once(ctx, &input)
        .unwrap();
    let (mut drho, mut dh) = (0.0f64, 0.0f64);
    for k in 0..n {
        let i = sheet.src[k] as usize;
        let q = density::Query {
            pos: sheet.pos[k],
            mass: sheet.mass[k],
            h_prev: h[i],
            rho_prev: rho[i],
            h_cap: cell,
        };
        let cpu = density::density(&q, &prm, sheet, &empty);
        drho = drho.max((rho_gpu[k] as f64 - cpu.rho).abs() / cpu.rho);
        dh = dh.max((h_gpu[k] as f64 - cpu.h).abs() / cpu.h);
    }
    (drho, dh, n)
}

#[test]
fn density_pass_matches_the_cpu_backend() {
    let Some(ctx) = context() else { return };
    for (file, sets, t) in [
        ("ritter.toml", vec!["particles.spacing=0.02"], 2.0),
        ("thacker_radial.toml", vec![], 0.5),
        (
            "thacker_radial.toml",
            vec!["model.smoothing=\"fixed\""],
            0.5,
        ),
        ("default.toml", vec!["model.restraint.enabled=false"], 3.0),
    ] {
        let (drho, dh, n) = parity(&ctx, file, &sets, t);
        eprintln!(
            "{file} {sets:?}: {n} particles, max relative |Δρ| = {drho:.2e}, |Δh| = {dh:.2e}"
        );
        // f32 on the GPU against f64 on the CPU.
        assert!(drho < 1e-4 && dh < 1e-4, "{file}: Δρ {drho}, Δh {dh}");
    }
}
