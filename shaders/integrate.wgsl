// Time stepping (docs/architecture.md §4), the twin of CpuBackend::advance/step_once and src/cpu/integrate.rs:
//   step_begin (one thread): dt from the last step's reductions (CFL, acceleration bound, a
//     fixed dt and sub-stepping, landing exactly on the target), the grid for this step;
//   kick_drift: half kick with Manning friction and the terrain-difference restraint, ballistic
//     fall, drift with closed/open edges, obstacles, NoData cells and outflows;
//   kick: the second half kick, the next step's dt reductions and the finiteness checks.

fn f_bits(x: f32) -> u32 {
    return bitcast<u32>(max(x, 0.0));
}

@compute @workgroup_size(1)
fn step_begin() {
    ctl.n_prev = ctl.n_alive;
    atomicStore(&ctl.merged, 0u);
    if (ctl.running == 0u) {
        return;
    }
    if (ctl.taken >= ctl.budget || ctl.landed != 0u || atomicLoad(&ctl.bad_count) != 0u) {
        ctl.running = 0u;
        return;
    }
    let rate = max(bitcast<f32>(atomicLoad(&ctl.rate_bits)), prm.rate_floor);
    var stable = bitcast<f32>(atomicLoad(&ctl.accdt_bits));
    if (rate > 0.0) {
        stable = min(stable, prm.cfl / rate);
    }
    let rem = ctl.remaining;
    var dt = 0.0;
    if (prm.fixed_dt > 0.0) {
        if (prm.fixed_dt > stable * 1.0000001 && prm.substep == 0u) {
            ctl.err = 1u;
            ctl.stable = stable;
            ctl.running = 0u;
            return;
        }
        let n = max(ceil(prm.fixed_dt / stable), 1.0);
        dt = min(prm.fixed_dt / n, rem);
    } else {
        dt = min(stable, rem);
        // Avoid a sliver of a last step: split the remainder in two.
        if (dt < rem && rem < 1.5 * dt) {
            dt = 0.5 * rem;
        }
    }
    ctl.cfl_last = dt * rate;
    if (rem - dt <= 1e-6 * dt) {
        dt = rem;
        ctl.landed = 1u;
    }
    ctl.stable = stable;
    ctl.dt = dt;
    dts[ctl.taken] = dt;
    ctl.taken += 1u;
    ctl.remaining = rem - dt;
    ctl.elapsed += dt;
    // This step's search radius: 1.25 × the largest h, within [h0, h_max], as the CPU's grid
    // cell (CpuBackend::rebuild_sheet); the grid's cells are 1/reach of it (grid_reach). Which
    // cells the grid holds, the sort decides once the particles have moved (sort.wgsl `grid`).
    let hmax = max(bitcast<f32>(atomicLoad(&ctl.hmax_bits)), prm.h0);
    let radius = clamp(1.25 * hmax, prm.h0, prm.h_max);
    ctl.reach = grid_reach(radius);
    ctl.cell = radius / f32(ctl.reach);
    atomicStore(&ctl.rate_bits, 0u);
    atomicStore(&ctl.accdt_bits, 0x7f7fffffu);
    atomicStore(&ctl.hmax_bits, 0u);
}

// Grid cells per search radius: 2, unless the sheet's typical h (its GRID_QUANTILE, from the
// last density pass's h_hist) is well below the largest, as where thin films or a few spread
// particles set the radius: then cells of about 1.25 × that h / 2, as a sheet of uniform h
// has, up to ctl.max_reach, and never below h0 / 2 (the cell arrays' capacity). A particle's
// search visits fewer candidates in finer cells; the sort pays per cell. Resets h_hist.
const GRID_QUANTILE: f32 = 0.5;
fn grid_reach(radius: f32) -> i32 {
    var total = 0u;
    for (var d = 0u; d < GRID_H_BINS; d++) {
        total += atomicLoad(&ctl.h_hist[d]);
    }
    // From the smallest h up: the least bin top with at least the quantile below it.
    var below = 0u;
    var typical = prm.h_max;
    var found = total == 0u;
    for (var d = GRID_H_BINS; d > 0u; d--) {
        below += atomicLoad(&ctl.h_hist[d - 1u]);
        atomicStore(&ctl.h_hist[d - 1u], 0u);
        if (!found && f32(below) >= GRID_QUANTILE * f32(total)) {
            typical = h_octave_top(d - 1u);
            found = true;
        }
    }
    let finest = i32(floor(2.0 * radius / prm.h0));
    let wanted = i32(floor(2.0 * radius / (1.25 * typical)));
    return clamp(wanted, 2, max(min(ctl.max_reach, finest), 2));
}

// The restraint (integrate::restraint): v / (1 + s) with s = β d ΔH̄ / h_D².
fn restraint(v: vec2<f32>, pos: vec2<f32>, prev: vec2<f32>, depth: f32, h: f32, dt: f32) -> vec3<f32> {
    let step = pos - prev;
    if (dot(step, step) == 0.0 || dt <= 0.0) {
        return vec3<f32>(v, 0.0);
    }
    let hd = prm.restraint_alpha * h;
    let half = 0.5 * hd;
    var dh = 0.0;
    for (var k = 0u; k < 4u; k++) {
        let c = vec2<f32>(select(-half, half, (k & 1u) != 0u), select(-half, half, (k & 2u) != 0u));
        let x = pos + c;
        dh += abs(height_at(x) - height_at(x - step));
    }
    let s = prm.restraint_strength * depth * (0.25 * dh) / (hd * hd);
    let vn = v / (1.0 + s);
    return vec3<f32>(vn, length(v - vn) / dt);
}

// Reflection at one closed edge pair (integrate::domain_edges): (x, v, 1), or z = 0 if the
// particle left through an open edge.
fn reflect_axis(x: f32, v: f32, hi: f32, open_lo: bool, open_hi: bool) -> vec3<f32> {
    let eps = 1e-6 * (prm.width + prm.height);
    if (x < 0.0) {
        if (open_lo) {
            return vec3<f32>(x, v, 0.0);
        }
        return vec3<f32>(min(-x, hi - eps), abs(v), 1.0);
    } else if (x > hi) {
        if (open_hi) {
            return vec3<f32>(x, v, 0.0);
        }
        return vec3<f32>(max(2.0 * hi - x, eps), -abs(v), 1.0);
    }
    return vec3<f32>(x, v, 1.0);
}

fn remove_particle(i: u32) {
    pz[i].z = DEAD;
    atomicAdd(&ctl.removed, 1u);
    let units = u32(round(mr[i].x / prm.mass_unit));
    let old = atomicAdd(&ctl.removed_lo, units);
    if (old > 0xffffffffu - units) {
        atomicAdd(&ctl.removed_hi, 1u);
    }
}

@compute @workgroup_size(64)
fn kick_drift(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (ctl.running == 0u || i >= ctl.n_alive) {
        return;
    }
    let dt = ctl.dt;
    let g = prm.gravity;
    let rw = prm.water_density;
    var p = pv[i].xy;
    var v = pv[i].zw;
    var m = mr[i];
    var z = pz[i];
    if (MERGE && z.z > 1.0e38) {
        // Absorbed by the merge pass this step: the sort drops it.
        return;
    }
    var a = ax[i];
    var air = AIRBORNE && is_air(z.z);
    if (air && z.z <= height_at(p) + m.y / rw) {
        // Falling water reached the surface (measured by the last forces pass): it joins.
        air = false;
        z.z = SHEET;
        z.w = UNSET_LEVEL;
        m.z = prm.h0;
        m.y = m.x / prm.spacing2;
        m.w = 1.0;
    }
    if (air) {
        z.z += z.w * dt - 0.5 * g * dt * dt;
        z.w -= g * dt;
    } else {
        let d = m.y / rw;
        v += 0.5 * dt * a.xy;
        if (FRICTION) {
            v = manning(v, d, manning_at(p), 0.5 * dt);
        }
        if (RESTRAINT) {
            let r = restraint(v, p, z.xy, d, m.z, dt);
            v = r.xy;
            a.z = r.z;
        }
    }
    z.x = p.x;
    z.y = p.y;
    let old = p;
    var np = p + v * dt;
    let rx = reflect_axis(np.x, v.x, prm.width, edge_open(WEST), edge_open(EAST));
    let ry = reflect_axis(np.y, v.y, prm.height, edge_open(SOUTH), edge_open(NORTH));
    np = vec2<f32>(rx.x, ry.x);
    v = vec2<f32>(rx.y, ry.y);
    var gone = rx.z == 0.0 || ry.z == 0.0;
    if (!gone && GEOMETRY) {
        let clearance = GUARD_CLEARANCE * prm.spacing;
        let obst_end = prm.obst_first + prm.obst_count;
        var moved = false;
        // The obstacles in order, each against the position the ones before left (as
        // cpu::integrate::push_out): those listed near it, from the next one on, the list
        // looked up again after each push.
        var next = prm.obst_first;
        var near = shapes_near(np);
        for (var w = near.x; w < near.y; w++) {
            let s = listed_shape(w);
            if (s < next || s >= obst_end || !shape_box_near(s, np, clearance)) {
                continue;
            }
            next = s + 1u;
            let qn = shape_nearest(s, np);
            if (shape_contains(s, np) || distance(qn[0], np) < clearance) {
                np = qn[0] + qn[1] * clearance;
                moved = true;
                let vn = dot(v, qn[1]);
                if (vn < 0.0) {
                    v -= vn * qn[1];
                }
                // The list of its new place, from its start (the loop's w++ makes it near.x).
                near = shapes_near(np);
                w = near.x - 1u;
            }
        }
        // Pushed into another obstacle (or the same one at a narrow notch), or off the domain:
        // back where it was, as at NoData (cpu::integrate::push_out's caller).
        if (moved) {
            var bad = np.x < 0.0 || np.y < 0.0 || np.x > prm.width || np.y > prm.height;
            let here = shapes_near(np);
            for (var w = here.x; w < here.y; w++) {
                let s = listed_shape(w);
                if (s >= prm.obst_first && s < obst_end) {
                    bad = bad || listed_whole(w) || shape_contains(s, np);
                }
            }
            if (bad) {
                np = old;
                v = -v;
            }
        }
    }
    if (!gone && nodata_at(np)) {
        np = old;
        v = -v;
    }
    if (!gone && GEOMETRY) {
        let near = shapes_near(np);
        for (var w = near.x; w < near.y; w++) {
            let s = listed_shape(w);
            if (s >= prm.out_first && s < prm.out_first + prm.out_count) {
                gone = gone || listed_whole(w) || shape_contains(s, np);
            }
        }
    }
    mr[i] = m;
    ax[i] = a;
    if (gone) {
        pv[i] = vec4<f32>(old, v);
        pz[i] = z;
        remove_particle(i);
        return;
    }
    pv[i] = vec4<f32>(np, v);
    pz[i] = z;
}

fn report_bad(i: u32, kind: u32, x: f32, y: f32) {
    if (atomicAdd(&ctl.bad_count, 1u) == 0u) {
        ctl.bad_id = ids[i];
        ctl.bad_kind = kind;
        ctl.bad_x = x;
        ctl.bad_y = y;
        ctl.bad_step = ctl.taken;
    }
}

// The next dt's reductions. Each word only ever moves one way, so a value that a plain load
// shows cannot win needs no atomic: most particles skip it, where an atomic each on one word
// would serialise every core on it.
fn lower(dt_bits: u32) {
    if (dt_bits < atomicLoad(&ctl.accdt_bits)) {
        atomicMin(&ctl.accdt_bits, dt_bits);
    }
}

fn raise(rate_bits: u32) {
    if (rate_bits > atomicLoad(&ctl.rate_bits)) {
        atomicMax(&ctl.rate_bits, rate_bits);
    }
}

@compute @workgroup_size(64)
fn kick(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (ctl.running == 0u || i >= ctl.n_alive) {
        return;
    }
    let dt = ctl.dt;
    let g = prm.gravity;
    let m = mr[i];
    var pvi = pv[i];
    var rate = 0.0;
    if (i < ctl.n_sheet) {
        var v = pvi.zw + 0.5 * dt * ax[i].xy;
        if (FRICTION) {
            v = manning(v, m.y / prm.water_density, manning_at(pvi.xy), 0.5 * dt);
        }
        pvi = vec4<f32>(pvi.xy, v);
        pv[i] = pvi;
        let c = sqrt(g * max(m.y / prm.water_density, 0.0));
        let speed = length(v);
        rate = (c + speed) / m.z;
        if (is_finite(speed) && f_bits(speed) > atomicLoad(&ctl.peak_bits)) {
            atomicMax(&ctl.peak_bits, f_bits(speed));
        }
        let acc = length(ax[i].xy);
        if (acc > 0.0) {
            lower(f_bits(0.25 * sqrt(m.z / acc)));
        }
    } else {
        // Falling particles move at most C·h0 a step, so they meet the surface.
        rate = (length(pvi.zw) + abs(pz[i].w) + sqrt(g * prm.h0)) / prm.h0;
    }
    if (is_finite(rate)) {
        raise(f_bits(rate));
    }
    if (!(is_finite(pvi.x) && is_finite(pvi.y))) {
        report_bad(i, 1u, pvi.x, pvi.y);
    } else if (!(is_finite(pvi.z) && is_finite(pvi.w)) || length(pvi.zw) > 1e4) {
        report_bad(i, 2u, pvi.z, pvi.w);
    } else if (!(is_finite(m.y) && m.y >= 0.0)) {
        report_bad(i, 3u, m.y, 0.0);
    } else if (!is_finite(m.z)) {
        report_bad(i, 4u, m.z, 0.0);
    }
}
