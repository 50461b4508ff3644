// Particle depth pass (paper §3.1): each particle a sphere impostor (flattened where the water
// is thinner than the sphere), its exact ray hit written as linear view depth (metres along the view axis, as f32 bits) into an R32Uint target, the
// nearest sphere winning through the depth buffer the terrain pass filled.

struct SphereOut {
    // The f32 bits (an R32Uint target, which every adapter can render to).
    @location(0) depth: u32,
    @builtin(frag_depth) z: f32,
};

@fragment
fn fs_sphere(in: Sprite) -> SphereOut {
    let h = particle_hit(in.ray, in.centre, in.field.w, in.field.z);
    if (h.y >= 1.0) {
        discard;
    }
    let hit = normalize(in.ray) * h.x;
    if (!over_terrain(hit)) {
        discard;
    }
    let clip = V.proj * vec4<f32>(hit, 1.0);
    var out: SphereOut;
    out.depth = bitcast<u32>(-hit.z);
    out.z = clip.z / clip.w;
    return out;
}
