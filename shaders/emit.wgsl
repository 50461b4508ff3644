// Emission (docs/architecture.md §4 sources), the twin of CpuBackend::emit: each inflow accumulates its
// hydrograph's volume over the step and, while a particle's worth is pending, appends a particle
// at a point of its region, moved downstream by how long ago it became due. The points are
// drawn on the host, ahead of time, from the shared emitter's pattern (they do not depend on
// time); this pass takes them in order. One thread, inflows in scene order, as the CPU does. Runs after the drift, before the
// sort, so new water is sorted, and gets density and forces, in the step that emits it.
//
// Per inflow (16 words): 0 pending volume, 1 particle volume, 2 emit depth, 3–4 velocity,
// 5 constant Q, 6 first table row, 7 table rows (0: constant), 8 first word of the point ring,
// 9 points written to the ring, 10 points taken, 11 particles emitted, 12 ring capacity (points).
// Words are f32 or u32 as named; 9–11 count from the last upload. The ring lets the host upload
// only the points it drew since the last batch.

fn ef(k: u32) -> f32 {
    return bitcast<f32>(emit[k]);
}

fn row(k: u32) -> vec2<f32> {
    return vec2<f32>(ef(k), ef(k + 1u));
}

// Q(t) of a table (Hydrograph::discharge): linear between rows, constant outside.
fn discharge(first: u32, rows: u32, t: f32) -> f32 {
    let r0 = row(first);
    if (t <= r0.x) {
        return r0.y;
    }
    for (var k = 1u; k < rows; k++) {
        let a = row(first + 2u * (k - 1u));
        let b = row(first + 2u * k);
        if (t <= b.x) {
            return a.y + (t - a.x) / (b.x - a.x) * (b.y - a.y);
        }
    }
    return row(first + 2u * (rows - 1u)).y;
}

// ∫ Q dt over [t0, t1] (Hydrograph::volume), exact for the piecewise-linear table.
fn volume(base: u32, t0: f32, t1: f32) -> f32 {
    let rows = emit[base + 7u];
    if (rows == 0u) {
        // Constant Q: Q dt, independent of the absolute time's rounding.
        return ef(base + 5u) * ctl.dt;
    }
    let first = emit[base + 6u];
    var a = t0;
    var qa = discharge(first, rows, t0);
    var v = 0.0;
    for (var k = 0u; k < rows; k++) {
        let r = row(first + 2u * k);
        if (r.x > t0 && r.x < t1) {
            v += 0.5 * (qa + r.y) * (r.x - a);
            a = r.x;
            qa = r.y;
        }
    }
    return v + 0.5 * (qa + discharge(first, rows, t1)) * (t1 - a);
}

// Q(t) of inflow record `base`, constant or table.
fn q_at(base: u32, t: f32) -> f32 {
    let rows = emit[base + 7u];
    if (rows == 0u) {
        return ef(base + 5u);
    }
    return discharge(emit[base + 6u], rows, t);
}

// How long ago a particle became due, from the volume left pending after it (twin of
// state::emission::emitted_age): it is emitted that far downstream.
fn emitted_age(left: f32, q: f32, dt: f32) -> f32 {
    if (q > 0.0) {
        return clamp(left / q, 0.0, dt);
    }
    return 0.0;
}

@compute @workgroup_size(1)
fn emit_particles() {
    if (ctl.running == 0u) {
        return;
    }
    let t1 = ctl.t_base + ctl.elapsed;
    let t0 = t1 - ctl.dt;
    for (var f = 0u; f < prm.n_inflows; f++) {
        let base = 16u * f;
        let vp = ef(base + 1u);
        var pending = ef(base) + volume(base, t0, t1);
        var taken = emit[base + 10u];
        let written = emit[base + 9u];
        let first = emit[base + 8u];
        let ring = emit[base + 12u];
        let depth = ef(base + 2u);
        let vel = vec2<f32>(ef(base + 3u), ef(base + 4u));
        var emitted = emit[base + 11u];
        let q1 = q_at(base, t1);
        while (pending >= vp && taken < written && ctl.n_prev < prm.capacity) {
            pending -= vp;
            let p = row(first + 2u * (taken % ring)) + vel * emitted_age(pending, q1, ctl.dt);
            taken += 1u;
            let slot = ctl.n_prev;
            ctl.n_prev = slot + 1u;
            pv[slot] = vec4<f32>(p, vel);
            mr[slot] = vec4<f32>(prm.water_density * vp, depth * prm.water_density, prm.h0, 1.0);
            pz[slot] = vec4<f32>(p, SHEET, UNSET_LEVEL);
            ax[slot] = vec4<f32>(0.0, 0.0, 0.0, prm.spacing2);
            ids[slot] = ctl.next_id;
            ctl.next_id += 1u;
            emitted += 1u;
        }
        emit[base] = bitcast<u32>(pending);
        emit[base + 10u] = taken;
        emit[base + 11u] = emitted;
    }
}
