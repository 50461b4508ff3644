// Thickness pass: additive splats of each particle's column depth and speed, weighted by
// (1 − ρ²/r²)² across the particle (ρ: the ray's distance from its centre). For SWE the column depth is the physical thickness of the
// water, so the composite divides the sums to get a kernel-weighted mean depth (and speed)
// under each pixel rather than a count of overlapping sprites. Depth-tested against the
// terrain, never written.

struct ThicknessOut {
    @location(0) sums: vec4<f32>,
    // Tested at the particle's own surface, not the billboard's (whose lower half lies under
    // the ground for a disc on it).
    @builtin(frag_depth) z: f32,
};

@fragment
fn fs_thickness(in: Sprite) -> ThicknessOut {
    let h = particle_hit(in.ray, in.centre, in.field.w, in.field.z);
    let s = 1.0 - h.y;
    let hit = normalize(in.ray) * h.x;
    if (s <= 0.0 || !over_terrain(hit)) {
        discard;
    }
    let w = s * s;
    let clip = V.proj * vec4<f32>(hit, 1.0);
    var out: ThicknessOut;
    out.sums = vec4<f32>(w * in.field.x, w, w * in.field.y, 0.0);
    out.z = clip.z / clip.w;
    return out;
}
