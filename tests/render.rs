//! `freshet render` (issue 10): the render passes' exact properties on the adapter CI uses
//! (lavapipe), and golden images compared with a perceptual metric (DSSIM, the structural
//! similarity from the dssim-core crate).

mod common;
use freshet::gpu::GpuContext;
use freshet::render::camera::Camera;
use freshet::render::{FilterKind, Instance, RenderSettings, Renderer};
use freshet::scene::Scene;
use glam::{DVec3, Vec4Swizzles};
use std::path::{Path, PathBuf};

/// A render device, or None outside CI when there is no adapter (under CI: a failure).
fn context() -> Option<GpuContext> {
    match GpuContext::for_rendering().expect("render device") {
        Some(c) => Some(c),
        None => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI is set but no GPU adapter was found (install mesa-vulkan-drivers)"
            );
            eprintln!("skipping: no GPU adapter");
            None
        }
    }
}

/// The scene's terrain and obstacles (a scene needs some water to be valid; the tests draw
/// particles of their own, or none).
fn scene(text: &str) -> Scene {
    let text =
        format!("{text}\n[[water]]\nregion = {{ rect = [0.0, 0.0, 1.0, 1.0] }}\ndepth = 0.1\n");
    Scene::from_text(&text, "test.toml", "test", Path::new("."), &[]).expect("scene")
}

/// Rolling noisy ground with a box and a cylinder on it, and no water.
const DRY: &str = r#"
[terrain]
kind = "noise"
size = [40.0, 30.0]
cell = 0.5
amplitude = 3.0
feature = 12.0
octaves = 3
seed = 7
[particles]
spacing = 0.5
[[obstacle]]
kind = "box"
rect = [10.0, 10.0, 14.0, 13.0]
[[obstacle]]
kind = "cylinder"
center = [25.0, 18.0]
radius = 2.0
"#;

fn renderer(ctx: GpuContext, s: &Scene, w: u32, h: u32, filter: u32) -> Renderer {
    let mut settings = RenderSettings::for_scene(s, w, h);
    settings.filter_iterations = filter;
    Renderer::new(ctx, s, settings).expect("renderer")
}

#[test]
fn every_render_shader_validates_without_an_adapter() {
    for (name, src) in freshet::render::shader_sources() {
        common::validate_wgsl(&name, &src);
    }
}

#[test]
fn a_scene_without_water_renders_terrain_and_sky_bit_identically_twice() {
    let Some(ctx) = context() else { return };
    let s = scene(DRY);
    let mut r = renderer(ctx, &s, 320, 180, 3);
    let a = r.render(&[], 0.0).unwrap();
    let b = r.render(&[], 0.0).unwrap();
    assert_eq!(a.rgba, b.rgba, "two renders of the same state differ");
    assert!(!a.water());
    // Not a blank image: the sky at the top corner, the terrain in the middle, and they differ.
    let px = |x: u32, y: u32| &a.rgba[4 * (y * 320 + x) as usize..][..4];
    assert_ne!(
        px(2, 2),
        px(160, 90),
        "no terrain drawn in the middle of the frame"
    );
    let sky = px(2, 2).to_vec();
    let drawn = a.rgba.chunks(4).filter(|p| *p != sky.as_slice()).count();
    assert!(drawn > 320 * 180 / 5, "only {drawn} pixels are not sky");
}

/// Linear view depth of the first hit of pixel (x, y)'s ray on a sphere, in f64.
fn analytic_depth(cam: &Camera, w: u32, h: u32, x: u32, y: u32, c: DVec3, r: f64) -> Option<f64> {
    let view = cam.view().as_dmat4();
    let proj = cam.proj(w as f64 / h as f64).as_dmat4();
    let ndc = (
        (x as f64 + 0.5) / w as f64 * 2.0 - 1.0,
        1.0 - (y as f64 + 0.5) / h as f64 * 2.0,
    );
    let dir = DVec3::new(ndc.0 / proj.x_axis.x, ndc.1 / proj.y_axis.y, -1.0).normalize();
    let cv = (view * c.extend(1.0)).xyz();
    let along = dir.dot(cv);
    let e = cv - dir * along;
    let disc = r * r - e.length_squared();
    (disc >= 0.0).then(|| -(dir * (along - disc.sqrt())).z)
}

#[test]
fn one_particle_has_the_analytic_sphere_depth() {
    let Some(ctx) = context() else { return };
    let s = scene(
        "[terrain]\nkind = \"flat\"\nsize = [20.0, 20.0]\ncell = 1.0\n[particles]\nspacing = 1.0\n",
    );
    let (w, h) = (160, 90);
    let mut r = renderer(ctx, &s, w, h, 0);
    let cam = Camera {
        eye: DVec3::new(8.0, -4.0, 9.0),
        target: DVec3::new(10.0, 10.0, 5.0),
        fov_y: 30f64.to_radians(),
        near: 0.5,
        far: 60.0,
    };
    r.set_camera(cam);
    // Deep water: drawn as a full sphere (half-height over radius 1) of radius 1.2 m.
    let (c, radius) = (DVec3::new(10.0, 10.0, 5.0), 1.2);
    let one = Instance {
        centre: [c.x as f32, c.y as f32, c.z as f32, 10.0],
        extra: [0.0, 1.0, radius as f32, 0.0],
    };
    let frame = r.render(&[one], 0.0).unwrap();
    assert!(frame.water());
    let depth = r.depth_image(false).unwrap();
    let (mut hits, mut worst) = (0, 0.0f64);
    for y in 0..h {
        for x in 0..w {
            let got = depth[(y * w + x) as usize] as f64;
            let want = analytic_depth(&cam, w, h, x, y, c, radius);
            // Pixels whose ray grazes the silhouette may go either way in f32.
            let inner = analytic_depth(&cam, w, h, x, y, c, radius * 0.98).is_some();
            let outer = analytic_depth(&cam, w, h, x, y, c, radius * 1.02).is_some();
            match want {
                Some(d) if inner => {
                    assert!(got > 0.0, "pixel ({x}, {y}) should see the sphere at {d}");
                    worst = worst.max((got - d).abs());
                    hits += 1;
                }
                _ if !outer => assert_eq!(got, 0.0, "pixel ({x}, {y}) is off the sphere"),
                _ => {}
            }
        }
    }
    assert!(hits > 100, "only {hits} pixels on the sphere");
    assert!(
        worst < 2e-4,
        "worst depth error {worst} m over {hits} pixels"
    );
    eprintln!("sphere: {hits} pixels, worst linear-depth error {worst:.2e} m");
}

#[test]
fn the_filters_keep_planes_never_fill_empty_pixels_and_zero_iterations_is_the_identity() {
    for kind in [FilterKind::Bilateral, FilterKind::NarrowRange] {
        let Some(ctx) = context() else { return };
        let s = scene(DRY);
        let mut settings = RenderSettings::for_scene(&s, 96, 64);
        settings.filter = kind;
        filter_invariants(Renderer::new(ctx, &s, settings).unwrap());
    }
}

fn filter_invariants(mut r: Renderer) {
    let (w, h) = (96u32, 64u32);
    let idx = |x: u32, y: u32| (y * w + x) as usize;
    // A plane facing the camera, inside a disc, empty outside it.
    let mut flat = vec![0.0f32; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f32 - 48.0, y as f32 - 32.0);
            if dx * dx + dy * dy < 25.0 * 25.0 {
                flat[idx(x, y)] = 7.25;
            }
        }
    }
    let out = r.filter_only(&flat, 3).unwrap();
    for k in 0..flat.len() {
        if flat[k] == 0.0 {
            assert_eq!(out[k], 0.0, "the filter wrote empty pixel {k}");
        } else {
            assert_eq!(out[k], 7.25, "pixel {k} of a plane facing the camera moved");
        }
    }
    // A tilted plane over the whole frame: unchanged away from the edges, where the kernel
    // (at most 12 pixels wide a side) is whole and symmetric in both iterations.
    let tilted: Vec<f32> = (0..w * h)
        .map(|k| 20.0 + 0.01 * (k % w) as f32 + 0.02 * (k / w) as f32)
        .collect();
    let out = r.filter_only(&tilted, 2).unwrap();
    for y in 25..h - 25 {
        for x in 25..w - 25 {
            let (a, b) = (tilted[idx(x, y)], out[idx(x, y)]);
            assert!((a - b).abs() < 2e-4, "({x}, {y}): {b} from {a}");
        }
    }
    // Holes anywhere stay holes, water stays water.
    let holes: Vec<f32> = (0..w * h)
        .map(|k| {
            if (k * 7919) % 5 == 0 {
                0.0
            } else {
                10.0 + (k % 13) as f32 * 0.1
            }
        })
        .collect();
    let out = r.filter_only(&holes, 4).unwrap();
    for k in 0..holes.len() {
        assert_eq!(
            holes[k] == 0.0,
            out[k] == 0.0,
            "pixel {k}: {} → {}",
            holes[k],
            out[k]
        );
    }
    // Zero iterations: the raw depth, bit for bit.
    let out = r.filter_only(&holes, 0).unwrap();
    assert_eq!(
        out.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        holes.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
}

/// A pool of particles over the dry scene's ground (a lattice, no solver needed).
fn pool(s: &Scene) -> Vec<Instance> {
    let mut v = Vec::new();
    for j in 0..30 {
        for i in 0..40 {
            let (x, y) = (14.0 + 0.5 * i as f64, 4.0 + 0.5 * j as f64);
            let bed = s.terrain.height_at(glam::DVec2::new(x, y));
            let depth = 0.6 + 0.3 * ((i as f64) * 0.3).sin();
            v.push(Instance {
                centre: [x as f32, y as f32, (bed + depth - 0.2) as f32, depth as f32],
                extra: [(i % 7) as f32 * 0.2, 0.4, 0.5, 0.0],
            });
        }
    }
    v
}

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// DSSIM of two RGBA images (0: identical).
fn dssim(w: u32, h: u32, a: &[u8], b: &[u8]) -> f64 {
    let d = dssim_core::Dssim::new();
    let img = |p: &[u8]| {
        let px: Vec<rgb::RGBA<u8>> = p
            .chunks(4)
            .map(|c| rgb::RGBA::new(c[0], c[1], c[2], c[3]))
            .collect();
        d.create_image_rgba(&px, w as usize, h as usize)
            .expect("image")
    };
    let (v, _) = d.compare(&img(a), img(b));
    f64::from(v)
}

/// Largest DSSIM a golden image may differ by: adapters differ in rasterisation rules and
/// float rounding at the last bit, which moves single pixels along edges, never the picture.
const GOLDEN_DSSIM: f64 = 0.01;

/// Compares with `tests/golden/NAME.png` (written when FRESHET_BLESS is set); on failure the
/// actual image and an amplified difference are written beside the test's target directory.
fn check_golden(name: &str, w: u32, h: u32, rgba: &[u8]) {
    let path = golden_dir().join(format!("{name}.png"));
    if std::env::var_os("FRESHET_BLESS").is_some() {
        let png = freshet::render::frames::encode_png(w, h, rgba).unwrap();
        std::fs::write(&path, png).unwrap();
        return;
    }
    let (gw, gh, golden) = freshet::render::frames::decode_png(&path)
        .unwrap_or_else(|e| panic!("{e} (run with FRESHET_BLESS=1 to write it)"));
    assert_eq!((gw, gh), (w, h), "{name}: golden size");
    let score = dssim(w, h, &golden, rgba);
    eprintln!("{name}: DSSIM {score:.2e} against the golden image (tolerance {GOLDEN_DSSIM})");
    if score > GOLDEN_DSSIM {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR"));
        let diff: Vec<u8> = golden
            .chunks(4)
            .zip(rgba.chunks(4))
            .flat_map(|(g, a)| {
                let d = |k: usize| {
                    (g[k] as i32 - a[k] as i32)
                        .unsigned_abs()
                        .saturating_mul(8)
                        .min(255) as u8
                };
                [d(0), d(1), d(2), 255]
            })
            .collect();
        let save = |suffix: &str, px: &[u8]| {
            let p = out.join(format!("{name}.{suffix}.png"));
            std::fs::write(&p, freshet::render::frames::encode_png(w, h, px).unwrap()).unwrap();
            p
        };
        let (a, d) = (save("actual", rgba), save("diff", &diff));
        panic!(
            "{name}: DSSIM {score} > {GOLDEN_DSSIM}; actual {} and difference {}",
            a.display(),
            d.display()
        );
    }
}

#[test]
fn golden_images_of_dry_terrain_and_of_a_pool_match() {
    let Some(ctx) = context() else { return };
    let s = scene(DRY);
    let mut r = renderer(ctx, &s, 320, 180, 3);
    let dry = r.render(&[], 0.0).unwrap();
    check_golden("dry_terrain", 320, 180, &dry.rgba);
    let wet = r.render(&pool(&s), 0.0).unwrap();
    assert!(wet.water());
    check_golden("pool", 320, 180, &wet.rgba);
    // The water changed the picture where the pool is, not elsewhere.
    assert!(dssim(320, 180, &dry.rgba, &wet.rgba) > GOLDEN_DSSIM);
}

#[test]
fn the_mesh_mode_draws_the_wet_part_of_a_depth_field_and_nothing_for_a_dry_one() {
    use freshet::render::{Water, WaterMesh};
    let Some(ctx) = context() else { return };
    let s = scene(DRY);
    let mut r = renderer(ctx, &s, 160, 90, 0);
    let grid = WaterMesh::grid(&s);
    let n = grid.nx * grid.ny;
    let speed = vec![0.5; n];
    // Dry everywhere: no water pass, no water pixel.
    let dry = WaterMesh::new(&s, &grid, &vec![0.0; n], &speed);
    assert!(dry.indices.is_empty());
    r.submit(0, Water::Mesh(&dry), 0.0).unwrap();
    let f = r.poll(true).unwrap().pop().unwrap();
    assert!(!f.water());
    assert!(r.depth_image(false).unwrap().iter().all(|&d| d == 0.0));
    // A lake 3 m above the ground on the west half: water pixels, at view depths inside the
    // camera's range.
    let depth: Vec<f64> = (0..n)
        .map(|k| {
            if (k % grid.nx) < grid.nx / 2 {
                3.0
            } else {
                0.0
            }
        })
        .collect();
    let lake = WaterMesh::new(&s, &grid, &depth, &speed);
    r.submit(1, Water::Mesh(&lake), 0.0).unwrap();
    let f = r.poll(true).unwrap().pop().unwrap();
    assert!(f.water());
    let d = r.depth_image(false).unwrap();
    let wet = d.iter().filter(|&&v| v > 0.0).count();
    assert!(wet > 160 * 90 / 10, "only {wet} water pixels");
    assert!(d.iter().all(|&v| v == 0.0 || (v > 1.0 && v < 500.0)));
}

#[test]
fn sprites_built_on_the_solver_device_match_their_host_twin() {
    use freshet::backend::Backend;
    use freshet::render::{instances, Water};
    if context().is_none() {
        return;
    }
    let s = scene(
        "[terrain]\nkind = \"noise\"\nsize = [12.0, 8.0]\ncell = 0.25\namplitude = 1.0\nfeature = 4.0\nseed = 2\n[particles]\nspacing = 0.25\n[time]\nend = 1.0\noutput_every = 0.5",
    );
    let mut gpu = freshet::gpu::GpuBackend::new(&s).expect("GPU backend");
    gpu.advance_to(0.5).unwrap();
    let dp = gpu.device_particles().expect("device particles");
    let mut r = renderer(dp.ctx.clone(), &s, 160, 90, 1);
    r.draw_device_particles(&s).unwrap();
    r.submit(0, Water::Device(&dp), 0.0).unwrap();
    let frame = r.poll(true).unwrap().pop().unwrap();
    assert_eq!(dp.ctx.take_fault(), None);
    assert!(frame.water());
    let key = |i: &Instance| (i.centre[0].to_bits(), i.centre[1].to_bits());
    let mut device = r.sprites().unwrap();
    let mut host = instances(&s, &gpu.snapshot().unwrap());
    assert_eq!(device.len(), host.len());
    device.sort_by_key(key);
    host.sort_by_key(key);
    let mut worst = 0.0f32;
    for (d, h) in device.iter().zip(&host) {
        for k in 0..4 {
            worst = worst.max((d.centre[k] - h.centre[k]).abs());
            worst = worst.max((d.extra[k] - h.extra[k]).abs());
        }
    }
    assert!(
        worst < 1e-4,
        "device sprites differ from the host twin by {worst}"
    );
    eprintln!("{} sprites, worst difference {worst:.1e}", device.len());
}
