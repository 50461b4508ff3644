//! The analytic acceptance checks of the CPU backend (issue 2): Ritter, Stoker, Thacker and the
//! lake at rest, on the shipped scenes at their default spacing.

mod common;
use common::scene;
use freshet::model::analytic::Stoker;
use freshet::validation::{
    dam_break_l1, dam_of, front_position, simulate, thacker_l1, Outcome, THACKER_PLANAR,
    THACKER_RADIAL,
};

#[test]
fn ritter_error_is_small_and_converges() {
    let base = scene("ritter.toml", &[]);
    let mut errors = Vec::new();
    for k in 0..3 {
        let dx = base.spacing * 2f64.powi(1 - k);
        let s = scene("ritter.toml", &[&format!("particles.spacing={dx}")]);
        let o = simulate(&s, 6.0).unwrap();
        let e = dam_break_l1(&s, &o, 6.0).unwrap();
        eprintln!(
            "ritter spacing {dx}: relative L1 = {e:.5} ({} particles, {:.2} s)",
            o.particles, o.wall_s
        );
        assert!(o.stats.ledger_error <= 1e-6 && o.stats.nan_count == 0);
        errors.push((dx, e));
    }
    assert!(
        errors[1].1 <= 0.03,
        "default spacing: L1 {} > 3 %",
        errors[1].1
    );
    assert!(
        errors[0].1 > errors[1].1 && errors[1].1 > errors[2].1,
        "L1 must fall as spacing halves: {errors:?}"
    );
}

#[test]
fn stoker_error_and_shock_position() {
    let s = scene("stoker.toml", &[]);
    let o = simulate(&s, 6.0).unwrap();
    let e = dam_break_l1(&s, &o, 6.0).unwrap();
    let (x0, hl, hr) = dam_of(&s).unwrap();
    let st = Stoker::new(x0, hl, hr, 9.81);
    let shock = front_position(&o, 0.5 * (hr + st.middle_depth()));
    eprintln!(
        "stoker: relative L1 = {e:.5}, shock at {shock:.4} m (exact {:.4} m)",
        st.shock(6.0)
    );
    assert!(e <= 0.03, "L1 {e}");
    assert!((shock - st.shock(6.0)).abs() <= 0.1, "shock at {shock}");
}

#[test]
fn thacker_radial_at_one_period() {
    let s = scene("thacker_radial.toml", &[]);
    let t = THACKER_RADIAL.period();
    let o = simulate(&s, t).unwrap();
    let e = thacker_l1(&o, t, false);
    eprintln!(
        "thacker radial: relative L1 at T = {e:.5} ({} particles, {:.2} s)",
        o.particles, o.wall_s
    );
    assert!(e <= 0.10, "L1 {e}");
}

#[test]
fn thacker_planar_at_one_period() {
    let s = scene("thacker_planar.toml", &[]);
    let t = THACKER_PLANAR.period();
    let o = simulate(&s, t).unwrap();
    let e = thacker_l1(&o, t, true);
    eprintln!(
        "thacker planar: relative L1 at T = {e:.5} ({} particles, {:.2} s)",
        o.particles, o.wall_s
    );
    assert!(e <= 0.10, "L1 {e}");
}

fn lake(file: &str, bed: &str) -> f64 {
    let s = scene(file, &[&format!("model.bed=\"{bed}\"")]);
    let o = simulate(&s, 100.0).unwrap();
    eprintln!(
        "{file} bed={bed}: max speed after 100 s = {:.3e} m/s (peak over the run {:.3e})",
        o.stats.max_speed, o.peak_speed
    );
    assert!(o.stats.ledger_error <= 1e-6 && o.stats.nan_count == 0);
    o.stats.max_speed
}

#[test]
fn lake_at_rest_immersed() {
    let balanced = lake("lake_immersed.toml", "balanced");
    let analytic = lake("lake_immersed.toml", "analytic");
    // f64 round-off (measured 1e-13): a bound the CPU's balance must meet, not the GPU's f32 one.
    assert!(balanced <= 1e-10, "balanced: {balanced}");
    assert!(
        analytic > balanced,
        "the analytic bed term is not balanced: {analytic} vs {balanced}"
    );
}

#[test]
fn lake_at_rest_emerged() {
    let balanced = lake("lake_emerged.toml", "balanced");
    let analytic = lake("lake_emerged.toml", "analytic");
    assert!(balanced <= 1e-10, "balanced: {balanced}");
    assert!(
        analytic > balanced,
        "analytic {analytic} vs balanced {balanced}"
    );
}

/// At T the exact solution is back at its start, so a run that did nothing would pass there. At
/// T/2 the water is at the other extreme: the run must match it there, and the initial state
/// must not.
fn thacker_half_period(file: &str, period: f64, planar: bool) {
    let s = scene(file, &["time.fields=[]"]);
    let start: Outcome = simulate(&s, 1e-9).unwrap();
    let half = simulate(&s, 0.5 * period).unwrap();
    let e = thacker_l1(&half, 0.5 * period, planar);
    let still = thacker_l1(&start, 0.5 * period, planar);
    eprintln!("{file}: relative L1 at T/2 = {e:.5}; the initial state against T/2: {still:.5}");
    assert!(e <= 0.10, "L1 at T/2 {e}");
    assert!(still > 3.0 * e, "the motion matters: {still} vs {e}");
}

#[test]
fn thacker_radial_at_half_period() {
    thacker_half_period("thacker_radial.toml", THACKER_RADIAL.period(), false);
}

#[test]
fn thacker_planar_at_half_period() {
    thacker_half_period("thacker_planar.toml", THACKER_PLANAR.period(), true);
}
