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

/// The density pass's input for the CPU backend's current sheet, over the given grid.
fn density_input(b: &CpuBackend, cell_start: &[u32], cell_items: &[u32]) -> DensityInput {
    let prm = b.params();
    let sheet = b.sheet();
    let (h, _) = b.h_rho();
    let (origin, cell, nx, ny, _, _) = sheet.grid.raw();
    let n = sheet.n_real;
    DensityInput {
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
        cell_start: cell_start.to_vec(),
        cell_items: cell_items.to_vec(),
        h_prev: (0..n).map(|k| h[sheet.src[k] as usize] as f32).collect(),
    }
}

/// The CPU twin's density pass over the same sheet, without boundary particles.
fn cpu_density(b: &CpuBackend) -> Vec<density::DensityOut> {
    let prm = b.params();
    let sheet = b.sheet();
    let (h, rho) = b.h_rho();
    let empty = Boundary {
        pos: vec![],
        volume: vec![],
        grid: None,
    };
    (0..sheet.n_real)
        .map(|k| {
            let i = sheet.src[k] as usize;
            let q = density::Query {
                pos: sheet.pos[k],
                mass: sheet.mass[k],
                h_prev: h[i],
                rho_prev: rho[i],
                h_cap: sheet.grid.cell_size(),
            };
            density::density(&q, prm, sheet, &empty)
        })
        .collect()
}

/// ρ and h from the GPU density pass and from the CPU twin, for the real particles of `file`
/// after `t` seconds. Returns the largest relative differences.
fn parity(ctx: &GpuContext, file: &str, sets: &[&str], t: f64) -> (f64, f64, usize) {
    let s = common::scene(file, sets);
    let mut b = CpuBackend::new(&s);
    b.advance_to(t).unwrap();
    let (_, _, _, _, start, items) = b.sheet().grid.raw();
    let (rho_gpu, h_gpu) = DensityPass::new(ctx)
        .unwrap()
        .run_once(ctx, &density_input(&b, start, items))
        .unwrap();
    let (mut drho, mut dh) = (0.0f64, 0.0f64);
    for (k, cpu) in cpu_density(&b).iter().enumerate() {
        drho = drho.max((rho_gpu[k] as f64 - cpu.rho).abs() / cpu.rho);
        dh = dh.max((h_gpu[k] as f64 - cpu.h).abs() / cpu.h);
    }
    (drho, dh, b.sheet().n_real)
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

/// The GPU counting sort: every particle exactly once, in the cell of its position, starts
/// ascending to n; and the density pass over the GPU's own grid still matches the CPU.
#[test]
fn sort_pass_builds_a_valid_grid_that_density_agrees_with() {
    let Some(ctx) = context() else { return };
    use freshet::gpu::sort::SortPass;
    let sort = SortPass::new(&ctx).unwrap();
    for (file, sets, t) in [
        ("thacker_radial.toml", vec![], 0.5),
        ("default.toml", vec!["model.restraint.enabled=false"], 3.0),
        ("ritter.toml", vec!["particles.spacing=0.02"], 1.0),
    ] {
        let s = common::scene(file, &sets);
        let mut b = CpuBackend::new(&s);
        b.advance_to(t).unwrap();
        let sheet = b.sheet();
        let (origin, cell, nx, ny, _, _) = sheet.grid.raw();
        let pos: Vec<[f32; 2]> = sheet.pos.iter().map(|p| [p.x as f32, p.y as f32]).collect();
        let g = sort
            .run_once(
                &ctx,
                &pos,
                [origin.x as f32, origin.y as f32],
                cell as f32,
                nx as u32,
                ny as u32,
            )
            .unwrap();
        let n = pos.len();
        assert_eq!(g.cell_start.len(), nx * ny + 1);
        assert_eq!(g.cell_start[0], 0);
        assert_eq!(
            *g.cell_start.last().unwrap() as usize,
            n,
            "{file}: every particle is in a cell"
        );
        assert!(g.cell_start.windows(2).all(|w| w[0] <= w[1]));
        let mut seen = vec![false; n];
        for c in 0..nx * ny {
            let (ci, cj) = ((c % nx) as f64, (c / nx) as f64);
            for &k in &g.cell_items[g.cell_start[c] as usize..g.cell_start[c + 1] as usize] {
                assert!(!seen[k as usize], "{file}: particle {k} twice");
                seen[k as usize] = true;
                let p = sheet.pos[k as usize] - origin;
                let tol = 1e-5 * cell;
                let inside = |v: f64, i: f64, last: bool| {
                    (i == 0.0 || v >= i * cell - tol) && (last || v <= (i + 1.0) * cell + tol)
                };
                assert!(
                    inside(p.x, ci, ci as usize == nx - 1)
                        && inside(p.y, cj, cj as usize == ny - 1),
                    "{file}: particle {k} at {p:?} filed in cell ({ci}, {cj})"
                );
            }
        }
        assert!(seen.iter().all(|&s| s));
        // Density over the GPU's grid.
        let input = density_input(&b, &g.cell_start, &g.cell_items);
        let (rho_gpu, _) = DensityPass::new(&ctx)
            .unwrap()
            .run_once(&ctx, &input)
            .unwrap();
        let worst = cpu_density(&b)
            .iter()
            .enumerate()
            .map(|(k, cpu)| (rho_gpu[k] as f64 - cpu.rho).abs() / cpu.rho)
            .fold(0.0, f64::max);
        eprintln!("{file}: GPU sort of {n} particles into {} cells; density over it: max relative |Δρ| = {worst:.2e}", nx * ny);
        assert!(worst < 1e-4, "{file}: {worst}");
    }
}

/// A grid of 160 000 cells (626 scan blocks, so the block totals need several chunks): the GPU's
/// cell starts equal the CPU grid's exactly. Points sit away from cell edges, where f32 and f64
/// could file them differently.
#[test]
fn sort_pass_scans_large_grids_exactly() {
    let Some(ctx) = context() else { return };
    use freshet::cpu::grid::NeighbourGrid;
    use glam::DVec2;
    let (nx, ny, cell) = (400usize, 400usize, 0.5f64);
    let mut state = 11u64;
    let pts: Vec<DVec2> = (0..50_000)
        .map(|_| {
            let i = (freshet::model::rng::uniform(&mut state) * nx as f64).floor();
            let j = (freshet::model::rng::uniform(&mut state) * ny as f64).floor();
            let (u, v) = (
                0.1 + 0.8 * freshet::model::rng::uniform(&mut state),
                0.1 + 0.8 * freshet::model::rng::uniform(&mut state),
            );
            DVec2::new((i + u) * cell, (j + v) * cell)
        })
        .collect();
    let cpu = NeighbourGrid::build(
        &pts,
        cell,
        DVec2::ZERO,
        DVec2::new(nx as f64 * cell, ny as f64 * cell),
    );
    let (_, _, cnx, cny, start, _) = cpu.raw();
    assert_eq!((cnx, cny), (nx, ny));
    let pos: Vec<[f32; 2]> = pts.iter().map(|p| [p.x as f32, p.y as f32]).collect();
    let g = freshet::gpu::sort::SortPass::new(&ctx)
        .unwrap()
        .run_once(&ctx, &pos, [0.0, 0.0], cell as f32, nx as u32, ny as u32)
        .unwrap();
    assert_eq!(g.cell_start, start, "cell starts differ from the CPU's");
    let mut items = g.cell_items.clone();
    items.sort();
    assert!(items.iter().enumerate().all(|(k, &v)| v as usize == k));
}

/// The forces pass against `cpu::forces::acceleration`, for every pressure, bed and viscosity
/// option, on flat, bowl, ridge and noisy terrain. The error is measured against the largest
/// acceleration of the scene (interior particles sum near-cancelling terms, so a per-particle
/// relative error is meaningless there).
#[test]
fn forces_pass_matches_the_cpu_backend() {
    let Some(ctx) = context() else { return };
    use freshet::cpu::forces;
    use freshet::gpu::forces::{ForcesInput, ForcesParams, ForcesPass};
    let pass = ForcesPass::new(&ctx).unwrap();
    let cases: Vec<(&str, Vec<&str>, f64)> = vec![
        ("ritter.toml", vec!["particles.spacing=0.02"], 2.0),
        ("thacker_radial.toml", vec![], 0.5),
        ("lake_emerged.toml", vec![], 1.0),
        ("lake_immersed.toml", vec!["model.bed=\"analytic\""], 1.0),
        ("default.toml", vec!["model.restraint.enabled=false"], 3.0),
        (
            "noisy_restraint.toml",
            vec!["model.restraint.enabled=false"],
            3.0,
        ),
        (
            "default.toml",
            vec![
                "model.restraint.enabled=false",
                "model.viscosity=\"lax_friedrichs\"",
            ],
            3.0,
        ),
        (
            "default.toml",
            vec![
                "model.restraint.enabled=false",
                "model.viscosity=\"paper\"",
                "model.pressure=\"gas\"",
                "model.kernel=\"paper\"",
                "model.smoothing=\"paper\"",
            ],
            3.0,
        ),
    ];
    for (file, sets, t) in cases {
        let s = common::scene(file, &sets);
        let mut b = CpuBackend::new(&s);
        b.advance_to(t).unwrap();
        let prm = *b.params();
        let sheet = b.sheet();
        let (origin, cell, nx, ny, start, items) = sheet.grid.raw();
        let hf = &s.terrain;
        let input = ForcesInput {
            params: ForcesParams {
                n: sheet.n_real as u32,
                nx: nx as u32,
                ny: ny as u32,
                kernel: prm.kernel,
                origin: [origin.x as f32, origin.y as f32],
                cell: cell as f32,
                gravity: prm.gravity,
                water_density: prm.water_density,
                alpha: prm.alpha_visc,
                mu: prm.mu,
                gas_k: prm.gas_k,
                gas_rho0: prm.gas_rho0,
                pressure: prm.pressure,
                bed: prm.bed,
                viscosity: prm.viscosity,
                tnx: hf.nx as u32,
                tny: hf.ny as u32,
                tdx: hf.dx as f32,
                tdy: hf.dy as f32,
            },
            pv: (0..sheet.pos.len())
                .map(|k| {
                    [
                        sheet.pos[k].x as f32,
                        sheet.pos[k].y as f32,
                        sheet.vel[k].x as f32,
                        sheet.vel[k].y as f32,
                    ]
                })
                .collect(),
            mrho: (0..sheet.pos.len())
                .map(|k| {
                    [
                        sheet.mass[k] as f32,
                        sheet.rho[k] as f32,
                        sheet.h[k] as f32,
                        sheet.omega[k] as f32,
                    ]
                })
                .collect(),
            cell_start: start.to_vec(),
            cell_items: items.to_vec(),
            terrain: hf.z.iter().map(|&z| z as f32).collect(),
        };
        let gpu = pass.run_once(&ctx, &input).unwrap();
        let sheet = b.sheet();
        let empty = Boundary {
            pos: vec![],
            volume: vec![],
            grid: None,
        };
        let (mut worst, mut scale) = (0.0f64, 0.0f64);
        for (k, g) in gpu.iter().enumerate().take(sheet.n_real) {
            let me = forces::Me {
                sheet_index: k,
                pos: sheet.pos[k],
                vel: sheet.vel[k],
                rho: sheet.rho[k],
                h: sheet.h[k],
                omega: sheet.omega[k],
            };
            let a = forces::acceleration(&me, &prm, sheet, &empty, hf);
            let d = glam::DVec2::new(g[0] as f64, g[1] as f64) - a;
            worst = worst.max(d.length());
            scale = scale.max(a.length());
        }
        eprintln!("{file} {sets:?}: {} particles, max |Δa| = {worst:.3e} m/s² of max |a| = {scale:.3e} ({:.1e})", sheet.n_real, worst / scale);
        // In still, deep water the net acceleration is a near-cancelling sum of neighbour terms of
        // size g·d/h each, and f32 positions (≈ 1.5e-6 m resolution on a 25 m domain) leave an
        // error relative to that term size, not to the net result. So the bound is 0.1 % of the
        // larger of the two scales.
        let dmax = sheet.rho.iter().fold(0.0f64, |a, &r| a.max(r)) / prm.water_density as f64;
        let term = prm.gravity as f64 * dmax / prm.h0 as f64;
        eprintln!(
            "   pressure-term scale g·d/h0 = {term:.3e} m/s²: |Δa| is {:.1e} of it",
            worst / term
        );
        assert!(
            worst <= 1e-3 * scale.max(term),
            "{file} {sets:?}: {worst} vs {scale}, term {term}"
        );
    }
}
