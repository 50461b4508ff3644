// Neighbour grid by counting sort (Hoetzlein 2014), the twin of src/cpu/grid.rs:
//   clear (per cell) → count (per particle, atomics) → scan_blocks (per 256 cells) →
//   scan_totals (one workgroup over the block totals) → add_offsets (per cell) →
//   scatter (per particle, atomics).
// Afterwards cell c holds cell_items[cell_start[c] .. cell_start[c + 1]]. The order inside a
// cell depends on the atomics; the sets do not.

struct Params {
    n: u32,
    nx: u32,
    ny: u32,
    ncells: u32,
    origin: vec2<f32>,
    cell: f32,
    nblocks: u32,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> pos: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read_write> cell_count: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read_write> cell_start: array<u32>;
@group(0) @binding(4) var<storage, read_write> block_sums: array<u32>;
@group(0) @binding(5) var<storage, read_write> cursor: array<atomic<u32>>;
@group(0) @binding(6) var<storage, read_write> cell_items: array<u32>;
@group(0) @binding(7) var<storage, read_write> keys: array<u32>;

const BLOCK: u32 = 256u;
var<workgroup> scratch: array<u32, 256>;

fn cell_key(x: vec2<f32>) -> u32 {
    let c = vec2<i32>(floor((x - prm.origin) / prm.cell));
    let i = u32(clamp(c.x, 0, i32(prm.nx) - 1));
    let j = u32(clamp(c.y, 0, i32(prm.ny) - 1));
    return j * prm.nx + i;
}

@compute @workgroup_size(64)
fn clear(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = gid.x;
    if (c < prm.ncells) {
        atomicStore(&cell_count[c], 0u);
        atomicStore(&cursor[c], 0u);
    }
}

@compute @workgroup_size(64)
fn count(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i < prm.n) {
        let k = cell_key(pos[i]);
        keys[i] = k;
        atomicAdd(&cell_count[k], 1u);
    }
}

// Inclusive Hillis–Steele scan of `scratch` by the 256 threads of a workgroup.
fn scan_scratch(t: u32) {
    for (var d = 1u; d < BLOCK; d = d * 2u) {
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

@compute @workgroup_size(256)
fn scan_blocks(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let t = lid.x;
    let c = wid.x * BLOCK + t;
    var v = 0u;
    if (c < prm.ncells) {
        v = atomicLoad(&cell_count[c]);
    }
    scratch[t] = v;
    scan_scratch(t);
    if (c < prm.ncells) {
        cell_start[c] = scratch[t] - v;
    }
    if (t == BLOCK - 1u) {
        block_sums[wid.x] = scratch[t];
    }
}

// Exclusive scan of the block totals in place, 256 at a time with a running carry.
@compute @workgroup_size(256)
fn scan_totals(@builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    var carry = 0u;
    for (var base = 0u; base < prm.nblocks; base = base + BLOCK) {
        let b = base + t;
        var v = 0u;
        if (b < prm.nblocks) {
            v = block_sums[b];
        }
        scratch[t] = v;
        scan_scratch(t);
        if (b < prm.nblocks) {
            block_sums[b] = carry + scratch[t] - v;
        }
        carry = carry + scratch[BLOCK - 1u];
        workgroupBarrier();
    }
}

@compute @workgroup_size(64)
fn add_offsets(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = gid.x;
    if (c < prm.ncells) {
        let s = cell_start[c] + block_sums[c / BLOCK];
        cell_start[c] = s;
        if (c == prm.ncells - 1u) {
            cell_start[prm.ncells] = s + atomicLoad(&cell_count[c]);
        }
    }
}

@compute @workgroup_size(64)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i < prm.n) {
        let k = keys[i];
        let slot = atomicAdd(&cursor[k], 1u);
        cell_items[cell_start[k] + slot] = i;
    }
}
