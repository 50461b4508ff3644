// Accelerations (docs/architecture.md §4), the twin of src/cpu/forces.rs: pressure (swe with the grad-h
// factor Ω, the balanced surface gradient with its wall term and still-water form, the pairwise
// one, or the paper's gas law), the bed slope, dissipation
// (paper, artificial, Lax–Friedrichs) and boundary particles. Neighbours across a closed edge
// are mirror images: the pair term is evaluated for the reflected particle i and reflected back.
// For falling water this pass instead measures the sheet depth under it (for joining).

fn gas_p(rho: f32) -> f32 {
    return prm.gas_k * (rho - prm.gas_rho0);
}

fn wave_speed(rho: f32) -> f32 {
    return sqrt(prm.gravity * max(rho / prm.water_density, 0.0));
}

// The cell view for the pair loop, per grid cell: (first slot, the largest h of the
// (2 reach + 1)² block of cells around it as bits, -, -), from the cells' largest h, which are
// final once the density dispatch has ended. A particle's searches, its mirror images' included, visit only cells of its own
// cell's block, so max(h_i, the block's h) bounds max(h_i, h_j) over every candidate j. The
// block's maximum is taken in two passes, along the row and then down the column, through the
// cells' scatter cursors (spent after the sort).
@compute @workgroup_size(64)
fn forces_cell_rows(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    load_grid();
    let nx = i32(sgrid.nx);
    for (var c = linear(gid, nwg); c < ctl.ncells; c += stride(nwg)) {
        let cx = i32(c % sgrid.nx);
        let row = c - u32(cx);
        var most = 0u;
        for (var x = max(cx - sgrid.reach, 0); x <= min(cx + sgrid.reach, nx - 1); x++) {
            most = max(most, atomicLoad(&cells[row + u32(x)]));
        }
        atomicStore(&cells[cursor(c)], most);
    }
}

@compute @workgroup_size(64)
fn forces_cells(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    load_grid();
    let ny = i32(sgrid.ny);
    for (var c = linear(gid, nwg); c < ctl.ncells; c += stride(nwg)) {
        let cx = c % sgrid.nx;
        let cy = i32(c / sgrid.nx);
        var block = 0u;
        for (var y = max(cy - sgrid.reach, 0); y <= min(cy + sgrid.reach, ny - 1); y++) {
            block = max(block, atomicLoad(&cells[cursor(u32(y) * sgrid.nx + cx)]));
        }
        let own = atomicLoad(&cells[c]);
        textureStore(cell_view_out, nb_texel(c), vec4<u32>(cell_start[c], block, own, 0u));
    }
}

// The pair loop's neighbour views of the sheet after the density pass (common.wgsl):
// (x, y, m, h) and (vx, vy, ρ, w), w what the pair term needs of a neighbour: η (the bed under it
// plus its depth, which the loop would otherwise sample from the terrain per pair) for the
// balanced bed, Ω otherwise.
@compute @workgroup_size(64)
fn forces_views(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (ctl.running == 0u || i >= ctl.n_sheet) {
        return;
    }
    let p = pv[i];
    let m = mr[i];
    textureStore(nb_pm_out, nb_texel(i), vec4<f32>(p.xy, m.x, m.z));
    var w = m.w;
    if (PRESSURE == 0u && BED >= 1u) {
        w = height_at(p.xy) + m.y / prm.water_density;
    }
    textureStore(nb_vr_out, nb_texel(i), vec4<f32>(p.zw, m.y, w));
    // The balanced surface gradient weighs each neighbour l by 1 / f_l, f_l = 1 − Σ V_k W at
    // its final h (the density's, bit for bit), and the still-water form reads its lag
    // ℓ_l = η_l − η̂_l and ℓ_l / Ω_l: into the density's view, (ℓ, ℓ / Ω, 1 / f, 0), which the
    // density pass has finished reading (merge.wgsl reads positions from pv, masses from mr).
    var inv_fill = 1.0;
    if (WALLED) {
        inv_fill = 1.0 / max(1.0 - boundary_sums(p.xy, m.z).x, FILL_FLOOR);
    }
    var lag = 0.0;
    if (STILL) {
        // The rest level follows the level over τ (CpuBackend::relax_rest_levels); one not yet
        // set takes the level.
        var level = pz[i].w;
        if (level <= UNSET_LEVEL) {
            level = w;
        } else {
            level += min(ctl.dt * REST_RATE, 1.0) * (w - level);
        }
        pz[i].w = level;
        lag = w - level;
    }
    if (WALLED || STILL) {
        textureStore(nb_pos_out, nb_texel(i), vec4<f32>(lag, lag / m.w, inv_fill, 0.0));
    }
}

// How much of a pair's depth gradient is the momentum-conserving pressure pair
// (momentum_weight in src/cpu/forces.rs): s(m_i/m_j) Δη²/(Δη² + Δb²), s rising log-linearly
// from 0 at a mass ratio of R to 1 at 10 R.
fn momentum_weight(mi: f32, mj: f32, deta: f32, dbed: f32) -> f32 {
    let r = prm.momentum_ratio;
    if (mi <= r * mj && mj <= r * mi) {
        return 0.0;
    }
    let s = min(log2(max(mi / mj, mj / mi) / r) * 0.30103, 1.0);
    let e2 = deta * deta;
    if (e2 == 0.0) {
        return 0.0;
    }
    return s * e2 / (e2 + dbed * dbed);
}

// The balanced bed next to boundary particles (WallTerm in src/cpu/forces.rs).
override WALLED: bool = PRESSURE == 0u && BED == 1u && BOUNDARY;
// The slope and lag above which the still-water form gives way, and the neighbour count below
// which it does (STILL_SLOPE, STILL_LAG and STILL_FEW in src/cpu/forces.rs).
const STILL_SLOPE: f32 = 1e-5;
const STILL_LAG: f32 = 1e-3;
const STILL_FEW: f32 = 3.0;

// The pair loop goes cell by cell where its reach exceeds h_i by more than this factor: there
// cells whose particles' h are all small may be skipped; elsewhere a cell's extra loads cost
// more than they spare.
const BY_CELL: f32 = 1.25;

// The census of one particle's pair loop (COUNT only).
var<private> visited: u32;
var<private> accepted: u32;

@compute @workgroup_size(64)
fn forces(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    load_grid();
    if (ctl.running == 0u || i >= ctl.n_alive) {
        return;
    }
    if (i >= ctl.n_sheet) {
        // Falling water: nothing acts on it but gravity (integrate.wgsl); record the depth of
        // the sheet below it in its density slot (no other thread reads these slots).
        mr[i].y = gather_mass(pv[i].xy).x;
        ax[i] = vec4<f32>(0.0, 0.0, ax[i].zw);
        return;
    }
    let pi = pv[i].xy;
    let vi = pv[i].zw;
    let mi = mr[i].x;
    let ri = mr[i].y;
    let hi = mr[i].z;
    let oi = mr[i].w;
    let g = prm.gravity;
    let rw = prm.water_density;
    let ci = wave_speed(ri);
    let bed_i = bed_sample(pi);
    let eta_i = bed_i.x + ri / rw;
    var a = vec2<f32>(0.0, 0.0);
    // The wall term's sums (WallTerm in src/cpu/forces.rs), for a particle whose kernel reaches
    // a boundary particle: (Σ V W (η_l − η_i), Σ V W d_l, Σ V W), Σ V W (x_l − x_i),
    // Σ V (η_l − η_i) ∇W, Σ V |∇W| r, Σ V ∇W / f_l and Σ m ∇W; the still-water form's, for the
    // others: Σ V W, Σ V W ℓ_l², Σ V (η_l − η_i) ∇W, Σ V |∇W| r, Σ m ∇W, Σ V ℓ_l ∇W(h_l) / (f_l Ω_l)
    // and Σ V (η_l − η_i) ∇W / f_l.
    var inv_fill_i = 1.0;
    var lag_i = 0.0;
    if (WALLED || STILL) {
        let view = textureLoad(nb_pos, nb_texel(i), 0);
        inv_fill_i = select(1.0, view.z, WALLED);
        lag_i = view.x;
    }
    let walled = inv_fill_i > 1.0;
    // Away from walls, the still-water form (still_water in src/cpu/forces.rs).
    let still = STILL && !walled;
    var level = vec3<f32>(0.0);
    var offset = vec2<f32>(0.0);
    var gradient = vec2<f32>(0.0);
    var spread = 0.0;
    var volumes = vec2<f32>(0.0);
    var mass = vec2<f32>(0.0);
    var exact = vec2<f32>(0.0);
    var pressure = vec2<f32>(0.0);
    var lag = 0.0;
    var count = 0.0;
    // Across a closed edge the pair term is computed for particle i reflected (row.q, row.s vi)
    // and reflected back (row.s ·).
    // A pair interacts within max(h_i, h_j): within this step's largest h (the density pass
    // has just reduced it) and within the largest h of the cells the search visits (its
    // cell's block, forces_cells). Only pairs at r ≥ max(h_i, h_j) are left out, so the sums
    // are those of the full search, bit for bit.
    let block = bitcast<f32>(textureLoad(cell_view, nb_texel(cell_index(pi)), 0).y);
    let reach = min(max(hi, block), bitcast<f32>(atomicLoad(&ctl.hmax_bits)));
    let by_cell = reach > BY_CELL * hi;
    for (var k = 0u; k < search_rows(pi, reach); k++) {
        let row = search_row_within(pi, k, reach);
        let vq = row.s * vi;
        var b = vec2<f32>(0.0, 0.0);
        var row_offset = vec2<f32>(0.0);
        var row_gradient = vec2<f32>(0.0);
        var row_volumes = vec2<f32>(0.0);
        var row_mass = vec2<f32>(0.0);
        var row_exact = vec2<f32>(0.0);
        var row_pressure = vec2<f32>(0.0);
        // The row's span at once, or cell by cell where the block's largest h is well over
        // h_i: then a cell is skipped where the disc of max(h_i, its own largest h) misses
        // it, for its candidates all lie at r ≥ max(h_i, h_j).
        var c = row.cells.x;
        var c_end = min(c + 1u, row.cells.y);
        var here = vec4<u32>(0u);
        if (by_cell) {
            c_end = row.cells.y;
            here = textureLoad(cell_view, nb_texel(c), 0);
        }
        for (; c < c_end; c++) {
            var first = row.span.x;
            var end = row.span.y;
            if (by_cell) {
                let next = textureLoad(cell_view, nb_texel(c + 1u), 0);
                first = here.x;
                end = next.x;
                let own = bitcast<f32>(here.z);
                here = next;
                let cx = i32(c) - row.cy * i32(sgrid.nx);
                if (max(hi, own) < reach && !cell_meets(row.q, cx, row.cy, inflated(max(hi, own)))) {
                    continue;
                }
            }
            if (COUNT) {
                visited += end - first;
            }
            for (var j = first; j < end; j++) {
                if (row.image == 0u && j == i) {
                    continue;
                }
                // The views of j (forces_views): (x, y, m, h), then (vx, vy, ρ, η or Ω).
                let pm = textureLoad(nb_pm, nb_texel(j), 0);
                let pj = pm.xy;
                let x = row.q - pj;
                let r = length(x);
                let hj = pm.w;
                if (r >= max(hi, hj) || r <= 0.0) {
                    continue;
                }
                if (COUNT) {
                    accepted += 1u;
                }
                let vr = textureLoad(nb_vr, nb_texel(j), 0);
                let mj = pm.z;
                let rj = vr.z;
                let gi = grad_factor(r, hi) * x;
                let gj = grad_factor(r, hj) * x;
                if (PRESSURE == 1u) {
                    b -= mj * (gas_p(ri) + gas_p(rj)) / (2.0 * rj * ri) * gi;
                } else if (BED >= 1u) {
                    // A mirror image carries its source's bed and fill (the CPU's ghost particle):
                    // η_j and 1/f_j are forces_views', at j's own position. Away from walls
                    // 1/f_j = 1 and the term is the pairwise form's, bit for bit.
                    var inv_fill = 1.0;
                    var lag_j = vec2<f32>(0.0);
                    if (WALLED || STILL) {
                        let view = textureLoad(nb_pos, nb_texel(j), 0);
                        inv_fill = select(1.0, view.z, WALLED);
                        lag_j = view.xy;
                    }
                    let deta = vr.w - eta_i;
                    b -= g * (mj / rj) * inv_fill * deta * gi;
                    // Between particles of very unequal mass the depth part of that difference has
                    // no reaction: blend in the momentum-conserving pressure pair.
                    if (MOMENTUM) {
                        let lam = momentum_weight(mi, mj, deta, deta - (rj - ri) / rw);
                        if (lam > 0.0) {
                            let depth_part = -g * (mj / rj) * inv_fill * (rj - ri) / rw * gi;
                            let conserving = -g / (2.0 * rw) * mj * (gi + gj);
                            b += lam * (conserving - depth_part);
                        }
                    }
                    if (walled && r < hi) {
                        let v = mj / rj;
                        let vw = v * kernel_w(r, hi);
                        level += vec3<f32>(vw * deta, vw * rj / rw, vw);
                        row_offset -= vw * x;
                        row_gradient += v * deta * gi;
                        spread += v * abs(dot(gi, x));
                        row_volumes += v * inv_fill * gi;
                        row_mass += mj * gi;
                    }
                    if (still) {
                        let v = mj / rj;
                        row_exact += v * inv_fill * lag_j.y * gj;
                        row_pressure += v * inv_fill * deta * gi;
                        if (r < hi) {
                            let vw = v * kernel_w(r, hi);
                            level.z += vw;
                            lag += vw * lag_j.x * lag_j.x;
                            count += 1.0;
                            row_gradient += v * deta * gi;
                            spread += v * abs(dot(gi, x));
                            row_mass += mj * gi;
                        }
                    }
                } else {
                    b -= g / (2.0 * rw) * mj * (gi / oi + gj / vr.w);
                }
                if (VISCOSITY != 0u) {
                    let vij = vq - vr.xy;
                    let vx = dot(vij, x);
                    if (VISCOSITY == 1u) {
                        b -= prm.mu / ri * mj / rj * vij * visc_laplacian(r, hi);
                    } else if (vx < 0.0) {
                        let hb = 0.5 * (hi + hj);
                        let cb = 0.5 * (ci + wave_speed(rj));
                        let rb = 0.5 * (ri + rj);
                        var pij = 0.0;
                        if (VISCOSITY == 2u) {
                            let mu = hb * vx / (r * r + 0.01 * hb * hb);
                            pij = (prm.beta_visc * mu - prm.alpha_visc * cb) * mu / rb;
                        } else {
                            pij = -prm.alpha_visc * cb * vx / r / rb;
                        }
                        b -= mj * pij * 0.5 * (gi + gj);
                    }
                }
            }
        }
        a += row.s * b;
        if (WALLED || STILL) {
            offset += row.s * row_offset;
            gradient += row.s * row_gradient;
            volumes += row.s * row_volumes;
            mass += row.s * row_mass;
            exact += row.s * row_exact;
            pressure += row.s * row_pressure;
        }
    }
    if (WALLED && walled && level.z > 0.0 && spread >= 0.5) {
        // g δ (Σ V ∇W / f_l + ∂η_i/∂x_i / d_w): δ the neighbours' Shepard level taken back to
        // x_i along the surface gradient (normalised by the part of the kernel that holds water,
        // by no less than half; no wall term below a quarter), the self weight floored at
        // max(d_i, d̄_i, h_i |∇H|).
        let slope_s = gradient / max(0.5 * spread, 0.5);
        let delta = (level.x - dot(slope_s, offset)) / level.z;
        let slope = bed_i.yz;
        let d_w = max(max(ri / rw, level.y / level.z), hi * length(slope));
        // Where the fill is floored, ρ_i no longer follows the wall.
        var walls = vec2<f32>(0.0);
        if (inv_fill_i < 1.0 / FILL_FLOOR) {
            walls = wall_gradient(pi, hi);
        }
        let own = (mass + ri * walls) * inv_fill_i / (rw * oi) + slope;
        a += g * delta * (volumes + own / d_w);
    }
    if (still && level.z > 0.0 && spread >= 0.5) {
        let b = length(bed_i.yz);
        if (b > 0.0) {
            let s = length(gradient / max(0.5 * spread, 0.5));
            let q = 10.0 * s / b;
            let q2 = q * q;
            let t = clamp((spread - 0.5) / 0.5, 0.0, 1.0);
            let n = clamp((count - STILL_FEW) / STILL_FEW, 0.0, 1.0);
            let lag2 = lag_i * lag_i + lag / level.z;
            let sg = s / STILL_SLOPE;
            let weight = t * t * (3.0 - 2.0 * t) * n * n * (3.0 - 2.0 * n)
                / ((1.0 + q2 * q2) * (1.0 + sg * sg) * (1.0 + lag2 / (STILL_LAG * STILL_LAG)));
            let own = mass / (rw * oi) + bed_i.yz;
            let form = -g * exact - g * lag_i * own / (ri / rw);
            a += weight * (form + g * pressure);
        }
    }
    ax[i] = vec4<f32>(a, ax[i].zw);
    if (COUNT) {
        atomicAdd(&ctl.census[3], visited);
        atomicAdd(&ctl.census[4], accepted);
    }
}

// Σ V_k ∇W(x − x_k, h) over boundary particles: the wall's part of ∂ρ_i/∂x_i.
fn wall_gradient(x: vec2<f32>, h: f32) -> vec2<f32> {
    var s = vec2<f32>(0.0);
    let rr = inflated(h);
    for (var dy = -1; dy <= 1; dy++) {
        let span = bnd_span(x, dy, h);
        for (var k = span.x; k < span.y; k++) {
            let next = bnd_next(k, span, x, rr);
            if (next != k) {
                k = next - 1u;
                continue;
            }
            let bp = bnd(k);
            let d = x - bp.xy;
            s += bp.z * grad_factor(length(d), h) * d;
        }
    }
    return s;
}

// Boundary particles and the bed slope, after the pair sums (the same order of additions as
// one loop: pairs, walls, slope), in an entry point of their own so that neither binds more
// than 8 storage buffers.
@compute @workgroup_size(64)
fn forces_walls(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (ctl.running == 0u || i >= ctl.n_sheet) {
        return;
    }
    // me = (x, y, vx, vy), mi = (m, ρ, h, Ω) of particle i.
    let me = pv[i];
    let mi = mr[i];
    var a = ax[i].xy;
    if (BOUNDARY) {
        let rr = inflated(mi.z);
        for (var dy = -1; dy <= 1; dy++) {
            let span = bnd_span(me.xy, dy, mi.z);
            for (var k = span.x; k < span.y; k++) {
                let next = bnd_next(k, span, me.xy, rr);
                if (next != k) {
                    k = next - 1u;
                    continue;
                }
                if (COUNT) {
                    bnd_visited += 1u;
                }
                let bp = bnd(k);
                let x = me.xy - bp.xy;
                let r = length(x);
                if (r >= mi.z || r <= 0.0) {
                    continue;
                }
                if (COUNT) {
                    bnd_accepted += 1u;
                }
                let gi = grad_factor(r, mi.z) * x;
                let v = bp.z;
                if (PRESSURE == 1u) {
                    a -= prm.gas_rho0 * v * gas_p(mi.y) / (mi.y * mi.y) * gi;
                } else if (BED == 0u) {
                    // Mirror of particle i itself: mass ρ_i V_k, density ρ_i. In the
                    // surface-gradient forms the mirror's η is η_i and its term is zero.
                    a -= prm.gravity / prm.water_density * mi.y * v * gi / mi.w;
                }
                let vx = dot(me.zw, x);
                if (VISCOSITY >= 2u && vx < 0.0) {
                    let mu = mi.z * vx / (r * r + 0.01 * mi.z * mi.z);
                    var pib = -prm.alpha_visc * wave_speed(mi.y) * mu / mi.y;
                    if (VISCOSITY == 2u) {
                        pib += prm.beta_visc * mu * mu / mi.y;
                    }
                    a -= mi.y * v * pib * gi;
                }
            }
        }
    }
    if (BED == 0u || PRESSURE == 1u) {
        a -= prm.gravity * bed_sample(me.xy).yz;
    }
    ax[i] = vec4<f32>(a, ax[i].zw);
    if (COUNT) {
        count_boundary(8u);
    }
}
