// Depth filter of the particles (paper §3.1, iterated, separated into a row pass and a column
// pass). Bilateral: a Gaussian in screen space
// whose width is a fixed world radius projected at the pixel's depth, times a Gaussian in
// depth that keeps silhouettes sharp. Empty pixels (depth 0) are neither read nor written: the
// water's outline never grows. The weights are symmetric, so a plane is left as it is.

// The depths as f32 bits.
@group(0) @binding(1) var src: texture_2d<u32>;

fn depth_at(q: vec2<i32>) -> f32 {
    return bitcast<f32>(textureLoad(src, q, 0).r);
}

const MAX_RADIUS: i32 = 12;

// One separable half of the filter, along `axis`: a row (x) or a column (y) of samples.
// (Separating the bilateral filter is the usual SSFR approximation: 2 × 25 samples a pixel
// instead of 625, and a plane is still kept exactly.)
fn filter_along(p: vec4<f32>, axis: vec2<i32>) -> u32 {
    let c = vec2<i32>(p.xy);
    let d0 = depth_at(c);
    if (d0 <= 0.0) {
        return 0u;
    }
    let size = vec2<i32>(textureDimensions(src));
    let sigma = max(V.water.y * V.water.w / d0, 0.5);
    let n = min(i32(ceil(2.0 * sigma)), MAX_RADIUS);
    let inv_s = 1.0 / (2.0 * sigma * sigma);
    let inv_r = 1.0 / (2.0 * V.water.z * V.water.z);
    let narrow = V.domain.z > 0.5;
    let range = V.water.z;
    var sum = 0.0;
    var wsum = 0.0;
    for (var k = -n; k <= n; k++) {
        let q = c + k * axis;
        if (any(q < vec2<i32>(0)) || any(q >= size)) {
            continue;
        }
        let d = depth_at(q);
        if (d <= 0.0) {
            continue;
        }
        var dd = d - d0;
        var w: f32;
        if (narrow) {
            // Narrow-range (Truong & Yuksel 2018): a sample in front of the range is another
            // surface and is left out; one behind it is clamped to the range's far end, so a
            // silhouette is rounded off rather than pulled back.
            if (dd < -range) {
                continue;
            }
            dd = min(dd, range);
            w = exp(-f32(k * k) * inv_s);
        } else {
            w = exp(-f32(k * k) * inv_s - dd * dd * inv_r);
        }
        // Offsets from the centre's depth: a plane facing the camera comes out exact, and far
        // from the eye the sum keeps the precision of the depth differences.
        sum += w * dd;
        wsum += w;
    }
    return bitcast<u32>(d0 + sum / wsum);
}

@fragment
fn fs_filter_x(@builtin(position) p: vec4<f32>) -> @location(0) u32 {
    return filter_along(p, vec2<i32>(1, 0));
}

@fragment
fn fs_filter_y(@builtin(position) p: vec4<f32>) -> @location(0) u32 {
    return filter_along(p, vec2<i32>(0, 1));
}
