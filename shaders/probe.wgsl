// Depth and speed at arbitrary points (fields, gauges, the dashboard map, max depth), the twin
// of CpuBackend::depth_point/speed_point: d(x) = Σ_j (m_j/ρw) W(x − x_j, h_j), speed the
// kernel-weighted mean |v_j| where the water is wet. Gathered over the sorted grid.

@compute @workgroup_size(64)
fn probe_points(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let point = linear(gid, nwg);
    load_grid();
    if (point >= prm.n_items) {
        return;
    }
    let x = probe[point].xy;
    let g = gather_mass(x);
    let den = g.x;
    let num = g.y;
    var speed = 0.0;
    if (den > prm.wet_depth * prm.water_density) {
        speed = num / den;
    }
    probe[point] = vec4<f32>(x, den / prm.water_density, speed);
}
