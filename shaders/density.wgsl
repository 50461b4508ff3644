// Density and smoothing length (paper eqs 4, 10, 16; docs/architecture.md §4), the twin of
// src/cpu/density.rs: ρ_i = Σ_j m_j W(x_ij, h_i) over the sheet and its mirror images, with
// boundary particles as in the CPU backend (ρ = Σ m W / (1 − Σ V W) for swe, + ρ0 Σ V W for gas);
// h fixed, from eq 10, or solved with ρ by Newton's method. Falling water is skipped here.
// Neighbours are read from the sort's neighbour view nb_pos (common.wgsl).

// The census of one particle's solve (COUNT only): evaluations of ρ(h), candidates examined
// and accepted over them, and candidates read from the neighbour view.
var<private> evaluations: u32;
var<private> visited: u32;
var<private> accepted: u32;
var<private> read: u32;

// The neighbours of a point without mirror images within `near_reach` (0 before the first
// search), as (r, m_j) in the order of the search, found once and reused by every evaluation
// whose h is within that reach: the sums over r < h of the list are those of the search, in
// the same order, bit for bit, and an evaluation streams a short list instead of gathering
// each candidate's position again. A point with more than NEAR_MAX of them searches each time.
const NEAR_MAX: u32 = 64u;
var<private> near: array<vec2<f32>, NEAR_MAX>;
var<private> near_count: u32;
var<private> near_reach: f32;

// `sum` plus (m_j W, m_j ∂W/∂h) of each slot of one row span in turn, at q for support h (one
// running sum over the rows, so the additions keep their order).
fn span_sums(sum: vec2<f32>, q: vec2<f32>, span: vec2<u32>, h: f32, sup: Support) -> vec2<f32> {
    var s = sum;
    if (COUNT) {
        visited += span.y - span.x;
        read += span.y - span.x;
    }
    for (var j = span.x; j < span.y; j++) {
        let c = textureLoad(nb_pos, nb_texel(j), 0);
        let r = distance(q, c.xy);
        if (r < h) {
            s += c.z * w_dwdh(r, sup);
            if (COUNT) {
                accepted += 1u;
            }
        }
    }
    return s;
}

// (Σ m_j W, Σ m_j ∂W/∂h, Σ V_k W, Σ V_k ∂W/∂h) at x for support h.
fn sums(x: vec2<f32>, h: f32) -> vec4<f32> {
    var s = vec2<f32>(0.0);
    let sup = support(h);
    let listed = image_set(x) == 9u;
    if (listed && !(h <= near_reach)) {
        // A little over h, so that a converged Newton step's h is within it.
        near_reach = min(h * (1.0 + 2.0 * prm.newton_tol), radius());
        near_count = 0u;
        for (var k = 0u; k < rows_within(near_reach); k++) {
            let span = search_row_within(x, k, near_reach).span;
            if (COUNT) {
                read += span.y - span.x;
            }
            for (var j = span.x; j < span.y; j++) {
                let c = textureLoad(nb_pos, nb_texel(j), 0);
                let r = distance(x, c.xy);
                if (r < near_reach) {
                    if (near_count < NEAR_MAX) {
                        near[near_count] = vec2<f32>(r, c.z);
                    }
                    near_count += 1u;
                }
            }
        }
    }
    if (listed && near_count <= NEAR_MAX) {
        for (var n = 0u; n < near_count; n++) {
            let c = near[n];
            if (COUNT) {
                visited += 1u;
            }
            if (c.x < h) {
                s += c.y * w_dwdh(c.x, sup);
                if (COUNT) {
                    accepted += 1u;
                }
            }
        }
    } else {
        for (var k = 0u; k < search_rows(x, h); k++) {
            let row = search_row_within(x, k, h);
            s = span_sums(s, row.q, row.span, h, sup);
        }
    }
    if (BOUNDARY) {
        return vec4<f32>(s, boundary_sums(x, h));
    }
    return vec4<f32>(s, 0.0, 0.0);
}

// ρ(h) and ∂ρ/∂h, boundaries included.
fn rho_of_h(x: vec2<f32>, h: f32) -> vec2<f32> {
    if (COUNT) {
        evaluations += 1u;
    }
    let s = sums(x, h);
    if (!BOUNDARY) {
        return s.xy;
    }
    if (PRESSURE == 1u) {
        return vec2<f32>(s.x + prm.gas_rho0 * s.z, s.y + prm.gas_rho0 * s.w);
    }
    let den = max(1.0 - s.z, FILL_FLOOR);
    let rho = s.x / den;
    var drho = s.y / den;
    if (1.0 - s.z > FILL_FLOOR) {
        drho = (s.y * den + s.x * s.w) / (den * den);
    }
    return vec2<f32>(rho, drho);
}

// The workgroup's count of its particles' h by quarter-octave, added to Control.h_hist once
// per bin and workgroup (an atomic per particle on a few shared words would serialise the cores).
var<workgroup> group_hist: array<atomic<u32>, GRID_H_BINS>;

@compute @workgroup_size(64)
fn density(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let i = linear(gid, nwg);
    load_grid();
    if (lane < GRID_H_BINS) {
        atomicStore(&group_hist[lane], 0u);
    }
    workgroupBarrier();
    if (ctl.running != 0u && i < ctl.n_sheet) {
        let hf = solve(i);
        atomicAdd(&group_hist[h_octaves(hf)], 1u);
        let h = bitcast<u32>(hf);
        // The sheet's largest h: only a particle that a plain load shows may raise it takes the
        // atomic (one per particle on one word would serialise every core on it).
        if (h > atomicLoad(&ctl.hmax_bits)) {
            atomicMax(&ctl.hmax_bits, h);
        }
        // The cell's largest h bounds its particles' supports for the forces pass.
        atomicMax(&cells[cell_index(pv[i].xy)], h);
        if (COUNT) {
            atomicAdd(&ctl.census[0], evaluations);
            atomicAdd(&ctl.census[1], visited);
            atomicAdd(&ctl.census[2], accepted);
            atomicAdd(&ctl.census[5], read);
            count_boundary(6u);
        }
    }
    workgroupBarrier();
    if (lane < GRID_H_BINS) {
        let count = atomicLoad(&group_hist[lane]);
        if (count > 0u) {
            atomicAdd(&ctl.h_hist[lane], count);
        }
    }
}

// ρ, h and Ω of sheet particle i, stored in mr; returns h.
fn solve(i: u32) -> f32 {
    let x = pv[i].xy;
    near_reach = 0.0;
    let m = mr[i].x;
    // h = h0 (ρ0/ρ)^½ with ρ0 = m/A, A the rest area kept in ax.w (Particles::area).
    let h0_rho0 = prm.h0 * prm.h0 * m / ax[i].w;
    let h_lo = prm.h_min;
    let h_hi = min(prm.h_max, radius());
    var h = min(prm.h0, radius());
    var omega = 1.0;
    var rd = vec2<f32>(0.0);
    if (SMOOTHING == 0u) {
        rd = rho_of_h(x, h);
    } else if (SMOOTHING == 1u) {
        h = clamp(sqrt(h0_rho0 / max(mr[i].y, 1e-12)), h_lo, h_hi);
        rd = rho_of_h(x, h);
    } else {
        h = clamp(mr[i].z, h_lo, h_hi);
        rd = rho_of_h(x, h);
        for (var it = 0u; it < max(prm.newton_iters, 1u); it++) {
            let target_rho = h0_rho0 / (h * h);
            let f = rd.x - target_rho;
            let df = rd.y + 2.0 * target_rho / h;
            var hn = h;
            if (abs(df) > 0.0) {
                hn = h - f / df;
            }
            hn = clamp(clamp(hn, 0.5 * h, 1.5 * h), h_lo, h_hi);
            let done = abs((hn - h) / h) < prm.newton_tol;
            h = hn;
            rd = rho_of_h(x, h);
            if (done) {
                break;
            }
        }
        let clamped = h <= h_lo * (1.0 + 1e-6) || h >= h_hi * (1.0 - 1e-6);
        if (!clamped) {
            omega = max(1.0 + h / (2.0 * rd.x) * rd.y, 0.1);
        }
    }
    // Component stores: neighbours read only .x (mass) of this element concurrently.
    mr[i].y = rd.x;
    mr[i].z = h;
    mr[i].w = omega;
    return h;
}
