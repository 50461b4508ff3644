// Accelerations (DESIGN §4): pressure (swe with the grad-h factor Ω, balanced surface gradient,
// or the paper's gas law), the bed slope from the bilinear heightfield, and dissipation (paper,
// artificial, Lax–Friedrichs). Twin of src/cpu/forces.rs (boundary particles not yet here).

struct Params {
    n: u32,
    nx: u32,
    ny: u32,
    // 0 paper (spiky gradient), 1 Wendland
    kernel: u32,
    origin: vec2<f32>,
    cell: f32,
    gravity: f32,
    water_density: f32,
    alpha: f32,
    mu: f32,
    gas_k: f32,
    gas_rho0: f32,
    // 0 swe, 1 gas
    pressure: u32,
    // 0 analytic, 1 balanced
    bed: u32,
    // 0 none, 1 paper, 2 artificial, 3 lax_friedrichs
    viscosity: u32,
    tnx: u32,
    tny: u32,
    tdx: f32,
    tdy: f32,
}

@group(0) @binding(0) var<uniform> prm: Params;
// (x, y, vx, vy) and (m, ρ, h, Ω) per sheet particle, real ones first.
@group(0) @binding(1) var<storage, read> pv: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> mrho: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> cell_start: array<u32>;
@group(0) @binding(4) var<storage, read> cell_items: array<u32>;
@group(0) @binding(5) var<storage, read> terrain: array<f32>;
@group(0) @binding(6) var<storage, read_write> acc_out: array<vec2<f32>>;

const PI: f32 = 3.14159265358979;

// ∇W(x_ij) = grad_factor(r, h) · x_ij.
fn grad_factor(r: f32, h: f32) -> f32 {
    if (r >= h || r <= 0.0) {
        return 0.0;
    }
    if (prm.kernel == 0u) {
        let a = h - r;
        return -30.0 / (PI * h * h * h * h * h) * a * a / r;
    }
    let q = r / h;
    let a = 1.0 - q;
    return -140.0 / (PI * h * h * h * h) * a * a * a;
}

fn visc_laplacian(r: f32, h: f32) -> f32 {
    if (r >= h) {
        return 0.0;
    }
    return 40.0 / (PI * h * h * h * h * h) * (h - r);
}

fn z_at(i: u32, j: u32) -> f32 {
    return terrain[j * prm.tnx + i];
}

// Bilinear height and gradient, clamped at the edge nodes (as Heightfield::sample).
fn bed_sample(p: vec2<f32>) -> vec3<f32> {
    let ux = p.x / prm.tdx - 0.5;
    let uy = p.y / prm.tdy - 0.5;
    let fx = clamp(ux, 0.0, f32(prm.tnx - 1u));
    let fy = clamp(uy, 0.0, f32(prm.tny - 1u));
    let i0 = min(u32(fx), max(prm.tnx, 2u) - 2u);
    let j0 = min(u32(fy), max(prm.tny, 2u) - 2u);
    let i1 = min(i0 + 1u, prm.tnx - 1u);
    let j1 = min(j0 + 1u, prm.tny - 1u);
    let tx = fx - f32(i0);
    let ty = fy - f32(j0);
    let z00 = z_at(i0, j0);
    let z10 = z_at(i1, j0);
    let z01 = z_at(i0, j1);
    let z11 = z_at(i1, j1);
    let hgt = z00 * (1.0 - tx) * (1.0 - ty) + z10 * tx * (1.0 - ty) + z01 * (1.0 - tx) * ty + z11 * tx * ty;
    var gx = 0.0;
    var gy = 0.0;
    if (ux > 0.0 && ux < f32(prm.tnx - 1u) && i1 != i0) {
        gx = ((z10 - z00) * (1.0 - ty) + (z11 - z01) * ty) / prm.tdx;
    }
    if (uy > 0.0 && uy < f32(prm.tny - 1u) && j1 != j0) {
        gy = ((z01 - z00) * (1.0 - tx) + (z11 - z10) * tx) / prm.tdy;
    }
    return vec3<f32>(hgt, gx, gy);
}

fn gas_p(rho: f32) -> f32 {
    return prm.gas_k * (rho - prm.gas_rho0);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= prm.n) {
        return;
    }
    let pi = pv[i].xy;
    let vi = pv[i].zw;
    let ri = mrho[i].y;
    let hi = mrho[i].z;
    let oi = mrho[i].w;
    let g = prm.gravity;
    let rw = prm.water_density;
    let ci = sqrt(g * max(ri / rw, 0.0));
    let bed_i = bed_sample(pi);
    let eta_i = bed_i.x + ri / rw;
    var a = vec2<f32>(0.0, 0.0);
    let c = vec2<i32>(floor((pi - prm.origin) / prm.cell));
    let cx = clamp(c.x, 0, i32(prm.nx) - 1);
    let cy = clamp(c.y, 0, i32(prm.ny) - 1);
    for (var jj = max(cy - 1, 0); jj <= min(cy + 1, i32(prm.ny) - 1); jj++) {
        let row = u32(jj) * prm.nx;
        let lo = u32(max(cx - 1, 0));
        let hi_c = u32(min(cx + 1, i32(prm.nx) - 1));
        for (var k = cell_start[row + lo]; k < cell_start[row + hi_c + 1u]; k++) {
            let j = cell_items[k];
            if (j == i) {
                continue;
            }
            let pj = pv[j].xy;
            let x = pi - pj;
            let r = length(x);
            let hj = mrho[j].z;
            if (r >= max(hi, hj) || r <= 0.0) {
                continue;
            }
            let mj = mrho[j].x;
            let rj = mrho[j].y;
            let oj = mrho[j].w;
            let gi = grad_factor(r, hi) * x;
            let gj = grad_factor(r, hj) * x;
            if (prm.pressure == 1u) {
                a -= mj * (gas_p(ri) + gas_p(rj)) / (2.0 * rj * ri) * gi;
            } else if (prm.bed == 1u) {
                let eta_j = bed_sample(pj).x + rj / rw;
                a -= g * (mj / rj) * (eta_j - eta_i) * gi;
            } else {
                a -= g / (2.0 * rw) * mj * (gi / oi + gj / oj);
            }
            let vij = vi - pv[j].zw;
            let vx = dot(vij, x);
            if (prm.viscosity == 1u) {
                a -= prm.mu / ri * mj / rj * vij * visc_laplacian(r, hi);
            } else if (prm.viscosity >= 2u && vx < 0.0) {
                let hb = 0.5 * (hi + hj);
                let cb = 0.5 * (ci + sqrt(g * max(rj / rw, 0.0)));
                let rb = 0.5 * (ri + rj);
                var pij = 0.0;
                if (prm.viscosity == 2u) {
                    pij = -prm.alpha * cb * (hb * vx / (r * r + 0.01 * hb * hb)) / rb;
                } else {
                    pij = -prm.alpha * cb * vx / r / rb;
                }
                a -= mj * pij * 0.5 * (gi + gj);
            }
        }
    }
    if (prm.bed == 0u || prm.pressure == 1u) {
        a -= g * bed_i.yz;
    }
    acc_out[i] = a;
}
