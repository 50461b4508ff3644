// Terrain pass: the heightfield mesh and the obstacles, with their lit colours baked into the
// vertices; writes the colour (alpha 1 where something is drawn) and the depth buffer that the
// particle passes test against.

struct TerrainOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
};

@vertex
fn vs_terrain(@location(0) pos: vec3<f32>, @location(1) colour: vec4<f32>) -> TerrainOut {
    var out: TerrainOut;
    out.clip = V.proj * V.view * vec4<f32>(pos, 1.0);
    out.colour = colour;
    return out;
}

@fragment
fn fs_terrain(in: TerrainOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.colour.rgb, 1.0);
}
