// Heightfield-mesh water (the comparison mode): the depth field splatted to a grid and drawn as
// a mesh displaced to the water surface, writing the same targets the particle passes write
// (linear view depth as f32 bits, and the column depth and speed as a thickness of weight 1),
// so that the filter and the composite treat both alike.

struct WaterOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) view_depth: f32,
    // Column depth (m) and speed (m/s).
    @location(1) field: vec2<f32>,
};

struct WaterTargets {
    @location(0) depth: u32,
    @location(1) thickness: vec4<f32>,
};

@vertex
fn vs_water(@location(0) pos: vec3<f32>, @location(1) field: vec2<f32>) -> WaterOut {
    let v = V.view * vec4<f32>(pos, 1.0);
    var out: WaterOut;
    out.clip = V.proj * v;
    out.view_depth = -v.z;
    out.field = field;
    return out;
}

@fragment
fn fs_water(in: WaterOut) -> WaterTargets {
    var out: WaterTargets;
    out.depth = bitcast<u32>(in.view_depth);
    out.thickness = vec4<f32>(in.field.x, 1.0, in.field.y, 0.0);
    return out;
}
