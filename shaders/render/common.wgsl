// Shared by every render pass: the frame's view uniform, the fullscreen triangle of the
// screen-space passes, and the camera-facing billboard of the particle sprites.

struct View {
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    inv_view: mat4x4<f32>,
    // Eye in local coordinates (w unused).
    eye: vec4<f32>,
    // Width, height, 1/width, 1/height (pixels).
    viewport: vec4<f32>,
    // Mean particle radius (m), filter radius (m), filter range sigma (m), focal length (px at unit depth).
    water: vec4<f32>,
    // Colour by (0 shaded, 1 depth, 2 speed), its range low and high, light attenuation (1/m).
    colour: vec4<f32>,
    // Direction to the sun (local coordinates), w unused.
    sun: vec4<f32>,
    // The terrain's width and height (m): water is drawn over the terrain only; the depth
    // filter (0 bilateral, 1 narrow-range); w unused.
    domain: vec4<f32>,
};

@group(0) @binding(0) var<uniform> V: View;

@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

struct Sprite {
    @builtin(position) clip: vec4<f32>,
    // View-space point of the billboard (the eye is the origin: it is also the ray).
    @location(0) ray: vec3<f32>,
    @location(1) @interpolate(flat) centre: vec3<f32>,
    // Column depth (m), speed (m/s), the vertical half-axis over the radius, the radius (m).
    @location(2) @interpolate(flat) field: vec4<f32>,
};

// Corner `k` (0..4, a triangle strip) of the square perpendicular to the eye ray through the
// sphere's centre that just covers its silhouette: half-size r·d/√(d² − r²) at distance d
// (and so the silhouette of the flattened particles, which lie inside their sphere).
fn billboard(k: u32, centre_local: vec3<f32>, field: vec4<f32>) -> Sprite {
    let c = (V.view * vec4<f32>(centre_local, 1.0)).xyz;
    let r = field.w;
    let d = length(c);
    var out: Sprite;
    out.centre = c;
    out.field = field;
    if (d <= r * 1.0001) {
        // The eye is inside the sphere: nothing to draw (a degenerate, clipped triangle).
        out.clip = vec4<f32>(0.0, 0.0, -1.0, 1.0);
        out.ray = c;
        return out;
    }
    let u = c / d;
    var a = cross(u, vec3<f32>(0.0, 1.0, 0.0));
    if (length(a) < 1e-3) {
        a = cross(u, vec3<f32>(1.0, 0.0, 0.0));
    }
    a = normalize(a);
    let b = cross(a, u);
    let s = r * d / sqrt(d * d - r * r);
    let corner = vec2<f32>(f32(k & 1u), f32((k >> 1u) & 1u)) * 2.0 - 1.0;
    let v = c + (corner.x * a + corner.y * b) * s;
    out.clip = V.proj * vec4<f32>(v, 1.0);
    out.ray = v;
    return out;
}

// The vertex stage of both sprite passes: one quad per particle (instance attributes: centre
// and column depth; speed, squash and radius).
@vertex
fn vs_sprite(
    @builtin(vertex_index) k: u32,
    @location(0) centre: vec4<f32>,
    @location(1) extra: vec4<f32>,
) -> Sprite {
    return billboard(k, centre.xyz, vec4<f32>(centre.w, extra.x, extra.y, extra.z));
}

// Where the view ray through `ray` meets the particle centred at `c` (view space): a sphere
// of radius `r` squashed along the world's vertical by `squash` (its half-height over r; water
// thinner than a sphere is a disc, so a thin sheet still covers the ground between
// particles). Returns the ray parameter of the first hit (the hit is `normalize(ray) · t`) and
// the squared distance of the ray from the centre over r², in the unsquashed frame (≥ 1: a
// miss). The perpendicular offset is computed directly, not as the difference of two large
// squares, so that it stays exact far from the eye.
fn particle_hit(ray: vec3<f32>, c: vec3<f32>, r: f32, squash: f32) -> vec2<f32> {
    let up = normalize((V.view * vec4<f32>(0.0, 0.0, 1.0, 0.0)).xyz);
    let stretch = 1.0 / squash - 1.0;
    let dir = normalize(ray);
    let d = dir + stretch * dot(dir, up) * up;
    let cs = c + stretch * dot(c, up) * up;
    let a = dot(d, d);
    let t0 = dot(d, cs) / a;
    let e = cs - d * t0;
    let q = dot(e, e) / (r * r);
    let t = t0 - sqrt(max(1.0 - q, 0.0) * r * r / a);
    return vec2<f32>(t, q);
}

// Whether the view-space point `p` lies over the terrain (particles near an edge must not
// poke out beyond it by their radius).
fn over_terrain(p: vec3<f32>) -> bool {
    let w = (V.inv_view * vec4<f32>(p, 1.0)).xy;
    return all(w >= vec2<f32>(0.0)) && all(w <= V.domain.xy);
}
