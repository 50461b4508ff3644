// Thickness pass: additive splats of each particle's column depth and speed, weighted by
// (1 − ρ²/r²)² across the particle (ρ: the ray's distance from its centre). For SWE the column depth is the physical thickness of the
// water, so the composite divides the sums to get a kernel-weighted mean depth (and speed)
// under each pixel rather than a count of overlapping sprites. Depth-tested against the
// terrain, never written.

@fragment
fn fs_thickness(in: Sprite) -> @location(0) vec4<f32> {
    let h = particle_hit(in.ray, in.centre, in.field.w, in.field.z);
    let s = 1.0 - h.y;
    if (s <= 0.0 || !over_terrain(normalize(in.ray) * h.x)) {
        discard;
    }
    let w = s * s;
    return vec4<f32>(w * in.field.x, w, w * in.field.y, 0.0);
}
