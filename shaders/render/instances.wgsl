// Particle sprites built on the device from the GPU backend's own buffers, so that a frame
// needs no round trip through the host: the twin of `render::instances` (which builds them on
// the host from a snapshot), for a renderer on the solver's device.

struct InstanceParams {
    // Terrain cells nx, ny; live particles; unused.
    dims: vec4<u32>,
    // Terrain cell dx, dy; vertical exaggeration; render radius per unit of h.
    grid: vec4<f32>,
    // 1/ρw; the thinnest half-height over radius; unused.
    water: vec4<f32>,
};

struct Sprite4 {
    centre: vec4<f32>,
    extra: vec4<f32>,
};

@group(0) @binding(1) var<uniform> P: InstanceParams;
// (x, y, vx, vy) and (m, ρ, h, Ω) of each live particle.
@group(0) @binding(2) var<storage, read> pv: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> mr: array<vec4<f32>>;
// The terrain's heights, row-major, row 0 south (the raw DEM the terrain pass draws).
@group(0) @binding(4) var<storage, read> heights: array<f32>;
@group(0) @binding(5) var<storage, read_write> sprites: array<Sprite4>;

fn z_at(i: u32, j: u32) -> f32 {
    return heights[j * P.dims.x + i];
}

// Bilinear between cell centres, clamped at the edges (`Heightfield::height_at`).
fn height_at(p: vec2<f32>) -> f32 {
    let nx = P.dims.x;
    let ny = P.dims.y;
    let fx = clamp(p.x / P.grid.x - 0.5, 0.0, f32(nx - 1u));
    let fy = clamp(p.y / P.grid.y - 0.5, 0.0, f32(ny - 1u));
    let i0 = min(u32(fx), max(nx, 2u) - 2u);
    let j0 = min(u32(fy), max(ny, 2u) - 2u);
    let i1 = min(i0 + 1u, nx - 1u);
    let j1 = min(j0 + 1u, ny - 1u);
    let tx = fx - f32(i0);
    let ty = fy - f32(j0);
    return z_at(i0, j0) * (1.0 - tx) * (1.0 - ty) + z_at(i1, j0) * tx * (1.0 - ty)
        + z_at(i0, j1) * (1.0 - tx) * ty + z_at(i1, j1) * tx * ty;
}

@compute @workgroup_size(64)
fn build_sprites(@builtin(global_invocation_id) g: vec3<u32>) {
    let k = g.x + g.y * 65535u * 64u;
    if (k >= P.dims.z) {
        return;
    }
    let p = pv[k];
    let depth = mr[k].y * P.water.x;
    let ex = P.grid.z;
    let radius = P.grid.w * mr[k].z;
    let half = clamp(depth * ex / 1.5, P.water.y * radius, radius);
    let z = height_at(p.xy) * ex + max(depth * ex - 0.5 * half, 0.5 * half);
    sprites[k].centre = vec4<f32>(p.xy, z, depth);
    sprites[k].extra = vec4<f32>(length(p.zw), half / radius, radius, 0.0);
}
