// Neighbour grid by counting sort (Hoetzlein 2014), the twin of src/cpu/grid.rs, and the
// reorder of every particle attribute into cell order:
//   bounds (per particle: the sheet's extent in cells) → grid (one thread: the window of cells
//   this step stores, the sheet's extent and a cell around it, within the domain) →
//   clear (per cell) → count (per particle, atomics) → scan_blocks (per 256 cells) →
//   scan_totals (one workgroup over the block totals) → add_offsets (per cell) →
//   scatter (per particle, atomics) → order_cells (per cell, by particle id) → reorder (per
//   slot, gathers into the other buffer set).
// Two extra bins follow the grid cells: falling water (ncells) and removed particles
// (ncells + 1), so the sort also compacts. Afterwards cell c holds slots
// [cell_start[c], cell_start[c + 1]), in particle-id order, and cells[c] is 0, ready for the
// density pass's largest h per cell. Where water may fall (AIRBORNE) its bin keeps the order
// the particles had before the sort, as the CPU's grid does: air_blocks → air_totals →
// air_scatter, a stable partition by a scan over the slots, so that sums over falling water
// (the statistics' energy and mass) are the same bits in every run.

const BLOCK: u32 = 256u;
var<workgroup> scratch: array<u32, 256>;

fn bins() -> u32 {
    return ctl.ncells + 2u;
}

fn key_of(slot: u32) -> u32 {
    let z = pz[slot].z;
    if (z > 1.0e38) {
        return ctl.ncells + 1u;
    }
    if (AIRBORNE && is_air(z)) {
        return ctl.ncells;
    }
    return cell_index(pv[slot].xy);
}

// An empty extent (lo > hi), as `grid` leaves Control's for the next step (the host's
// EMPTY_BOUNDS).
const EMPTY_LO: i32 = 1 << 30u;
const EMPTY_HI: i32 = -(1 << 30u);

// The sheet's extent in cells. Each invocation reduces a strided share of the particles in
// registers and folds it into Control with four atomics: an atomic per particle on the same
// four words serialises every core on them (the host dispatches one invocation per
// BOUNDS_SHARE particles, src/gpu/sort.rs).
@compute @workgroup_size(64)
fn bounds(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    load_grid();
    if (ctl.running == 0u) {
        return;
    }
    var lo = vec2<i32>(EMPTY_LO);
    var hi = vec2<i32>(EMPTY_HI);
    for (var i = linear(gid, nwg); i < ctl.n_prev; i += stride(nwg)) {
        let z = pz[i].z;
        if (!(z > 1.0e38 || (AIRBORNE && is_air(z)))) {
            let c = domain_cell(pv[i].xy);
            lo = min(lo, c);
            hi = max(hi, c);
        }
    }
    if (lo.x <= hi.x) {
        atomicMin(&ctl.lo_x, lo.x);
        atomicMin(&ctl.lo_y, lo.y);
        atomicMax(&ctl.hi_x, hi.x);
        atomicMax(&ctl.hi_y, hi.y);
    }
}

// The window: the sheet's cells and one around them, clipped to the domain's cells (where the
// binning clamps a particle on the domain's edge, as before). Without a sheet, one cell.
@compute @workgroup_size(1)
fn grid() {
    if (ctl.running == 0u) {
        return;
    }
    let top = vec2<i32>(
        max(i32(ceil(prm.width / ctl.cell)), 1) - 1,
        max(i32(ceil(prm.height / ctl.cell)), 1) - 1,
    );
    var lo = vec2<i32>(atomicLoad(&ctl.lo_x), atomicLoad(&ctl.lo_y));
    var hi = vec2<i32>(atomicLoad(&ctl.hi_x), atomicLoad(&ctl.hi_y));
    if (lo.x > hi.x || lo.y > hi.y) {
        lo = vec2<i32>(0);
        hi = vec2<i32>(0);
    }
    lo = clamp(lo - 1, vec2<i32>(0), top);
    hi = clamp(hi + 1, vec2<i32>(0), top);
    ctl.gx0 = lo.x;
    ctl.gy0 = lo.y;
    ctl.nx = u32(hi.x - lo.x + 1);
    ctl.ny = u32(hi.y - lo.y + 1);
    ctl.ncells = ctl.nx * ctl.ny;
    ctl.nblocks = (ctl.ncells + 2u + 255u) / 256u;
    atomicStore(&ctl.lo_x, EMPTY_LO);
    atomicStore(&ctl.lo_y, EMPTY_LO);
    atomicStore(&ctl.hi_x, EMPTY_HI);
    atomicStore(&ctl.hi_y, EMPTY_HI);
}

@compute @workgroup_size(64)
fn clear(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    for (var c = linear(gid, nwg); c < bins(); c += stride(nwg)) {
        atomicStore(&cells[c], 0u);
        atomicStore(&cells[cursor(c)], 0u);
    }
}

@compute @workgroup_size(64)
fn count(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    load_grid();
    if (ctl.running != 0u && i < ctl.n_prev) {
        atomicAdd(&cells[key_of(i)], 1u);
    }
}

// Inclusive Hillis–Steele scan of the first `size` words of `scratch` by as many threads of
// a workgroup.
fn scan_scratch(t: u32, size: u32) {
    for (var d = 1u; d < size; d = d * 2u) {
        workgroupBarrier();
        var v = 0u;
        if (t >= d) {
            v = scratch[t - d];
        }
        workgroupBarrier();
        scratch[t] = scratch[t] + v;
    }
    workgroupBarrier();
}

// The count of bin c, 0 past the last bin.
fn bin_count(c: u32) -> u32 {
    if (c < bins()) {
        return atomicLoad(&cells[c]);
    }
    return 0u;
}

fn set_start(c: u32, s: u32) {
    if (c < bins()) {
        cell_start[c] = s;
    }
}

// Exclusive scan of each block of BLOCK bin counts into cell_start, and the block's total.
// Each of the 64 invocations adds up 4 consecutive bins in registers and the workgroup scans
// the 64 sums: a quarter of the invocations, each through 13 barriers instead of 17 (a CPU
// driver runs a workgroup's invocations as coroutines and switches each of them at every
// barrier). The sums are integers, so the order of the additions does not matter.
const SCAN_LANES: u32 = 64u;

@compute @workgroup_size(64)
fn scan_blocks(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    let t = lid.x;
    for (var blk = wid.x; blk < ctl.nblocks; blk += nwg.x) {
        let c = blk * BLOCK + 4u * t;
        let p0 = bin_count(c);
        let p1 = p0 + bin_count(c + 1u);
        let p2 = p1 + bin_count(c + 2u);
        let p3 = p2 + bin_count(c + 3u);
        scratch[t] = p3;
        scan_scratch(t, SCAN_LANES);
        let before = scratch[t] - p3;
        set_start(c, before);
        set_start(c + 1u, before + p0);
        set_start(c + 2u, before + p1);
        set_start(c + 3u, before + p2);
        if (t == SCAN_LANES - 1u) {
            block_sums[blk] = scratch[t];
        }
        workgroupBarrier();
    }
}

// Exclusive scan in place of the `count` block totals from block_sums[first], 256 at a time
// with a running carry, by the 256 invocations of one workgroup.
fn scan_block_sums(t: u32, first: u32, count: u32) {
    var carry = 0u;
    for (var base = 0u; base < count; base = base + BLOCK) {
        let b = base + t;
        var v = 0u;
        if (b < count) {
            v = block_sums[first + b];
        }
        scratch[t] = v;
        scan_scratch(t, BLOCK);
        if (b < count) {
            block_sums[first + b] = carry + scratch[t] - v;
        }
        carry = carry + scratch[BLOCK - 1u];
        workgroupBarrier();
    }
}

@compute @workgroup_size(256)
fn scan_totals(@builtin(local_invocation_id) lid: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    scan_block_sums(lid.x, 0u, ctl.nblocks);
}

@compute @workgroup_size(64)
fn add_offsets(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    for (var c = linear(gid, nwg); c < bins(); c += stride(nwg)) {
        let s = cell_start[c] + block_sums[c / BLOCK];
        cell_start[c] = s;
        textureStore(cell_view_out, nb_texel(c), vec4<u32>(s, 0u, 0u, 0u));
        if (c == bins() - 1u) {
            let end = s + atomicLoad(&cells[c]);
            cell_start[bins()] = end;
            textureStore(cell_view_out, nb_texel(bins()), vec4<u32>(end, 0u, 0u, 0u));
        }
    }
}

@compute @workgroup_size(64)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    load_grid();
    if (ctl.running != 0u && i < ctl.n_prev) {
        let k = key_of(i);
        if (AIRBORNE && k == ctl.ncells) {
            // Placed by air_scatter.
            return;
        }
        let slot = atomicAdd(&cells[cursor(k)], 1u);
        order[cell_start[k] + slot] = i;
    }
}

// The falling-water bin's stable partition (AIRBORNE): blocks of BLOCK slots, 4 to an
// invocation; the blocks' counts go into block_sums after the bins' (from ctl.nblocks on).
fn slot_blocks() -> u32 {
    return (ctl.n_prev + BLOCK - 1u) / BLOCK;
}

// 1 for each of slots s … s + 3 that holds falling water.
fn falling4(s: u32) -> vec4<u32> {
    var f = vec4<u32>(0u);
    for (var k = 0u; k < 4u; k++) {
        let z = pz[min(s + k, ctl.n_prev - 1u)].z;
        if (s + k < ctl.n_prev && z <= 1.0e38 && is_air(z)) {
            f[k] = 1u;
        }
    }
    return f;
}

// The falling particles before invocation t's four slots within the block (after the scan of
// its lanes' counts, left in scratch).
fn falling_before(t: u32, f: vec4<u32>) -> u32 {
    let own = f.x + f.y + f.z + f.w;
    scratch[t] = own;
    scan_scratch(t, SCAN_LANES);
    return scratch[t] - own;
}

@compute @workgroup_size(64)
fn air_blocks(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    let t = lid.x;
    for (var blk = wid.x; blk < slot_blocks(); blk += nwg.x) {
        let f = falling4(blk * BLOCK + 4u * t);
        let before = falling_before(t, f);
        if (t == SCAN_LANES - 1u) {
            block_sums[ctl.nblocks + blk] = before + f.x + f.y + f.z + f.w;
        }
        workgroupBarrier();
    }
}

@compute @workgroup_size(256)
fn air_totals(@builtin(local_invocation_id) lid: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    scan_block_sums(lid.x, ctl.nblocks, slot_blocks());
}

@compute @workgroup_size(64)
fn air_scatter(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    let t = lid.x;
    for (var blk = wid.x; blk < slot_blocks(); blk += nwg.x) {
        let s = blk * BLOCK + 4u * t;
        let f = falling4(s);
        var at = cell_start[ctl.ncells] + block_sums[ctl.nblocks + blk] + falling_before(t, f);
        for (var k = 0u; k < 4u; k++) {
            if (f[k] == 1u) {
                order[at] = s + k;
                at += 1u;
            }
        }
        workgroupBarrier();
    }
}

// Orders every grid cell's slots by particle id (insertion sort; a cell holds a few particles),
// so that the order of the neighbour sums, and with it the whole run, does not depend on the
// atomics: GPU runs are reproducible. The falling-water bin has its order from air_scatter
// (where water may fall), and the removed bin is dropped.
@compute @workgroup_size(64)
fn order_cells(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    if (ctl.running == 0u) {
        return;
    }
    for (var c = linear(gid, nwg); c < ctl.ncells; c += stride(nwg)) {
        // The cell's count is spent (the scan and scatter are done): its word now collects
        // the cell's largest h in the density pass (`cell_hmax`).
        atomicStore(&cells[c], 0u);
        let s = cell_start[c];
        let e = cell_start[c + 1u];
        for (var a = s + 1u; a < e; a++) {
            let v = order[a];
            let key = ids[v];
            var b = a;
            while (b > s && ids[order[b - 1u]] > key) {
                order[b] = order[b - 1u];
                b -= 1u;
            }
            order[b] = v;
        }
    }
}

// Gathers the particles into the other buffer set in sorted order, in two entry points so that
// neither binds more than 8 storage buffers (WebGPU's default per stage). A step that does not
// run (the batch reached its target) copies in place order, so the sets still alternate.
fn gathered(s: u32) -> u32 {
    if (ctl.running != 0u) {
        return order[s];
    }
    return s;
}

// Positions and velocities, mass/density/h/Ω, previous positions; the density pass's
// neighbour view (common.wgsl).
@compute @workgroup_size(64)
fn reorder_motion(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let s = linear(gid, nwg);
    if (s >= ctl.n_prev) {
        return;
    }
    let i = gathered(s);
    let p = pv[i];
    let m = mr[i];
    pv2[s] = p;
    mr2[s] = m;
    pz2[s] = pz[i];
    // The density pass's neighbour view of the sorted set.
    textureStore(nb_pos_out, nb_texel(s), vec4<f32>(p.xy, m.x, 0.0));
}

// Accelerations (with the rest area) and ids.
@compute @workgroup_size(64)
fn reorder_rest(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let s = linear(gid, nwg);
    if (s >= ctl.n_prev) {
        return;
    }
    let i = gathered(s);
    ax2[s] = ax[i];
    ids2[s] = ids[i];
}

// One thread: the live counts after the sort.
@compute @workgroup_size(1)
fn counts() {
    if (ctl.running != 0u) {
        ctl.n_sheet = cell_start[ctl.ncells];
        ctl.n_alive = cell_start[ctl.ncells + 1u];
    }
}
