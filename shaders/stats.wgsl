// Frame statistics (docs/architecture.md §8), the twin of CpuBackend::stats, reduced on the GPU so that only
// one record of 16 numbers and a speed histogram cross to the host:
//   stats_partial: one record per workgroup of 64 particles (tree reduction in shared memory);
//   stats_histogram: the wet speeds into a log histogram (for the p99);
//   stats_final: one workgroup folds the records into partials[FINAL..].
// Record: 0 NaN count, 1 sheet count, 2 falling count, 3 energy, 4 max speed, 5 wet count,
// 6 Σ(ρ − ρ_ref), 7 Σ(ρ − ρ_ref)², 8 Σ restraint, 9 max restraint, 10 min ρ/ρ0, 11 max ρ/ρ0,
// 12 min neighbours, 13 max neighbours, 14 Σ neighbours, 15 Σ mass. ρ_ref (slot 0's density)
// keeps the variance free of cancellation. Wet speeds go into a log histogram for the p99.

const NQ: u32 = 16u;
const HIST_BINS: u32 = 4096u;
// log2 of the lowest binned speed, and bins per octave (2^(1/128): 0.5 % wide).
const HIST_LO: f32 = -20.0;
const HIST_PER_OCTAVE: f32 = 128.0;
var<workgroup> red: array<array<f32, 16>, 64>;

fn is_min(q: u32) -> bool {
    return q == 10u || q == 12u;
}

fn is_max(q: u32) -> bool {
    return q == 4u || q == 9u || q == 11u || q == 13u;
}

fn combine(q: u32, a: f32, b: f32) -> f32 {
    if (is_min(q)) {
        return min(a, b);
    }
    if (is_max(q)) {
        return max(a, b);
    }
    return a + b;
}

fn identity(q: u32) -> f32 {
    if (is_min(q)) {
        return 3.0e38;
    }
    return 0.0;
}

fn neighbour_count(x: vec2<f32>, h: f32) -> u32 {
    var n = 0u;
    for (var k = 0u; k < search_rows(x, h); k++) {
        let row = search_row_within(x, k, h);
        for (var j = row.span.x; j < row.span.y; j++) {
            let r = distance(row.q, pv[j].xy);
            if (r < h && r > 0.0) {
                n += 1u;
            }
        }
    }
    return n;
}

fn tree_reduce(t: u32) {
    for (var w = 32u; w > 0u; w = w / 2u) {
        workgroupBarrier();
        if (t < w) {
            for (var q = 0u; q < NQ; q++) {
                red[t][q] = combine(q, red[t][q], red[t + w][q]);
            }
        }
    }
    workgroupBarrier();
}

@compute @workgroup_size(64)
fn stats_partial(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let i = linear(gid, nwg);
    load_grid();
    let t = lid.x;
    for (var q = 0u; q < NQ; q++) {
        red[t][q] = identity(q);
    }
    if (i < ctl.n_alive) {
        let p = pv[i];
        let m = mr[i];
        let z = pz[i];
        let rw = prm.water_density;
        let g = prm.gravity;
        let bad = !(is_finite(p.x) && is_finite(p.y) && is_finite(p.z) && is_finite(p.w) && is_finite(m.y));
        red[t][0] = select(0.0, 1.0, bad);
        red[t][15] = m.x;
        let v2 = dot(p.zw, p.zw);
        if (i >= ctl.n_sheet) {
            red[t][2] = 1.0;
            red[t][3] = m.x * (0.5 * (v2 + z.w * z.w) + g * z.z);
        } else {
            red[t][1] = 1.0;
            let d = m.y / rw;
            red[t][3] = m.x * (0.5 * v2 + g * (height_at(p.xy) + 0.5 * d));
            let speed = sqrt(v2);
            red[t][4] = speed;
            let nb = f32(neighbour_count(p.xy, m.z));
            red[t][12] = nb;
            red[t][13] = nb;
            red[t][14] = nb;
            if (m.y > prm.wet_depth * rw) {
                let dr = m.y - mr[0].y;
                red[t][5] = 1.0;
                red[t][6] = dr;
                red[t][7] = dr * dr;
                red[t][8] = ax[i].z;
                red[t][9] = ax[i].z;
                let r0 = m.x / ax[i].w;
                red[t][10] = m.y / r0;
                red[t][11] = m.y / r0;
            }
        }
    }
    tree_reduce(t);
    if (t == 0u) {
        let w = wid.x + wid.y * nwg.x;
        for (var q = 0u; q < NQ; q++) {
            partials[w * NQ + q] = red[0][q];
        }
    }
}

// The wet-speed histogram, a pass of its own so that stats_partial binds at most 8 storage
// buffers (WebGPU's default per stage).
@compute @workgroup_size(64)
fn stats_histogram(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= ctl.n_sheet) {
        return;
    }
    let p = pv[i];
    if (mr[i].y > prm.wet_depth * prm.water_density) {
        let speed = sqrt(dot(p.zw, p.zw));
        var bin = 0u;
        if (speed > 0.0) {
            bin = u32(clamp((log2(speed) - HIST_LO) * HIST_PER_OCTAVE + 1.0, 0.0, f32(HIST_BINS - 1u)));
        }
        atomicAdd(&hist[bin], 1u);
    }
}

// Folds `n_partials` records (prm.n_items) into the final record,
// stored after them.
@compute @workgroup_size(64)
fn stats_final(@builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    let n = prm.n_items;
    for (var q = 0u; q < NQ; q++) {
        red[t][q] = identity(q);
    }
    for (var w = t; w < n; w += 64u) {
        for (var q = 0u; q < NQ; q++) {
            red[t][q] = combine(q, red[t][q], partials[w * NQ + q]);
        }
    }
    tree_reduce(t);
    if (t == 0u) {
        for (var q = 0u; q < NQ; q++) {
            partials[n * NQ + q] = red[0][q];
        }
    }
}
