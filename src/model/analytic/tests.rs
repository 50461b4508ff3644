//! The analytic solutions against values computed independently of them.

//! Each solution is checked against values computed here independently of the helpers it
//! uses: a separate Riemann solve and the jump conditions for Stoker, closed forms for the
//! Thacker states, and for all three the shallow-water equations themselves (central finite
//! differences of the analytic depth and velocity), volume and momentum balances.
use super::*;
use std::f64::consts::PI;

const G: f64 = 9.81;

/// The scenes' radial case (scenes/thacker_radial.toml).
const RADIAL: ThackerRadial = ThackerRadial {
    h0: 0.1,
    a: 1.0,
    r0: 0.8,
    g: G,
};
/// The scenes' planar case (scenes/thacker_planar.toml).
const PLANAR: ThackerPlanar = ThackerPlanar {
    h0: 0.1,
    a: 1.0,
    eta: 0.5,
    g: G,
};

/// Central difference of `f` at `s` with step `d`.
fn diff(f: impl Fn(f64) -> f64, s: f64, d: f64) -> f64 {
    (f(s + d) - f(s - d)) / (2.0 * d)
}

/// The point in [lo, hi] where `p` turns from true to false (p(lo) true, p(hi) false).
fn edge(p: impl Fn(f64) -> bool, mut lo: f64, mut hi: f64) -> f64 {
    assert!(p(lo) && !p(hi), "no edge in [{lo}, {hi}]");
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if p(m) {
            lo = m;
        } else {
            hi = m;
        }
    }
    0.5 * (lo + hi)
}

/// Midpoint rule for ∫ f over [a, b] with n cells.
fn integrate(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
    let dx = (b - a) / n as f64;
    (0..n).map(|i| f(a + (i as f64 + 0.5) * dx)).sum::<f64>() * dx
}

/// Midpoint-rule moments (∫ h, ∫ x h, ∫ y h) over the scenes' 4 m × 4 m domain, which is
/// [−2, 2]² about the bowl's centre.
fn moments(h: impl Fn(f64, f64) -> f64, n: usize) -> (f64, f64, f64) {
    let d = 4.0 / n as f64;
    let (mut v, mut mx, mut my) = (0.0, 0.0, 0.0);
    for j in 0..n {
        let y = -2.0 + (j as f64 + 0.5) * d;
        for i in 0..n {
            let x = -2.0 + (i as f64 + 0.5) * d;
            let hh = h(x, y);
            v += hh;
            mx += x * hh;
            my += y * hh;
        }
    }
    (v * d * d, mx * d * d, my * d * d)
}

/// Residuals (mass, x momentum, y momentum) of the 2-D shallow-water equations
/// ∂h/∂t + ∂(hu)/∂x + ∂(hv)/∂y = 0, ∂u/∂t + u ∂u/∂x + v ∂u/∂y + g ∂(h + z)/∂x = 0 (and
/// likewise for v) at (x, y, t), by central differences of step `d` in x, y and t.
fn swe_residual(
    h: &dyn Fn(f64, f64, f64) -> f64,
    vel: &dyn Fn(f64, f64, f64) -> (f64, f64),
    z: &dyn Fn(f64, f64) -> f64,
    (x, y, t): (f64, f64, f64),
    d: f64,
) -> [f64; 3] {
    let (u, v) = vel(x, y, t);
    let hu = |x: f64, y: f64| h(x, y, t) * vel(x, y, t).0;
    let hv = |x: f64, y: f64| h(x, y, t) * vel(x, y, t).1;
    let surf = |x: f64, y: f64| h(x, y, t) + z(x, y);
    let mass = diff(|s| h(x, y, s), t, d) + diff(|s| hu(s, y), x, d) + diff(|s| hv(x, s), y, d);
    let comp = |k: usize| {
        let c = move |x: f64, y: f64, t: f64| {
            let w = vel(x, y, t);
            if k == 0 {
                w.0
            } else {
                w.1
            }
        };
        diff(|s| c(x, y, s), t, d) + u * diff(|s| c(s, y, t), x, d) + v * diff(|s| c(x, s, t), y, d)
    };
    let mom_x = comp(0) + G * diff(|s| surf(s, y), x, d);
    let mom_y = comp(1) + G * diff(|s| surf(x, s), y, d);
    [mass, mom_x, mom_y]
}

/// The bowl of scenes/thacker_*.toml about its centre ([terrain] kind = "bowl":
/// bowl_depth (r²/bowl_radius² − 1)), written out here rather than taken from the solutions.
fn bowl(h0: f64, a: f64) -> impl Fn(f64, f64) -> f64 {
    move |x, y| h0 * ((x * x + y * y) / (a * a) - 1.0)
}

/// Wet dam break solved independently of `Stoker`: the middle depth h joins the left state
/// through the rarefaction, u = 2 (√(g hl) − √(g h)), and the right state through the shock,
/// u = (h − hr) √(g (h + hr) / (2 h hr)); the shock speed is mass conservation's
/// h u / (h − hr). Returns (h, u, shock speed).
fn riemann_wet(hl: f64, hr: f64, g: f64) -> (f64, f64, f64) {
    let rare = |h: f64| 2.0 * ((g * hl).sqrt() - (g * h).sqrt());
    let shock = |h: f64| (h - hr) * (g * (h + hr) / (2.0 * h * hr)).sqrt();
    let h = edge(|h| shock(h) < rare(h), hr, hl);
    let u = rare(h);
    (h, u, h * u / (h - hr))
}

/// 1-D Stoker cases (x0, hl, hr): the SWASHES one (subcritical middle state, whose plateau
/// reaches back past the dam), two with a supercritical middle state, and a weak shock.
const STOKER_CASES: [(f64, f64, f64); 4] = [
    (5.0, 0.005, 0.001),
    (5.0, 0.005, 0.0001),
    (0.0, 1.0, 0.5),
    (10.0, 2.0, 0.02),
];

/// The fan's head and tail and the shock of `s` at t, read off `Stoker::at` alone given the
/// independently solved middle state (hm, um): where the water stops being the still left
/// state, where the speed reaches um, where the depth drops below the mean of hm and hr.
fn waves(s: &Stoker, t: f64, (hm, um): (f64, f64)) -> [f64; 3] {
    let reach = 4.0 * t * (s.g * s.hl).sqrt();
    // Not symmetric about the dam, so that bisection does not land on a wave by chance.
    let (lo, hi) = (s.x0 - 0.83 * reach, s.x0 + 1.07 * reach);
    let at_rest = |x: f64| {
        let (h, u) = s.at(x, t);
        (h - s.hl).abs() <= 1e-12 * s.hl && u.abs() <= 1e-12
    };
    let head = edge(at_rest, lo, hi);
    let front = edge(|x| s.at(x, t).0 > 0.5 * (hm + s.hr), lo, hi);
    let tail = edge(
        |x| s.at(x, t).1 < um * (1.0 - 1e-12),
        head,
        front - 1e-9 * reach,
    );
    [head, tail, front]
}

#[test]
fn stoker_matches_swashes_at_6s() {
    let s = Stoker::new(5.0, 0.005, 0.001, G);
    assert!(
        (s.middle_depth() - 0.0025394).abs() < 2e-7,
        "{}",
        s.middle_depth()
    );
    assert!(
        (s.middle_speed() - 0.12728).abs() < 2e-5,
        "{}",
        s.middle_speed()
    );
    assert!((s.shock(6.0) - 6.2598).abs() < 2e-4, "{}", s.shock(6.0));
    // The profile `at` gives at 6 s: still water either side of the waves, the middle state
    // between the rarefaction's tail (4.8167 m) and the shock (6.2598 m), and the fan from
    // its head at x0 − 6 √(g hl) = 3.6712 m.
    let close = |(h, u): (f64, f64), (hw, uw): (f64, f64), tol: f64| {
        assert!(
            (h - hw).abs() <= tol * hw && (u - uw).abs() <= tol * uw.abs().max(1e-3),
            "({h}, {u}) vs ({hw}, {uw})"
        );
    };
    close(s.at(1.0, 6.0), (0.005, 0.0), 1e-12);
    close(s.at(3.67, 6.0), (0.005, 0.0), 1e-12);
    close(s.at(4.83, 6.0), (0.0025394, 0.12728), 2e-4);
    close(s.at(6.25, 6.0), (0.0025394, 0.12728), 2e-4);
    close(s.at(6.27, 6.0), (0.001, 0.0), 1e-12);
    close(s.at(9.0, 6.0), (0.001, 0.0), 1e-12);
    // The middle state reaches back past the dam (its u − c < 0); inside the fan, at 4.2 m,
    // u − c = (x − x0)/t and u + 2c = 2 √(g hl) give h = 0.0037614 m, u = 0.058759 m/s.
    close(s.at(5.0, 6.0), (0.0025394, 0.12728), 2e-4);
    close(s.at(4.2, 6.0), (0.0037614, 0.058759), 2e-5);
}

#[test]
fn stoker_agrees_with_independent_riemann_solve() {
    for (x0, hl, hr) in STOKER_CASES {
        let s = Stoker::new(x0, hl, hr, G);
        let (hm, um, sp) = riemann_wet(hl, hr, G);
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
        assert!(
            rel(s.middle_depth(), hm) < 1e-10,
            "{hl} {hr}: h {}",
            s.middle_depth()
        );
        assert!(
            rel(s.middle_speed(), um) < 1e-10,
            "{hl} {hr}: u {}",
            s.middle_speed()
        );
        for t in [0.5, 3.0, 6.0] {
            assert!(
                rel(s.shock(t) - x0, sp * t) < 1e-10,
                "{hl} {hr}: shock {}",
                s.shock(t)
            );
            // Wave positions in `at`: the fan's head x0 − t √(g hl), its tail
            // x0 + t (u_m − √(g h_m)), and the shock; the plateau between tail and shock.
            let scale = t * (G * hl).sqrt();
            let got = waves(&s, t, (hm, um));
            let want = [x0 - scale, x0 + t * (um - (G * hm).sqrt()), x0 + sp * t];
            for (got, want) in got.into_iter().zip(want) {
                assert!(
                    (got - want).abs() < 1e-9 * scale,
                    "{hl} {hr} t={t}: {got} vs {want}"
                );
            }
            for f in [0.01, 0.5, 0.99] {
                let (h, u) = s.at(want[1] + f * (want[2] - want[1]), t);
                assert!(
                    rel(h, hm) < 1e-10 && rel(u, um) < 1e-10,
                    "{hl} {hr}: {h} {u}"
                );
            }
        }
    }
}

#[test]
fn stoker_shock_satisfies_rankine_hugoniot() {
    for (x0, hl, hr) in STOKER_CASES {
        let s = Stoker::new(x0, hl, hr, G);
        let (hm, um, _) = riemann_wet(hl, hr, G);
        // Locate the shock in `at` at two times and take its speed from them.
        let (t1, t2) = (2.0, 6.0);
        let (x1, x2) = (waves(&s, t1, (hm, um))[2], waves(&s, t2, (hm, um))[2]);
        let sp = (x2 - x1) / (t2 - t1);
        let scale = (G * hl).sqrt();
        // It started at the dam and moves at constant speed.
        assert!(((x1 - x0) / t1 - sp).abs() < 1e-9 * scale, "{hl} {hr}");
        let eps = 1e-9 * scale * t2;
        let (h1, u1) = s.at(x2 - eps, t2);
        let (h2, u2) = s.at(x2 + eps, t2);
        assert!((h1 - h2).abs() > 0.01 * hr, "no jump at {x2}");
        // Mass and momentum fluxes are continuous in the shock's frame.
        let mass = h1 * (u1 - sp) - h2 * (u2 - sp);
        let mom = h1 * u1 * (u1 - sp) + 0.5 * G * h1 * h1 - h2 * u2 * (u2 - sp) - 0.5 * G * h2 * h2;
        assert!(mass.abs() < 1e-9 * h2 * sp, "{hl} {hr}: mass {mass}");
        assert!(mom.abs() < 1e-9 * G * h1 * h1, "{hl} {hr}: momentum {mom}");
        // Lax's entropy condition for a 2-shock: u2 + c2 < S < u1 + c1.
        assert!(
            u2 + (G * h2).sqrt() < sp && sp < u1 + (G * h1).sqrt(),
            "{hl} {hr}"
        );
    }
}

#[test]
fn stoker_rarefaction_is_a_simple_wave() {
    for (x0, hl, hr) in STOKER_CASES {
        let s = Stoker::new(x0, hl, hr, G);
        let (hm, um, _) = riemann_wet(hl, hr, G);
        let cl = (G * hl).sqrt();
        let cm = (G * hm).sqrt();
        for t in [0.5, 2.0, 6.0] {
            let (head, tail) = (x0 - cl * t, x0 + (um - cm) * t);
            let hs = |x: f64, t: f64| s.at(x, t).0;
            let us = |x: f64, t: f64| s.at(x, t).1;
            for k in 0..=100 {
                let x = head + (tail - head) * (0.001 + 0.998 * k as f64 / 100.0);
                let (h, u) = s.at(x, t);
                let c = (G * h).sqrt();
                // The Riemann invariant u + 2c keeps the left state's value 2 √(g hl) ...
                assert!(
                    (u + 2.0 * c - 2.0 * cl).abs() < 1e-12 * cl,
                    "{hl} {hr} x={x}: {u} {h}"
                );
                // ... and the fan is centred on the dam: x − x0 = (u − c) t.
                assert!(
                    ((u - c) * t - (x - x0)).abs() < 1e-12 * cl * t,
                    "{hl} {hr} x={x}"
                );
                // The 1-D equations hold inside the fan.
                let d = 1e-6 * cl * t;
                let mass = diff(|q| hs(x, q), t, d) + diff(|q| hs(q, t) * us(q, t), x, d);
                let mom = diff(|q| us(x, q), t, d)
                    + u * diff(|q| us(q, t), x, d)
                    + G * diff(|q| hs(q, t), x, d);
                assert!(mass.abs() < 1e-6 * hl / t, "{hl} {hr} x={x}: mass {mass}");
                assert!(
                    mom.abs() < 1e-6 * G * hl / (cl * t),
                    "{hl} {hr} x={x}: momentum {mom}"
                );
            }
            // Still water ahead of the fan's head; continuous at both ends of the fan.
            for f in [1e-9, 0.1, 1.0] {
                assert_eq!(s.at(head - f * cl * t, t), (hl, 0.0), "{hl} {hr} t={t}");
            }
            let e = 1e-12 * cl * t;
            assert!((hs(head + e, t) - hl).abs() < 1e-9 * hl, "{hl} {hr}");
            assert!((hs(tail - e, t) - hm).abs() < 1e-9 * hm, "{hl} {hr}");
            assert!((hs(tail + e, t) - hm).abs() < 1e-9 * hm, "{hl} {hr}");
        }
    }
}

#[test]
fn stoker_conserves_volume_and_balances_momentum() {
    // On [x0 − 5, x0 + 5], with the waves inside, ∫ h dx stays 5 (hl + hr) and ∫ h u dx grows
    // at the net pressure force g (hl² − hr²)/2 of the still water outside.
    let (x0, hl, hr) = (5.0, 0.005, 0.001);
    let s = Stoker::new(x0, hl, hr, G);
    let (hm, um, _) = riemann_wet(hl, hr, G);
    for t in [0.5, 1.0, 2.0, 4.0, 6.0] {
        // Midpoint rule on each smooth piece between the waves.
        let [head, tail, front] = waves(&s, t, (hm, um));
        let cuts = [x0 - 5.0, head, tail, front, x0 + 5.0];
        let total = |f: &dyn Fn(f64) -> f64| {
            cuts.windows(2)
                .map(|w| integrate(f, w[0], w[1], 20_000))
                .sum::<f64>()
        };
        let vol = total(&|x| s.at(x, t).0);
        let mom = total(&|x| {
            let (h, u) = s.at(x, t);
            h * u
        });
        let (vol_want, mom_want) = (5.0 * (hl + hr), 0.5 * G * (hl * hl - hr * hr) * t);
        assert!(
            (vol - vol_want).abs() < 1e-9 * vol_want,
            "t={t}: volume {vol}"
        );
        assert!(
            (mom - mom_want).abs() < 1e-8 * mom_want,
            "t={t}: momentum {mom} vs {mom_want}"
        );
    }
}

#[test]
fn thacker_periods_match_swashes() {
    assert!(
        (RADIAL.period() - 2.24285).abs() < 1e-5,
        "{}",
        RADIAL.period()
    );
    assert!(
        (PLANAR.period() - 4.4857).abs() < 1e-4,
        "{}",
        PLANAR.period()
    );
    // The initial surface is the stated paraboloid, with the scene's c0 and c2.
    let (c0, c2) = RADIAL.initial_surface();
    assert!(
        (c0 - 0.025).abs() < 1e-12 && (c2 - 0.05625).abs() < 1e-12,
        "{c0} {c2}"
    );
    for rr in [0.0, 0.3, 0.6, 0.85] {
        let want = (c0 - c2 * rr * rr + 0.1 * (1.0 - rr * rr)).max(0.0);
        assert!((RADIAL.depth(rr, 0.0) - want).abs() < 1e-12);
    }
}

/// Radial velocity u_r = ω r A sin ωt / (2 (1 − A cos ωt)) of Thacker's paraboloid, from
/// ω = √(8 g h0)/a and A = (a² − r0²)/(a² + r0²) computed here; as (u, v) at (x, y).
fn radial_velocity(c: &ThackerRadial) -> impl Fn(f64, f64, f64) -> (f64, f64) {
    let w = (8.0 * c.g * c.h0).sqrt() / c.a;
    let aa = (c.a * c.a - c.r0 * c.r0) / (c.a * c.a + c.r0 * c.r0);
    move |x, y, t| {
        let k = w * aa * (w * t).sin() / (2.0 * (1.0 - aa * (w * t).cos()));
        (k * x, k * y)
    }
}

#[test]
fn thacker_radial_closed_form_states() {
    // h0 = 0.1, a = 1, r0 = 0.8: A = 0.36/1.64 = 9/41, ω = √(8 · 9.81 · 0.1).
    let (h0, aa, w): (f64, f64, f64) = (0.1, 9.0 / 41.0, (8.0 * G * 0.1f64).sqrt());
    let q = (1.0 - aa * aa).sqrt();
    // Depth h = h0 (√(1 − A²)/k − (1 − A²) r²/(a² k²)), k = 1 − A cos ωt; shoreline where
    // it vanishes, r² = a² k / √(1 − A²).
    let exact = |r: f64, t: f64| {
        let k = 1.0 - aa * (w * t).cos();
        (h0 * (q / k - q * q * r * r / (k * k))).max(0.0)
    };
    let period = 2.0 * PI / w;
    // Centre depths: 0.125 m at rest (t = 0 and T), h0 √(1 − A²) at T/4, 0.08 m at T/2.
    for (t, want) in [
        (0.0, 0.125),
        (0.25, 0.1 * q),
        (0.5, 0.08),
        (0.75, 0.1 * q),
        (1.0, 0.125),
        (2.0, 0.125),
    ] {
        let got = RADIAL.depth(0.0, t * period);
        assert!((got - want).abs() < 1e-12, "t = {t} T: {got} vs {want}");
    }
    for t in [0.0, 0.1, 0.25, 1.0 / 3.0, 0.5, 0.71, 0.9, 1.37, 2.6] {
        let t = t * period;
        let k = 1.0 - aa * (w * t).cos();
        let shore = (k / q).sqrt();
        let got = edge(|r| RADIAL.depth(r, t) > 0.0, 0.0, 2.0);
        assert!(
            (got - shore).abs() < 1e-9,
            "t = {t}: shoreline {got} vs {shore}"
        );
        for i in 0..=40 {
            let r = 1.5 * i as f64 / 40.0;
            let (got, want) = (RADIAL.depth(r, t), exact(r, t));
            assert!(
                (got - want).abs() < 1e-13,
                "r = {r}, t = {t}: {got} vs {want}"
            );
        }
    }
    // The shoreline at rest: r² = a² √((1 − A)/(1 + A)) = 0.8.
    let shore0 = edge(|r| RADIAL.depth(r, 0.0) > 0.0, 0.0, 2.0);
    assert!((shore0 * shore0 - 0.8).abs() < 1e-9, "{shore0}");
}

/// Sample points on a grid over the scenes' domain that are wet with a margin, at fractions
/// of the period.
fn wet_samples(depth: &dyn Fn(f64, f64, f64) -> f64, period: f64) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    for tf in [0.0, 0.05, 0.25, 0.4, 0.5, 0.6, 0.75, 0.9, 1.0, 1.3] {
        let t = tf * period;
        for j in 0..=32 {
            for i in 0..=32 {
                let (x, y) = (-1.6 + 0.1 * i as f64 + 0.013, -1.6 + 0.1 * j as f64 - 0.007);
                if depth(x, y, t) > 5e-3 {
                    out.push((x, y, t));
                }
            }
        }
    }
    out
}

/// Max over `points` of the mass and momentum residuals, scaled by h0 ω and g h0 / a.
fn max_residuals(
    h: &dyn Fn(f64, f64, f64) -> f64,
    vel: &dyn Fn(f64, f64, f64) -> (f64, f64),
    z: &dyn Fn(f64, f64) -> f64,
    points: &[(f64, f64, f64)],
    (h0, a, w): (f64, f64, f64),
) -> (f64, f64) {
    let (mut m, mut p) = (0.0f64, 0.0f64);
    for &pt in points {
        let [mass, mx, my] = swe_residual(h, vel, z, pt, 1e-5);
        m = m.max(mass.abs() / (h0 * w));
        p = p.max(mx.abs().max(my.abs()) / (G * h0 / a));
    }
    (m, p)
}

#[test]
fn thacker_radial_satisfies_shallow_water_equations() {
    let c = &RADIAL;
    let h = |x: f64, y: f64, t: f64| c.depth((x * x + y * y).sqrt(), t);
    let vel = radial_velocity(c);
    let z = bowl(c.h0, c.a);
    let w = (8.0 * G * c.h0).sqrt() / c.a;
    let points = wet_samples(&h, 2.0 * PI / w);
    assert!(points.len() > 2000, "{}", points.len());
    let (m, p) = max_residuals(&h, &vel, &z, &points, (c.h0, c.a, w));
    assert!(m < 1e-6, "mass residual {m}");
    assert!(p < 1e-6, "momentum residual {p}");
}

#[test]
fn thacker_planar_closed_form_and_scene_state() {
    let c = &PLANAR;
    let w = (2.0 * G * c.h0).sqrt() / c.a;
    // The wet region is the disc of radius a about η (cos ωt, sin ωt), the depth the bowl's
    // paraboloid moved there: h = h0 (a² − |p − η e(t)|²)/a².
    for t in [0.0, 0.1, 0.25, 1.0 / 3.0, 0.5, 0.8, 1.0, 1.9] {
        let t = t * 2.0 * PI / w;
        let (cx, cy) = (c.eta * (w * t).cos(), c.eta * (w * t).sin());
        for j in 0..=30 {
            for i in 0..=30 {
                let (x, y) = (-1.5 + 0.1 * i as f64, -1.5 + 0.1 * j as f64);
                let rr = (x - cx).powi(2) + (y - cy).powi(2);
                let want = (c.h0 * (1.0 - rr / (c.a * c.a))).max(0.0);
                let got = c.depth(x, y, t);
                assert!(
                    (got - want).abs() < 1e-14,
                    "({x}, {y}, {t}): {got} vs {want}"
                );
            }
        }
        // The water moves with the disc's centre: (u, v) = d/dt η e(t).
        let (u, v) = c.velocity(t);
        let want = (-c.eta * w * (w * t).sin(), c.eta * w * (w * t).cos());
        assert!(
            (u - want.0).abs() < 1e-12 && (v - want.1).abs() < 1e-12,
            "{t}: ({u}, {v})"
        );
    }
    // scenes/thacker_planar.toml starts from the surface 0.1 x − 0.025 with v = (0, 0.70036).
    for (x, y) in [(0.0, 0.0), (0.5, -0.3), (-0.2, 0.6)] {
        let surf = c.depth(x, y, 0.0) + bowl(c.h0, c.a)(x, y);
        assert!((surf - (0.1 * x - 0.025)).abs() < 1e-14, "{surf}");
    }
    let (u, v) = c.velocity(0.0);
    assert!(u.abs() < 1e-15 && (v - 0.70036).abs() < 1e-5, "({u}, {v})");
}

#[test]
fn thacker_planar_satisfies_shallow_water_equations() {
    let c = &PLANAR;
    let h = |x: f64, y: f64, t: f64| c.depth(x, y, t);
    let vel = |_: f64, _: f64, t: f64| c.velocity(t);
    let z = bowl(c.h0, c.a);
    let w = (2.0 * G * c.h0).sqrt() / c.a;
    let points = wet_samples(&h, 2.0 * PI / w);
    assert!(points.len() > 2000, "{}", points.len());
    let (m, p) = max_residuals(&h, &vel, &z, &points, (c.h0, c.a, w));
    assert!(m < 1e-6, "mass residual {m}");
    assert!(p < 1e-6, "momentum residual {p}");
}

#[test]
fn thacker_volumes_are_conserved() {
    // Both solutions hold π h0 a²/2 of water at every t (a paraboloid of depth h0 on radius
    // a, in the planar case; for the radial one the wet radius and depth change together).
    let want = PI * 0.1 * 1.0 / 2.0;
    let (wr, wp) = ((8.0 * G * 0.1f64).sqrt(), (2.0 * G * 0.1f64).sqrt());
    let n = 1000;
    for f in [0.0, 0.125, 0.25, 0.37, 0.5, 0.625, 0.75, 0.875, 1.0, 1.5] {
        let t = f * 2.0 * PI / wr;
        let (vr, _, _) = moments(|x, y| RADIAL.depth((x * x + y * y).sqrt(), t), n);
        assert!(
            (vr - want).abs() < 3e-6 * want,
            "radial t = {f} T: {vr} vs {want}"
        );
        let t = f * 2.0 * PI / wp;
        let (vp, mxp, myp) = moments(|x, y| PLANAR.depth(x, y, t), n);
        assert!(
            (vp - want).abs() < 3e-6 * want,
            "planar t = {f} T: {vp} vs {want}"
        );
        // The planar water's centre of mass circles with the disc: η (cos ωt, sin ωt).
        let (cx, cy) = (mxp / vp, myp / vp);
        let dist = (cx - 0.5 * (wp * t).cos()).hypot(cy - 0.5 * (wp * t).sin());
        assert!(dist < 1e-6, "planar t = {f} T: centroid ({cx}, {cy})");
    }
}
