// Composite (paper eq 18): C = a(1 − F) + bF + k_s (n·h)^α over the water, where a is the terrain
// seen through the water (refracted by the normal, attenuated by the thickness towards the
// water's own colour), b the sky reflected about the normal, F Schlick's Fresnel term. Normals
// come from the filtered depth. Elsewhere: the terrain, or the sky. With a colour field
// (depth or speed) a is that field's colour map, lit, and a colour bar is drawn at the right.

@group(0) @binding(1) var terrain: texture_2d<f32>;
// The filtered water depth, as f32 bits.
@group(0) @binding(2) var depth: texture_2d<u32>;

fn depth_at(q: vec2<i32>) -> f32 {
    return bitcast<f32>(textureLoad(depth, q, 0).r);
}
@group(0) @binding(3) var thickness: texture_2d<f32>;

const F0: f32 = 0.02;
const SPECULAR: f32 = 0.5;
const SHININESS: f32 = 96.0;
const WATER: vec3<f32> = vec3<f32>(0.04, 0.22, 0.32);

fn sky(dir: vec3<f32>) -> vec3<f32> {
    let up = clamp(dir.z, 0.0, 1.0);
    return mix(vec3<f32>(0.80, 0.87, 0.94), vec3<f32>(0.34, 0.55, 0.82), sqrt(up));
}

// Viridis through five of its stops.
fn colour_map(f: f32) -> vec3<f32> {
    let s = clamp(f, 0.0, 1.0) * 4.0;
    let k = min(i32(floor(s)), 3);
    let t = s - f32(k);
    var c = array<vec3<f32>, 5>(
        vec3<f32>(0.267, 0.005, 0.329),
        vec3<f32>(0.229, 0.322, 0.546),
        vec3<f32>(0.128, 0.567, 0.551),
        vec3<f32>(0.369, 0.789, 0.383),
        vec3<f32>(0.993, 0.906, 0.144),
    );
    return mix(c[k], c[k + 1], t);
}

// View-space position of pixel `px` (centre) at linear depth `d`.
fn view_pos(px: vec2<f32>, d: f32) -> vec3<f32> {
    let ndc = vec2<f32>(px.x * V.viewport.z * 2.0 - 1.0, 1.0 - px.y * V.viewport.w * 2.0);
    return vec3<f32>(ndc.x / V.proj[0][0], ndc.y / V.proj[1][1], -1.0) * d;
}

fn world_dir(v: vec3<f32>) -> vec3<f32> {
    return normalize((V.inv_view * vec4<f32>(v, 0.0)).xyz);
}

// The difference towards the neighbour on the side where the depth changes least (a
// one-sided difference at silhouettes, where the other side is empty or far); zero when both
// sides jump by more than a surface would (a sliver of water against the terrain).
fn side(c: vec2<i32>, step: vec2<i32>, p: vec3<f32>, d0: f32) -> vec3<f32> {
    let jump = 2.0 * V.water.x + 8.0 * d0 / V.water.w;
    let size = vec2<i32>(textureDimensions(depth));
    let qa = clamp(c + step, vec2<i32>(0), size - 1);
    let qb = clamp(c - step, vec2<i32>(0), size - 1);
    let da = depth_at(qa);
    let db = depth_at(qb);
    let fa = select(1e30, abs(da - d0), da > 0.0 && any(qa != c) && abs(da - d0) < jump);
    let fb = select(1e30, abs(db - d0), db > 0.0 && any(qb != c) && abs(db - d0) < jump);
    if (fa >= 1e30 && fb >= 1e30) {
        return vec3<f32>(0.0);
    }
    if (fa <= fb) {
        return view_pos(vec2<f32>(qa) + 0.5, da) - p;
    }
    return p - view_pos(vec2<f32>(qb) + 0.5, db);
}

fn colour_bar(px: vec2<f32>) -> vec4<f32> {
    let w = V.viewport.x;
    let h = V.viewport.y;
    let x0 = w - max(0.06 * h, 14.0);
    let x1 = x0 + max(0.025 * h, 6.0);
    let y0 = 0.2 * h;
    let y1 = 0.8 * h;
    if (px.x < x0 - 1.0 || px.x > x1 + 1.0 || px.y < y0 - 1.0 || px.y > y1 + 1.0) {
        return vec4<f32>(0.0);
    }
    if (px.x < x0 || px.x > x1 || px.y < y0 || px.y > y1) {
        return vec4<f32>(0.0, 0.0, 0.0, 1.0);
    }
    return vec4<f32>(colour_map((y1 - px.y) / (y1 - y0)), 1.0);
}

@fragment
fn fs_composite(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let c = vec2<i32>(frag.xy);
    let mode = i32(V.colour.x);
    if (mode > 0) {
        let bar = colour_bar(frag.xy);
        if (bar.a > 0.0) {
            return vec4<f32>(bar.rgb, 1.0);
        }
    }
    let ground = textureLoad(terrain, c, 0);
    let d = depth_at(c);
    let eye_ray = world_dir(view_pos(frag.xy, 1.0));
    let behind = select(sky(eye_ray), ground.rgb, ground.a > 0.0);
    if (d <= 0.0) {
        return vec4<f32>(behind, 1.0);
    }
    let p = view_pos(frag.xy, d);
    let tx = side(c, vec2<i32>(1, 0), p, d);
    let ty = side(c, vec2<i32>(0, 1), p, d);
    var n = normalize(cross(ty, tx));
    if (any(n != n) || length(tx) == 0.0 || length(ty) == 0.0) {
        // No surface around the pixel to take a normal from: shallow water is level.
        n = normalize((V.view * vec4<f32>(0.0, 0.0, 1.0, 0.0)).xyz);
    }
    let v = normalize(-p);
    if (dot(n, v) < 0.0) {
        n = -n;
    }
    let l = normalize((V.view * vec4<f32>(V.sun.xyz, 0.0)).xyz);
    let hv = normalize(l + v);
    let t = textureLoad(thickness, c, 0);
    let column = select(0.0, t.x / t.y, t.y > 0.0);
    let speed = select(0.0, t.z / t.y, t.y > 0.0);
    let fresnel = F0 + (1.0 - F0) * pow(1.0 - clamp(dot(n, v), 0.0, 1.0), 5.0);
    let reflected = sky(world_dir(reflect(-v, n)));
    let spec = SPECULAR * pow(max(dot(n, hv), 0.0), SHININESS);
    var a: vec3<f32>;
    if (mode > 0) {
        let value = select(column, speed, mode == 2);
        let f = (value - V.colour.y) / max(V.colour.z - V.colour.y, 1e-12);
        a = colour_map(f) * (0.55 + 0.45 * max(dot(n, l), 0.0));
        return vec4<f32>(a * (1.0 - 0.3 * fresnel) + 0.3 * fresnel * reflected + 0.3 * spec, 1.0);
    }
    // Refraction: the terrain behind, displaced by the normal in proportion to the thickness.
    let size = vec2<i32>(textureDimensions(terrain));
    let shift = vec2<i32>(n.xy * vec2<f32>(1.0, -1.0) * min(column, 2.0) * 0.02 * V.viewport.y);
    let q = clamp(c + shift, vec2<i32>(0), size - 1);
    let seen = textureLoad(terrain, q, 0);
    let under = select(behind, seen.rgb, seen.a > 0.0);
    let through = exp(-column * V.colour.w);
    a = mix(WATER, under, through);
    return vec4<f32>(a * (1.0 - fresnel) + reflected * fresnel + spec, 1.0);
}
