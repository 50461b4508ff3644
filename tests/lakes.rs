//! Lakes at rest (issue 8): a `level` block is balanced by default, the volume it arrived at is
//! reported, and on the CPU backend it starts (and for a while stays) at rest on real terrain.

mod common;

use freshet::backend::Backend;
use freshet::cpu::CpuBackend;
use freshet::scene::Scene;

const ZURICH: &str = r#"
[terrain]
kind = "file"
path = "data:terrain/zh_dem_25.tif"
[particles]
spacing = 200.0
[time]
end = 60.0
output_every = 10.0
[[water]]
region = { rect = [677562.5, 243862.5, 687537.5, 253012.5] }
level = 450.0
"#;

fn zurich(extra: &str) -> Option<Scene> {
    common::data_dir()?;
    let text = format!("{ZURICH}{extra}");
    let here = std::path::Path::new(".");
    Some(Scene::from_text(&text, "zurich.toml", "zurich", here, &[]).unwrap())
}

#[test]
fn a_level_block_on_real_terrain_is_balanced_and_stays_at_rest_on_the_cpu() {
    let Some(s) = zurich("") else { return };
    let mut b = CpuBackend::new(&s).unwrap();
    let notes = b.notes();
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(
        notes[0].contains("balanced as a lake at rest") && notes[0].contains("asked"),
        "{}",
        notes[0]
    );
    let report = b.balance_report().unwrap();
    assert!(report.residual < 1e-12, "residual {}", report.residual);
    let blk = &report.blocks[0];
    // The balanced volume is near the one asked for (shoreline particles dropped).
    let change = (blk.volume_balanced / blk.volume_asked - 1.0).abs();
    assert!(change < 0.05, "volume changed by {change}");
    let e0 = b.stats().unwrap().energy;
    b.advance_to(60.0).unwrap();
    let st = b.stats().unwrap();
    assert!(
        st.max_speed < 1e-8,
        "max speed {:.3e} m/s after 60 s",
        st.max_speed
    );
    assert!(
        ((st.energy - e0) / e0).abs() < 1e-12,
        "energy {e0} → {}",
        st.energy
    );
}

#[test]
fn balance_false_keeps_the_lattice_masses_and_the_lake_moves() {
    let Some(s) = zurich("balance = false\n") else {
        return;
    };
    let mut b = CpuBackend::new(&s).unwrap();
    assert!(b.notes().is_empty());
    b.advance_to(60.0).unwrap();
    // Without balancing the kernel-smoothed depth is not the stated one: the water moves.
    assert!(b.stats().unwrap().max_speed > 1e-3);
}

#[test]
fn the_lattice_spans_the_domain_in_whole_cells() {
    let Some(s) = zurich("") else { return };
    let b = CpuBackend::new(&s).unwrap();
    let snap = b.snapshot().unwrap();
    let (w, h) = (s.params.width as f64, s.params.height as f64);
    let (cx, cy) = (w / (w / s.spacing).round(), h / (h / s.spacing).round());
    assert!((cx / s.spacing - 1.0).abs() < 0.5 / (w / s.spacing).round());
    // Every particle at a cell centre: each closed edge is half a cell from its nearest ones.
    // The centre is rounded to f32, so that the GPU holds the balanced state exactly.
    for p in &snap.pos {
        let centre = |x: f64, c: f64| ((x / c - 0.5).round() + 0.5) * c;
        let on_f32 = |x: f64, c: f64| centre(x, c) as f32 as f64;
        assert!(
            p.x == on_f32(p.x, cx) && p.y == on_f32(p.y, cy),
            "{p}: cell centre ({}, {})",
            centre(p.x, cx),
            centre(p.y, cy)
        );
        assert!(p.x >= 0.5 * cx - 1e-6 && p.x <= w - 0.5 * cx + 1e-6, "{p}");
    }
}

const MEREWETHER_HOUSES: &str = r#"
[terrain]
kind = "file"
path = "data:merewether/topography1.asc"
nodata = "wall"
[particles]
spacing = 4.0
[time]
end = 300.0
output_every = 30.0
[[water]]
region = { rect = [-1e9, -1e9, 1e9, 1e9] }
level = 21.0
[[obstacle]]
kind = "polygon"
files = "data:merewether/houses/*.csv"
"#;

/// The rest-mode finder (`cpu::modes`) predicts what the run does: a lake whose rest state has a
/// static mode (λ > 0) leaves rest at a rate no faster than √λ (damping only slows it) and not
/// much slower; one without stays at round-off. The analysis leaves the state as it found it.
/// The pairwise surface gradient has such a mode beside Merewether's houses; the balanced one,
/// with its wall term, has none (docs/architecture.md §4.5).
#[test]
fn the_rest_mode_predicts_how_the_merewether_lake_with_houses_leaves_rest() {
    let Some(_) = common::data_dir() else { return };
    let pairwise = rest_mode_against_run("[model]\nbed = \"pairwise\"\n");
    assert!(
        pairwise > 1e-4,
        "the pairwise form's wall mode is gone: λ = {pairwise}"
    );
    let balanced = rest_mode_against_run("");
    assert!(
        balanced <= 1e-4,
        "the balanced form has a wall mode: λ = {balanced}"
    );
}

/// Finds the Merewether lake's rest mode with `extra` appended to the scene, checks the run
/// against it (above) and returns λ.
fn rest_mode_against_run(extra: &str) -> f64 {
    let here = std::path::Path::new(".");
    let text = format!("{MEREWETHER_HOUSES}{extra}");
    let s = Scene::from_text(&text, "mw.toml", "mw", here, &[]).unwrap();
    let mut b = CpuBackend::new(&s).unwrap();
    let before = b.snapshot().unwrap();
    let mode = b.rest_mode(&freshet::cpu::modes::ModeSearch::default());
    let after = b.snapshot().unwrap();
    let same = before.pos == after.pos && before.h == after.h && before.rho == after.rho;
    assert!(same, "the analysis changed the state");
    assert!(mode.residual < 0.05 || mode.lambda <= 1e-4, "{mode:?}");
    let speed_at = |b: &mut CpuBackend, t: f64| {
        b.advance_to(t).unwrap();
        b.stats().unwrap().max_speed
    };
    let (v1, v2) = (speed_at(&mut b, 120.0), speed_at(&mut b, 180.0));
    if mode.lambda > 1e-4 {
        let rate = (v2 / v1).ln() / 60.0;
        let bound = mode.growth_rate;
        assert!(
            rate <= 1.1 * bound && rate >= 0.3 * bound,
            "measured growth {rate:.4}/s against √λ = {bound:.4}/s ({v1:.2e} → {v2:.2e} m/s): {mode:?}"
        );
        assert!(mode.wall_distance < 2.0 * s.params.h0 as f64, "{mode:?}");
    } else {
        assert!(
            v2 < 1e-8,
            "no growing mode ({mode:?}) yet {v2:.2e} m/s at 180 s"
        );
    }
    mode.lambda
}

/// The still-water form (docs/architecture.md §4.6) holds the 4 m house lake at round-off,
/// where the pair sum alone (`rest_time = 0`, the form before) lets a static mode grow from it.
#[test]
fn the_still_water_form_holds_the_house_lake_that_the_pair_sum_lets_leave_rest() {
    let Some(_) = common::data_dir() else { return };
    let run = |extra: &str| {
        let text = format!("{MEREWETHER_HOUSES}{extra}");
        let s = Scene::from_text(&text, "mw.toml", "mw", std::path::Path::new("."), &[]).unwrap();
        let mut b = CpuBackend::new(&s).unwrap();
        let mut speeds = vec![];
        for t in [300.0, 600.0] {
            b.advance_to(t).unwrap();
            speeds.push(b.stats().unwrap().max_speed);
        }
        speeds
    };
    let held = run("");
    assert!(held[1] < 1e-10, "the form let the lake move: {held:?} m/s");
    let pair = run("[model]\nrest_time = 0.0\n");
    assert!(
        pair[1] > 10.0 * pair[0] && pair[1] > 100.0 * held[1],
        "the pair sum's mode did not grow: {pair:?} m/s (form: {held:?})"
    );
}

/// In a flow the still-water form gives way to the pair sum: Thacker's planar surface sloshing in
/// its bowl, on the balanced bed, moves with it as without it, to less than a change of g by 1e-7
/// moves it. (Its wet/dry edge is chaotic at that level: g × (1 + 1e-7) moves some particles
/// there by millimetres within 1 s, so the runs are compared by how many particles move at all.)
#[test]
fn the_still_water_form_leaves_a_sloshing_surface_to_the_pair_sum() {
    let text = std::fs::read_to_string("scenes/thacker_planar.toml").unwrap();
    let run = |sets: &[&str]| {
        let mut all = vec![freshet::scene::Override::parse("model.bed=\"balanced\"").unwrap()];
        all.extend(
            sets.iter()
                .map(|s| freshet::scene::Override::parse(s).unwrap()),
        );
        let s =
            Scene::from_text(&text, "thacker.toml", "t", std::path::Path::new("."), &all).unwrap();
        let mut b = CpuBackend::new(&s).unwrap();
        b.advance_to(1.0).unwrap();
        b.snapshot().unwrap().pos
    };
    let without = run(&["model.rest_time=0.0"]);
    let moved = |other: &[glam::DVec2]| {
        assert_eq!(other.len(), without.len());
        let d: Vec<f64> = other
            .iter()
            .zip(&without)
            .map(|(a, b)| (*a - *b).length())
            .collect();
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        (d.iter().filter(|&&x| x > 1e-7).count(), mean)
    };
    let (form_n, form_mean) = moved(&run(&[]));
    let (g_n, g_mean) = moved(&run(&["model.rest_time=0.0", "model.gravity=9.810001"]));
    eprintln!(
        "moved > 1e-7 m: {form_n} by the form, {g_n} by g (1 + 1e-7); mean {form_mean:.2e} / {g_mean:.2e} m of {} particles",
        without.len()
    );
    assert!(g_n > 0, "the comparison cannot see a change of g");
    assert!(
        form_n < g_n && form_mean < g_mean,
        "the form moved {form_n} particles (mean {form_mean:.2e} m), more than g (1 + 1e-7): {g_n} ({g_mean:.2e} m)"
    );
}
