// Density and smoothing length (DESIGN §4): ρ_i = Σ_j m_j W(x_ij, h_i) with the Wendland C2 kernel,
// h fixed or solved with ρ by Newton's method (h = κ (m/ρ)^½). Twin of src/cpu/density.rs.
// Neighbours come from a uniform grid whose cells are at least as large as every h.

struct Params {
    n: u32,
    nx: u32,
    ny: u32,
    // 0 fixed, 2 newton
    smoothing: u32,
    origin: vec2<f32>,
    cell: f32,
    kappa: f32,
    h_min: f32,
    h_max: f32,
    tol: f32,
    iters: u32,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> mass: array<f32>;
@group(0) @binding(3) var<storage, read> cell_start: array<u32>;
@group(0) @binding(4) var<storage, read> cell_items: array<u32>;
@group(0) @binding(5) var<storage, read> h_prev: array<f32>;
@group(0) @binding(6) var<storage, read_write> h_out: array<f32>;
@group(0) @binding(7) var<storage, read_write> rho_out: array<f32>;

const PI: f32 = 3.14159265358979;

fn kernel_w(r: f32, h: f32) -> f32 {
    if (r >= h) {
        return 0.0;
    }
    let q = r / h;
    let a = 1.0 - q;
    return 7.0 / (PI * h * h) * a * a * a * a * (1.0 + 4.0 * q);
}

fn kernel_dw_dh(r: f32, h: f32) -> f32 {
    if (r >= h) {
        return 0.0;
    }
    let q = r / h;
    let a = 1.0 - q;
    let f = a * a * a * a * (1.0 + 4.0 * q);
    let fq = -20.0 * q * a * a * a;
    return -7.0 / (PI * h * h * h) * (2.0 * f + q * fq);
}

// (ρ(h), ∂ρ/∂h) at x over the 3 × 3 cells around it.
fn sums(x: vec2<f32>, h: f32) -> vec2<f32> {
    let c = vec2<i32>(floor((x - prm.origin) / prm.cell));
    let ci = clamp(c.x, 0, i32(prm.nx) - 1);
    let cj = clamp(c.y, 0, i32(prm.ny) - 1);
    var rho = 0.0;
    var drho = 0.0;
    for (var jj = max(cj - 1, 0); jj <= min(cj + 1, i32(prm.ny) - 1); jj++) {
        let row = u32(jj) * prm.nx;
        let a = u32(max(ci - 1, 0));
        let b = u32(min(ci + 1, i32(prm.nx) - 1));
        for (var k = cell_start[row + a]; k < cell_start[row + b + 1u]; k++) {
            let j = cell_items[k];
            let r = distance(x, pos[j]);
            if (r < h) {
                rho += mass[j] * kernel_w(r, h);
                drho += mass[j] * kernel_dw_dh(r, h);
            }
        }
    }
    return vec2<f32>(rho, drho);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= prm.n) {
        return;
    }
    let x = pos[i];
    let m = mass[i];
    let h_hi = min(prm.h_max, prm.cell);
    var h = clamp(h_prev[i], prm.h_min, h_hi);
    var s = sums(x, h);
    if (prm.smoothing == 2u) {
        let k2 = prm.kappa * prm.kappa;
        for (var it = 0u; it < max(prm.iters, 1u); it++) {
            let target_rho = m * k2 / (h * h);
            let f = s.x - target_rho;
            let df = s.y + 2.0 * target_rho / h;
            var hn = h;
            if (df != 0.0) {
                hn = h - f / df;
            }
            hn = clamp(clamp(hn, 0.5 * h, 1.5 * h), prm.h_min, h_hi);
            let done = abs((hn - h) / h) < prm.tol;
            h = hn;
            s = sums(x, h);
            if (done) {
                break;
            }
        }
    }
    h_out[i] = h;
    rho_out[i] = s.x;
}
