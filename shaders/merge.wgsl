// Absorption of overrun particles (docs/architecture.md §4.13), the twin of src/cpu/merge.rs. At
// the start of a step, on the grid and views the last sort left (positions have not moved since):
//   merge_pick: each light sheet particle i (m_i ≤ MERGE_LIGHT) finds the nearest j with
//     m_j ≥ K m_i, r_ij < h_j / 2, closing faster than i's wave speed at its rest depth, that is
//     not overrun itself; order[i] is j's slot or NONE (the sort rewrites `order` later in the
//     step, so it is free until then);
//   merge_absorb: each particle that some i picked takes their mass, momentum and centre of
//     mass; each absorbed i becomes DEAD, which kick_drift skips and the sort drops.
// Only built for a scene whose particles' masses span more than K (prm.merge_ratio).

const NONE: u32 = 0xffffffffu;

// Light sheet particle i as the candidates see it: position, mass, rest wave speed, velocity.
struct Light {
    x: vec2<f32>,
    m: f32,
    c: f32,
    v: vec2<f32>,
}

// Positions and masses are read from pv and mr: forces_views has put the balanced bed's
// fills and lags into the density's neighbour view (forces.wgsl).
fn light(i: u32) -> Light {
    let p = pv[i];
    let m = mr[i].x;
    let c = sqrt(prm.gravity * m / (prm.water_density * ax[i].w));
    return Light(p.xy, m, c, p.zw);
}

// r_ij if particle j overruns the light particle (heavier by K, within half its support,
// closing faster than the light one's wave speed), else -1.
fn overrun_by(l: Light, i: u32, j: u32) -> f32 {
    if (j == i || mr[j].x < prm.merge_ratio * l.m) {
        return -1.0;
    }
    let x = l.x - pv[j].xy;
    let r = length(x);
    if (r >= 0.5 * mr[j].z || r <= 0.0 || dot(l.v - pv[j].zw, x) / r > -l.c) {
        return -1.0;
    }
    return r;
}

// Whether some particle overruns sheet particle i. Mirror images are not particles to merge
// with: only image 0's rows are searched, here and below.
fn is_overrun(i: u32) -> bool {
    if (mr[i].x > MERGE_LIGHT) {
        return false;
    }
    let l = light(i);
    for (var k = 0u; k < max_rows(); k++) {
        let row = search_row(l.x, k);
        for (var j = row.span.x; j < row.span.y; j++) {
            if (overrun_by(l, i, j) >= 0.0) {
                return true;
            }
        }
    }
    return false;
}

// The nearest particle that overruns i and is not overrun itself, or NONE.
fn absorber(i: u32) -> u32 {
    let l = light(i);
    var best = NONE;
    var best_r = 3.0e38;
    for (var k = 0u; k < max_rows(); k++) {
        let row = search_row(l.x, k);
        for (var j = row.span.x; j < row.span.y; j++) {
            let r = overrun_by(l, i, j);
            if (r >= 0.0 && r < best_r && !is_overrun(j)) {
                best = j;
                best_r = r;
            }
        }
    }
    return best;
}

@compute @workgroup_size(64)
fn merge_pick(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    load_grid();
    if (ctl.running == 0u || i >= ctl.n_sheet) {
        return;
    }
    var t = NONE;
    if (is_overrun(i)) {
        t = absorber(i);
    }
    order[i] = t;
    if (t != NONE) {
        atomicAdd(&ctl.merged, 1u);
    }
}

@compute @workgroup_size(64)
fn merge_absorb(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    load_grid();
    // ctl.merged (this step's picks, reset by step_begin) is the same word for every invocation.
    if (ctl.running == 0u || i >= ctl.n_sheet || atomicLoad(&ctl.merged) == 0u) {
        return;
    }
    if (order[i] != NONE) {
        // Its absorber reads its mass, position and velocity in this pass; those stay.
        pz[i].z = DEAD;
        atomicAdd(&ctl.merged_total, 1u);
        return;
    }
    let me = pv[i];
    var dm = 0.0;
    var dx = vec2<f32>(0.0);
    var dp = vec2<f32>(0.0);
    for (var k = 0u; k < max_rows(); k++) {
        let row = search_row(me.xy, k);
        for (var j = row.span.x; j < row.span.y; j++) {
            if (order[j] == i) {
                let mj = mr[j].x;
                dm += mj;
                dx += mj * (pv[j].xy - me.xy);
                dp += mj * pv[j].zw;
            }
        }
    }
    if (dm > 0.0) {
        let mi = mr[i].x;
        let m = mi + dm;
        let p = pv[i];
        pv[i] = vec4<f32>(p.xy + dx / m, (mi * p.zw + dp) / m);
        mr[i].x = m;
    }
}
