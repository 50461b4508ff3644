// Shared by every pass of the resident GPU step: src/gpu/resident.rs prepends this file to each
// pass's WGSL. It holds the parameter and control blocks, the one binding table all passes share
// (a pass binds what it uses; one bind-group layout serves them all), the kernels, terrain
// sampling, mirror images across closed edges and the obstacle/outflow/zone geometry.
//
// Particles live in sorted order (cell by cell) in ping-pong buffers: `pv`… is the current set,
// `pv2`… the other one, which the reorder stage gathers into. Slots [0, n_sheet) are the water
// sheet, [n_sheet, n_alive) falling water, and after a step's drift removed particles wait in
// [n_alive, n_prev) until the sort drops them.

// Scene features, fixed when the pipelines are built: a term a scene does not use is compiled out.
override KERNEL: u32 = 1u;       // 0 paper (poly6 / spiky), 1 Wendland C2
override SMOOTHING: u32 = 2u;    // 0 fixed, 1 paper (eq 10), 2 newton
override PRESSURE: u32 = 0u;     // 0 swe, 1 gas
override BED: u32 = 0u;          // 0 analytic, 1 balanced, 2 pairwise
override VISCOSITY: u32 = 2u;    // 0 none, 1 paper, 2 artificial, 3 lax_friedrichs
override BOUNDARY: bool = false; // static boundary particles exist
override RESTRAINT: bool = false;
override FRICTION: bool = false;
override GEOMETRY: bool = false; // obstacles or outflow regions exist
override ZONES: bool = false;    // friction zones exist
override AIRBORNE: bool = false; // some water may be falling
override NODATA: bool = false;   // the terrain has NoData cells
override EDGES: bool = true;     // some domain edge is closed (mirror images)
override COUNT: bool = false;    // count neighbour candidates into ctl.census (freshet bench)
override MERGE: bool = false;    // overrun particles are absorbed (merge.wgsl)
override MERGE_LIGHT: f32 = 0.0; // the heaviest mass that may be absorbed
override MOMENTUM: bool = false; // masses span more than momentum_ratio (forces.wgsl)
override STILL: bool = false;    // the balanced bed's still-water form (forces.wgsl)
override REST_RATE: f32 = 0.0;   // its 1/τ (model.rest_time)

struct Params {
    // SimParams (src/model/params.rs), field for field (tests/layout.rs pins the offsets). Its
    // model switches (kernel, smoothing, pressure, bed, viscosity, restraint_on, friction_on)
    // are the CPU's; no shader reads them, because on the GPU the same choices are the
    // override constants above, so a scene's pipelines hold only its own terms. They stay so
    // that this block is SimParams byte for byte.
    gravity: f32,
    water_density: f32,
    h0: f32,
    h_min: f32,
    h_max: f32,
    kappa: f32,
    spacing: f32,
    alpha_visc: f32,
    beta_visc: f32,
    merge_ratio: f32,
    momentum_ratio: f32,
    mu: f32,
    gas_k: f32,
    gas_rho0: f32,
    newton_tol: f32,
    newton_iters: u32,
    kernel: u32,
    smoothing: u32,
    pressure: u32,
    bed: u32,
    viscosity: u32,
    restraint_on: u32,
    restraint_strength: f32,
    restraint_alpha: f32,
    manning: f32,
    friction_on: u32,
    cfl: f32,
    width: f32,
    height: f32,
    open_edges: u32,
    wet_depth: f32,
    // Terrain grid (cell centres at ((i + ½) tdx, (j + ½) tdy)).
    tnx: u32,
    tny: u32,
    tdx: f32,
    tdy: f32,
    // Half a terrain cell split as hi + lo, hi with few enough bits that (2k + 1) hi is exact
    // for every node k (node_offset).
    thx: f32,
    tlx: f32,
    thy: f32,
    tly: f32,
    // Static grid of the boundary particles.
    bnx: u32,
    bny: u32,
    bcell: f32,
    borigin_x: f32,
    borigin_y: f32,
    // Geometry table: obstacles, outflows, friction zones (index ranges into `geo`).
    obst_first: u32,
    obst_count: u32,
    out_first: u32,
    out_count: u32,
    zone_first: u32,
    zone_count: u32,
    // The shape grid (shapes_near): cell size, cells along x and y (0: no shapes), and the
    // first texel of its words in `geo`.
    shape_cell: f32,
    shape_nx: u32,
    shape_ny: u32,
    shape_words: u32,
    // Time stepping: fixed dt (0 = adaptive), whether it may be sub-stepped, and a floor on
    // the rate (c + |v|)/h from water that inflows will emit.
    fixed_dt: f32,
    substep: u32,
    rate_floor: f32,
    // Capacity of the cell arrays (grid cells at the smallest cell size).
    max_cells: u32,
    // Removed mass is counted in these units (fixed point, exact to add).
    mass_unit: f32,
    // Mass of a particle per unit density (Δx²), for joining falling water.
    spacing2: f32,
    // Item count of passes whose size the host sets per call (probe points, statistics records).
    n_items: u32,
    // Inflows (emit.wgsl) and the particle slots there are.
    n_inflows: u32,
    capacity: u32,
    pad0: u32,
}

struct Control {
    // Written by the host before a batch of steps.
    remaining: f32,
    dt: f32,
    running: u32,
    budget: u32,
    taken: u32,
    landed: u32,
    n_alive: u32,
    n_sheet: u32,
    // Set by step_begin.
    n_prev: u32,
    cell: f32,
    nx: u32,
    ny: u32,
    ncells: u32,
    nblocks: u32,
    cfl_last: f32,
    // 1: a fixed dt above the stability bound without sub-stepping.
    err: u32,
    // Reductions for the next step's dt and grid (non-negative floats as bits).
    rate_bits: atomic<u32>,
    accdt_bits: atomic<u32>,
    hmax_bits: atomic<u32>,
    removed: atomic<u32>,
    removed_lo: atomic<u32>,
    removed_hi: atomic<u32>,
    // The first bad particle of the batch: count, id, quantity (1 position, 2 velocity,
    // 3 density, 4 smoothing length), value, and the step in the batch.
    bad_count: atomic<u32>,
    bad_id: u32,
    bad_kind: u32,
    bad_x: f32,
    bad_y: f32,
    bad_step: u32,
    stable: f32,
    // Simulated time at the batch start and since then (for hydrographs), the next particle id.
    t_base: f32,
    elapsed: f32,
    next_id: u32,
    // Neighbour census (summed over particles) of a pass run with COUNT (freshet bench):
    // density evaluations of ρ(h), candidates examined and accepted over those evaluations,
    // forces candidates visited and accepted, density candidates read from the neighbour view,
    // boundary particles visited and accepted by the density evaluations, and by forces_walls.
    census: array<atomic<u32>, 10>,
    // This step's grid (sort.wgsl `grid`): a window of whole cells over the sheet, its first
    // cell counted from the domain's origin; and the sheet's cell bounds `bounds` reduces for
    // it (reset after use). Cells keep their place in the domain, so the window changes which
    // cells are stored, never which particles share a cell or the order of any sum.
    gx0: i32,
    gy0: i32,
    lo_x: atomic<i32>,
    lo_y: atomic<i32>,
    hi_x: atomic<i32>,
    hi_y: atomic<i32>,
    // Particles absorbed this step and in all (merge.wgsl).
    merged: atomic<u32>,
    merged_total: atomic<u32>,
    // The fastest sheet particle after any kick since the upload (float bits).
    peak_bits: atomic<u32>,
    // Grid cells per search radius this step (step_begin, from h_hist), and the most it may
    // take (the host's MAX_GRID_REACH).
    reach: i32,
    max_reach: i32,
    pad_end: array<u32, 1>,
    // The sheet's smoothing lengths by quarter-octaves below h_max (h_octaves), counted in the
    // density pass for the next step's grid and reset by step_begin.
    h_hist: array<atomic<u32>, GRID_H_BINS>,
}

// Bins of Control.h_hist; the last holds every h more than GRID_H_BINS − 1 quarter-octaves below h_max.
const GRID_H_BINS: u32 = 16u;

// The quarter-octaves from h to h_max, at most GRID_H_BINS − 1: the difference of their exponents
// and two leading mantissa bits, exact integer arithmetic that the host repeats
// (resident::h_octaves) when it uploads a state.
fn h_octaves(h: f32) -> u32 {
    let d = i32(bitcast<u32>(prm.h_max) >> 21u) - i32(bitcast<u32>(h) >> 21u);
    return u32(clamp(d, 0, i32(GRID_H_BINS) - 1));
}

// The least h above every h of quarter-octave bin d (h_octaves).
fn h_octave_top(d: u32) -> f32 {
    return bitcast<f32>(((bitcast<u32>(prm.h_max) >> 21u) + 1u - d) << 21u);
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read_write> ctl: Control;
@group(0) @binding(2) var<storage, read_write> dts: array<f32>;
// Current particle set: (x, y, vx, vy), (m, ρ, h, Ω), (prev x, prev y, z, w), (ax, ay,
// restraint, rest area), id; w is vz in the air and the rest level η̂ on the sheet
// (UNSET_LEVEL until the particle's first forces pass there).
@group(0) @binding(3) var<storage, read_write> pv: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> mr: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> pz: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> ax: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> ids: array<u32>;
// The other set, which the reorder gathers into.
@group(0) @binding(8) var<storage, read_write> pv2: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> mr2: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read_write> pz2: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read_write> ax2: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read_write> ids2: array<u32>;
// Sorted slot → old slot.
@group(0) @binding(13) var<storage, read_write> order: array<u32>;
// Cell counts at [0, max_cells + 2), scatter cursors at [max_cells + 2, 2 (max_cells + 2)).
@group(0) @binding(14) var<storage, read_write> cells: array<atomic<u32>>;
@group(0) @binding(15) var<storage, read_write> cell_start: array<u32>;
// The word of cell c's scatter cursor in `cells` (spent once the scatter is done).
fn cursor(c: u32) -> u32 {
    return prm.max_cells + 2u + c;
}
@group(0) @binding(16) var<storage, read_write> block_sums: array<u32>;
// The static tables, uploaded once as textures (static views; slot k is texel
// (k % NB_WIDTH, k / NB_WIDTH), as for the neighbour views below), so that a lookup at a
// per-invocation index is a gather and not a loop over the lanes:
// (height, 1 if NoData, -, -) per terrain cell, row 0 south;
@group(0) @binding(17) var terrain_view: texture_2d<f32>;
// boundary particles (x, y, volume, 0) in the cell order of their static grid, and the grid's
// table: per cell its first particle and its particles' box, then per chunk of BND_CHUNK
// particles their box (boundary_grid.rs);
@group(0) @binding(18) var bnd_view: texture_2d<f32>;
@group(0) @binding(19) var bstart_view: texture_2d<u32>;
// shapes, three texels each: (kind 0 rect 1 circle 2 polygon, first vertex, vertex count, value),
// bounding box (min, max), and (rect min, max) or (circle centre, radius, -); then the vertices.
@group(0) @binding(20) var geo_view: texture_2d<f32>;
// Statistics: per-workgroup partial records, then the final record; speed histogram.
@group(0) @binding(21) var<storage, read_write> partials: array<f32>;
@group(0) @binding(22) var<storage, read_write> hist: array<atomic<u32>>;
// Inflows, 16 words each (emit.wgsl), then hydrograph rows (t, Q) and queued points (x, y).
@group(0) @binding(23) var<storage, read_write> emit: array<u32>;
// The neighbour views: the sorted sheet as textures, for the density and forces passes' neighbour
// loops. A texel fetch at a per-invocation index is a vector gather on lavapipe, where a
// storage-buffer load at one is a loop over the lanes (4× the cost per candidate), and it goes
// through the texture cache on a GPU. The sort's reorder writes (x, y, m, -) for density;
// forces_views, after density, writes (x, y, m, h) and (vx, vy, ρ, η or Ω) for the pair loop, and
// with the balanced bed and boundary particles 1 / (1 − Σ V_k W) into the first view's w.
// Slot s is texel (s % NB_WIDTH, s / NB_WIDTH).
@group(0) @binding(24) var nb_pos: texture_2d<f32>;
@group(0) @binding(25) var nb_pm: texture_2d<f32>;
@group(0) @binding(26) var nb_vr: texture_2d<f32>;
@group(0) @binding(27) var nb_pos_out: texture_storage_2d<rgba32float, write>;
@group(0) @binding(28) var nb_pm_out: texture_storage_2d<rgba32float, write>;
@group(0) @binding(29) var nb_vr_out: texture_storage_2d<rgba32float, write>;
// The cell view: per grid bin, (first slot, the largest h of the cell's block as bits, -, -); the
// scan's add_offsets writes (start, 0) for every bin, forces_cells (start, block's largest h)
// for the grid's cells after density. Its first slots are cell_start's, as a texture (same
// layout as above).
@group(0) @binding(30) var cell_view: texture_2d<u32>;
@group(0) @binding(31) var cell_view_out: texture_storage_2d<rgba32uint, write>;
const NB_WIDTH: u32 = 2048u;

fn nb_texel(s: u32) -> vec2<u32> {
    return vec2<u32>(s % NB_WIDTH, s / NB_WIDTH);
}

// Probe points (x, y) → (depth, speed).
@group(1) @binding(0) var<storage, read_write> probe: array<vec4<f32>>;

const PI: f32 = 3.14159265358979;
const SHEET: f32 = -3.0e38;
const UNSET_LEVEL: f32 = -3.0e38;
const DEAD: f32 = 3.0e38;
const WEST: u32 = 1u;
const EAST: u32 = 2u;
const SOUTH: u32 = 4u;
const NORTH: u32 = 8u;

fn is_air(z: f32) -> bool {
    return abs(z) < 1.0e38;
}

fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// Linear invocation index of a 64-wide dispatch that may be spread over two dimensions.
fn linear(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 64u;
}

// Per-cell passes stride over the cells (the host sizes their dispatch from the last grid it
// read back; a larger grid is still covered, by more strides).
fn stride(nwg: vec3<u32>) -> u32 {
    return nwg.x * nwg.y * 64u;
}

fn kernel_w(r: f32, h: f32) -> f32 {
    if (r >= h) {
        return 0.0;
    }
    if (KERNEL == 0u) {
        let d = h * h - r * r;
        let h2 = h * h;
        let h4 = h2 * h2;
        return 4.0 / (PI * h4 * h4) * d * d * d;
    }
    let q = r / h;
    let a = 1.0 - q;
    return 7.0 / (PI * h * h) * a * a * a * a * (1.0 + 4.0 * q);
}

// Per-support constants of W and ∂W/∂h, so that neighbour loops multiply instead of divide.
struct Support {
    h: f32,
    inv_h: f32,
    cw: f32,
    cd: f32,
    cd2: f32,
}

fn support(h: f32) -> Support {
    if (KERNEL == 0u) {
        let h2 = h * h;
        let h4 = h2 * h2;
        let h8 = h4 * h4;
        return Support(h, 1.0 / h, 4.0 / (PI * h8), 24.0 * h / (PI * h8), -32.0 / (PI * h8 * h));
    }
    return Support(h, 1.0 / h, 7.0 / (PI * h * h), -7.0 / (PI * h * h * h), 0.0);
}

// (W(r, h), ∂W/∂h) for the support `s`.
fn w_dwdh(r: f32, s: Support) -> vec2<f32> {
    if (r >= s.h) {
        return vec2<f32>(0.0);
    }
    if (KERNEL == 0u) {
        let d = s.h * s.h - r * r;
        let d2 = d * d;
        return vec2<f32>(s.cw * d2 * d, s.cd * d2 + s.cd2 * d2 * d);
    }
    let q = r * s.inv_h;
    let a = 1.0 - q;
    let a3 = a * a * a;
    let f = a3 * a * (1.0 + 4.0 * q);
    return vec2<f32>(s.cw * f, s.cd * (2.0 * f - 20.0 * q * q * a3));
}

// ∇W(x_ij, h) = grad_factor(r, h) x_ij.
fn grad_factor(r: f32, h: f32) -> f32 {
    if (r >= h || r <= 0.0) {
        return 0.0;
    }
    if (KERNEL == 0u) {
        let a = h - r;
        return -30.0 / (PI * h * h * h * h * h) * a * a / r;
    }
    let q = r / h;
    let a = 1.0 - q;
    return -140.0 / (PI * h * h * h * h) * a * a * a;
}

fn visc_laplacian(r: f32, h: f32) -> f32 {
    if (r >= h) {
        return 0.0;
    }
    return 40.0 / (PI * h * h * h * h * h) * (h - r);
}

fn tz(i: u32, j: u32) -> f32 {
    return textureLoad(terrain_view, nb_texel(j * prm.tnx + i), 0).x;
}

fn geo(k: u32) -> vec4<f32> {
    return textureLoad(geo_view, nb_texel(k), 0);
}

fn bnd(k: u32) -> vec4<f32> {
    return textureLoad(bnd_view, nb_texel(k), 0);
}

// Bilinear height and gradient, clamped at the edge nodes (Heightfield::sample).
fn bed_sample(p: vec2<f32>) -> vec3<f32> {
    let ux = p.x / prm.tdx - 0.5;
    let uy = p.y / prm.tdy - 0.5;
    let fx = clamp(ux, 0.0, f32(prm.tnx - 1u));
    let fy = clamp(uy, 0.0, f32(prm.tny - 1u));
    let i0 = min(u32(fx), max(prm.tnx, 2u) - 2u);
    let j0 = min(u32(fy), max(prm.tny, 2u) - 2u);
    let i1 = min(i0 + 1u, prm.tnx - 1u);
    let j1 = min(j0 + 1u, prm.tny - 1u);
    let tx = clamp(node_offset(p.x, i0, prm.thx, prm.tlx) / prm.tdx, 0.0, f32(prm.tnx - 1u - i0));
    let ty = clamp(node_offset(p.y, j0, prm.thy, prm.tly) / prm.tdy, 0.0, f32(prm.tny - 1u - j0));
    let z00 = tz(i0, j0);
    let z10 = tz(i1, j0);
    let z01 = tz(i0, j1);
    let z11 = tz(i1, j1);
    // The node's height plus small corrections: one rounding at the height's magnitude.
    let hgt = z00 + (tx * (z10 - z00) + ty * ((z01 - z00) + tx * ((z11 - z01) - (z10 - z00))));
    var gx = 0.0;
    var gy = 0.0;
    if (ux > 0.0 && ux < f32(prm.tnx - 1u) && i1 != i0) {
        gx = ((z10 - z00) * (1.0 - ty) + (z11 - z01) * ty) / prm.tdx;
    }
    if (uy > 0.0 && uy < f32(prm.tny - 1u) && j1 != j0) {
        gy = ((z01 - z00) * (1.0 - tx) + (z11 - z10) * tx) / prm.tdy;
    }
    return vec3<f32>(hgt, gx, gy);
}

// x minus the position of terrain node k, (2k + 1) half cells, without the rounding of a
// position far from the origin (x / tdx is off by 2e-3 m at 30 km, and the bed with it by the
// slope times that): the half cell is split so that (2k + 1) hi is exact (StepParams::thx).
fn node_offset(x: f32, k: u32, hi: f32, lo: f32) -> f32 {
    let m = f32(2u * k + 1u);
    return (x - m * hi) - m * lo;
}

fn height_at(p: vec2<f32>) -> f32 {
    return bed_sample(p).x;
}

fn nodata_at(p: vec2<f32>) -> bool {
    if (!NODATA || p.x < 0.0 || p.y < 0.0) {
        return false;
    }
    let i = u32(p.x / prm.tdx);
    let j = u32(p.y / prm.tdy);
    return i < prm.tnx && j < prm.tny && textureLoad(terrain_view, nb_texel(j * prm.tnx + i), 0).y > 0.5;
}

fn edge_open(bit: u32) -> bool {
    return (prm.open_edges & bit) != 0u;
}

// Mirror image e (0..9; 0 is the particle itself) of a point near closed edges, as
// (sx, sy, tx, ty) with image = (sx x + tx, sy y + ty); sx = 0 when the image does not exist.
// A wall's ghosts are the particles within `reach` of it, reflected (the CPU's mirror ghosts);
// the distance from p to a ghost of j equals the distance from p's image to j.
fn image(e: u32, p: vec2<f32>, reach: f32) -> vec4<f32> {
    var m = vec4<f32>(1.0, 1.0, 0.0, 0.0);
    if (e == 0u) {
        return m;
    }
    if (!EDGES) {
        return vec4<f32>(0.0);
    }
    let ex = e % 3u;
    let ey = e / 3u;
    if (ex == 1u) {
        if (edge_open(WEST) || !(p.x < reach)) {
            return vec4<f32>(0.0);
        }
        m.x = -1.0;
    } else if (ex == 2u) {
        if (edge_open(EAST) || !(p.x > prm.width - reach)) {
            return vec4<f32>(0.0);
        }
        m.x = -1.0;
        m.z = 2.0 * prm.width;
    }
    if (ey == 1u) {
        if (edge_open(SOUTH) || !(p.y < reach)) {
            return vec4<f32>(0.0);
        }
        m.y = -1.0;
    } else if (ey == 2u) {
        if (edge_open(NORTH) || !(p.y > prm.height - reach)) {
            return vec4<f32>(0.0);
        }
        m.y = -1.0;
        m.w = 2.0 * prm.height;
    }
    return m;
}

// This step's grid (Control's cell, reach, nx, ny, gx0, gy0) as the functions below read it.
// Neighbour loops visit the cells within `reach` of a point's cell: cells are 1/reach of the
// search radius, which bounds every h (smaller cells, fewer candidates to reject); reach is 2
// unless most of the sheet's h are well below the largest (step_begin). A private
// copy, which every entry point that uses them fills with load_grid() first. lavapipe compiles
// each storage-buffer load, even at an address every lane shares, as a loop over the lanes, and
// a neighbour search reads the grid about ten times per row.
struct Grid {
    cell: f32,
    reach: i32,
    nx: u32,
    ny: u32,
    gx0: i32,
    gy0: i32,
}

var<private> sgrid: Grid;

fn load_grid() {
    sgrid = Grid(ctl.cell, ctl.reach, ctl.nx, ctl.ny, ctl.gx0, ctl.gy0);
}

fn radius() -> f32 {
    return sgrid.cell * f32(sgrid.reach);
}

// The grid cell index of a sheet particle's position, as the sort bins it.
fn cell_index(p: vec2<f32>) -> u32 {
    let c = cell_of(p);
    let i = u32(clamp(c.x, 0, i32(sgrid.nx) - 1));
    let j = u32(clamp(c.y, 0, i32(sgrid.ny) - 1));
    return j * sgrid.nx + i;
}

// The domain's cell of a point, counted from its origin.
fn domain_cell(p: vec2<f32>) -> vec2<i32> {
    return vec2<i32>(floor(p / sgrid.cell));
}

// Grid cell of a point within this step's window (unclamped; neighbour loops clip to it).
fn cell_of(p: vec2<f32>) -> vec2<i32> {
    return domain_cell(p) - vec2<i32>(sgrid.gx0, sgrid.gy0);
}

// The neighbour search around a point visits at most 2 reach + 1 grid rows around each of
// its images.
fn max_rows() -> u32 {
    return u32(2 * sgrid.reach + 1);
}

// One row of the search: `q` is the point's image, `s` and `t` the image's reflection (±1 per
// axis) and translation, `span` the slots of the row's cells, `image` 0 for the point itself.
struct Row {
    q: vec2<f32>,
    s: vec2<f32>,
    t: vec2<f32>,
    span: vec2<u32>,
    image: u32,
    // The row's cells: the first's index and one past the last's (the span is theirs), and
    // the row's grid y, for loops that clip cell by cell (forces.wgsl).
    cells: vec2<u32>,
    cy: i32,
}

// The mirror images a search around x may need, as two 3-bit sets (bit ex of the low three,
// bit ey of the next: 0 the point itself, 1 west or south, 2 east or north): those of the
// closed edges within the search radius (and image()'s slack) of x. A search visits only these,
// in the order of e = ex + 3 ey, so its sums are those over all nine, bit for bit.
fn image_set(x: vec2<f32>) -> u32 {
    var xs = 1u;
    var ys = 1u;
    if (EDGES) {
        let r = inflated(radius());
        if (!edge_open(WEST) && x.x < r) {
            xs |= 2u;
        }
        if (!edge_open(EAST) && x.x > prm.width - r) {
            xs |= 4u;
        }
        if (!edge_open(SOUTH) && x.y < r) {
            ys |= 2u;
        }
        if (!edge_open(NORTH) && x.y > prm.height - r) {
            ys |= 4u;
        }
    }
    return xs | (ys << 3u);
}

// The n-th member of a 3-bit image set (bit 0, the point itself, is always a member).
fn nth_image(images: u32, n: u32) -> u32 {
    if (n == 0u) {
        return 0u;
    }
    if (n == 1u) {
        return firstTrailingBit(images & 6u);
    }
    return 2u;
}

// Image e of the m-th member of an image set.
fn image_of(images: u32, m: u32) -> u32 {
    let nx = countOneBits(images & 7u);
    return nth_image(images & 7u, m % nx) + 3u * nth_image(images >> 3u, m / nx);
}

// The search radius inflated past f32 rounding of r (relative) and of the cell arithmetic,
// whose error grows with the coordinates (absolute: a few ulps of the domain's extent).
fn inflated(reach: f32) -> f32 {
    return reach * (1.0 + 1e-5) + search_slack();
}

// The absolute part of that: a few ulps of the domain's extent.
fn search_slack() -> f32 {
    return 1e-6 * (prm.width + prm.height);
}

// Grid rows per image that a search of radius `reach` visits: the rows its disc can reach,
// at most max_rows() (the disc of radius() spans them all).
fn rows_within(reach: f32) -> u32 {
    return min(u32(2.0 * inflated(reach) / sgrid.cell) + 2u, max_rows());
}

// Rows to search around x for neighbours closer than `reach`: rows_within(reach) for each of
// its image set's members.
fn search_rows(x: vec2<f32>, reach: f32) -> u32 {
    let images = image_set(x);
    return countOneBits(images & 7u) * countOneBits(images >> 3u) * rows_within(reach);
}

// Row k of the search around x (rows of an image that does not exist are empty), over all
// of its images.
fn search_row(x: vec2<f32>, k: u32) -> Row {
    return search_row_within(x, k, radius());
}

// The half-width of the disc of radius rr around a point at height y over the band [y0, y1) of
// a row of cells, a little over (f32), or −1 where the disc misses the band.
fn band_half_width(y: f32, y0: f32, y1: f32, rr: f32) -> f32 {
    let gap = max(max(y0 - y, y - y1), 0.0);
    if (gap >= rr) {
        return -1.0;
    }
    return sqrt(rr * rr - gap * gap) * (1.0 + 1e-5) + search_slack();
}

// Row k of the search for neighbours closer than `reach` (at most radius()): an image's rows
// start at the lowest its disc reaches, and the row's columns are clipped to the disc (an
// image farther than `reach` from its edge is skipped), so a small h visits few cells. Only
// candidates at r ≥ reach are left out, and the rest keep their order: sums over r < reach
// are those of the whole (2 sgrid.reach + 1)² block, bit for bit.
fn search_row_within(x: vec2<f32>, k: u32, reach: f32) -> Row {
    let per_image = rows_within(reach);
    let e = image_of(image_set(x), k / per_image);
    let rr = inflated(reach);
    let im = image(e, x, rr);
    if (im.x == 0.0) {
        return Row(x, vec2<f32>(1.0), vec2<f32>(0.0), vec2<u32>(0u), e, vec2<u32>(0u), 0);
    }
    let q = im.xy * x + im.zw;
    let c = cell_of(q);
    let cell = sgrid.cell;
    let lowest = max(i32(floor((q.y - rr) / cell)) - sgrid.gy0, c.y - sgrid.reach);
    let cy = lowest + i32(k % per_image);
    let cols = disc_columns(q, cy, rr);
    if (cols.x > cols.y || cy > c.y + sgrid.reach) {
        return Row(q, im.xy, im.zw, vec2<u32>(0u), e, vec2<u32>(0u), cy);
    }
    let cells = cols_cells(max(cols.x, c.x - sgrid.reach), min(cols.y, c.x + sgrid.reach), cy);
    return Row(q, im.xy, im.zw, cells_span(cells), e, cells, cy);
}

// The window columns of grid row cy that the disc of radius rr (inflated) around q meets,
// from the disc's half-width over the row's band of y (its place in the domain); first > last
// where the disc misses the band.
fn disc_columns(q: vec2<f32>, cy: i32, rr: f32) -> vec2<i32> {
    let cell = sgrid.cell;
    let ay = cy + sgrid.gy0;
    let w = band_half_width(q.y, f32(ay) * cell, f32(ay + 1) * cell, rr);
    if (w < 0.0) {
        return vec2<i32>(1, 0);
    }
    return vec2<i32>(i32(floor((q.x - w) / cell)), i32(floor((q.x + w) / cell))) - sgrid.gx0;
}

// Whether the disc of radius rr (inflated) around q meets column cx of grid row cy: the row
// clip's own arithmetic (disc_columns).
fn cell_meets(q: vec2<f32>, cx: i32, cy: i32, rr: f32) -> bool {
    let cols = disc_columns(q, cy, rr);
    return cols.x <= cx && cx <= cols.y;
}

// (Σ_j m_j W(x − x_j, h_j), Σ_j m_j W |v_j|) over the sheet and its mirror images: depth × ρw
// and its speed-weighted twin at any point (probes, the surface under falling water).
fn gather_mass(x: vec2<f32>) -> vec2<f32> {
    var s = vec2<f32>(0.0);
    for (var k = 0u; k < search_rows(x, radius()); k++) {
        let row = search_row(x, k);
        for (var j = row.span.x; j < row.span.y; j++) {
            let r = distance(row.q, pv[j].xy);
            let hj = mr[j].z;
            if (r < hj) {
                let w = mr[j].x * kernel_w(r, hj);
                s += vec2<f32>(w, w * length(pv[j].zw));
            }
        }
    }
    return s;
}

// The cells of grid row `cy` between columns a and b (inclusive), as [first, end); empty
// outside the grid.
fn cols_cells(a0: i32, b0: i32, cy: i32) -> vec2<u32> {
    if (cy < 0 || cy >= i32(sgrid.ny)) {
        return vec2<u32>(0u, 0u);
    }
    let a = max(a0, 0);
    let b = min(b0, i32(sgrid.nx) - 1);
    if (a > b) {
        return vec2<u32>(0u, 0u);
    }
    let row = u32(cy) * sgrid.nx;
    return vec2<u32>(row + u32(a), row + u32(b) + 1u);
}

// The slots of cells [first, end): from the first's start to the start of the one after.
fn cells_span(cells: vec2<u32>) -> vec2<u32> {
    if (cells.x == cells.y) {
        return vec2<u32>(0u, 0u);
    }
    let first = textureLoad(cell_view, nb_texel(cells.x), 0).x;
    return vec2<u32>(first, textureLoad(cell_view, nb_texel(cells.y), 0).x);
}

// The least fill 1 − Σ V_k W a kernel is given (density.rs' FILL_FLOOR).
const FILL_FLOOR: f32 = 0.25;

// (Σ V_k W, Σ V_k ∂W/∂h) over boundary particles: the density pass's, and forces_views' fill
// 1 − Σ V_k W at the final h, bit for bit the density's.
fn boundary_sums(x: vec2<f32>, h: f32) -> vec2<f32> {
    var s = vec2<f32>(0.0);
    let kc = support(h);
    let rr = inflated(h);
    for (var dy = -1; dy <= 1; dy++) {
        let span = bnd_span(x, dy, h);
        for (var k = span.x; k < span.y; k++) {
            let next = bnd_next(k, span, x, rr);
            if (next != k) {
                k = next - 1u;
                continue;
            }
            if (COUNT) {
                bnd_visited += 1u;
            }
            let b = bnd(k);
            let r = distance(x, b.xy);
            if (r < h) {
                s += b.z * w_dwdh(r, kc);
                if (COUNT) {
                    bnd_accepted += 1u;
                }
            }
        }
    }
    return s;
}

// The boundary particles a particle's searches visited and accepted (COUNT only), into
// Control.census[word] and [word + 1]: 6 for the density pass's evaluations, 8 for forces_walls.
var<private> bnd_visited: u32;
var<private> bnd_accepted: u32;

fn count_boundary(word: u32) {
    atomicAdd(&ctl.census[word], bnd_visited);
    atomicAdd(&ctl.census[word + 1u], bnd_accepted);
}

// The slots of row dy of the 3 × 3 cells of the static boundary grid around p (cells of h_max),
// only those of the cells the disc of radius `reach` can meet, as search_row_within clips the
// sheet's rows, and of those from the first to the last whose particles' box it meets
// (boundary_grid.rs): a boundary particle left out lies at r ≥ reach and would add nothing,
// and the rest keep their order. The disc is often much smaller than the cells.
fn bnd_span(p: vec2<f32>, dy: i32, reach: f32) -> vec2<u32> {
    let o = p - vec2<f32>(prm.borigin_x, prm.borigin_y);
    let c = vec2<i32>(floor(o / prm.bcell));
    let cy = c.y + dy;
    if (cy < 0 || cy >= i32(prm.bny)) {
        return vec2<u32>(0u, 0u);
    }
    let w = band_half_width(o.y, f32(cy) * prm.bcell, f32(cy + 1) * prm.bcell, inflated(reach));
    if (w < 0.0) {
        return vec2<u32>(0u, 0u);
    }
    let a = max(max(i32(floor((o.x - w) / prm.bcell)), c.x - 1), 0);
    let b = min(min(i32(floor((o.x + w) / prm.bcell)), c.x + 1), i32(prm.bnx) - 1);
    // The boxes' corners are rounded outward to 1/65535 of a cell; the f32 arithmetic of the
    // offsets is within the search's slack.
    let rr = inflated(reach) + 2.0 * prm.bcell / 65535.0 + search_slack();
    let row = u32(cy) * prm.bnx;
    var first = 0u;
    var last = -1;
    for (var cx = a; cx <= b; cx++) {
        let t = textureLoad(bstart_view, nb_texel(row + u32(cx)), 0);
        if (bnd_box_meets(t, o, vec2<f32>(f32(cx), f32(cy)), rr)) {
            if (last < a) {
                first = t.x;
            }
            last = cx;
        }
    }
    if (last < a) {
        return vec2<u32>(0u, 0u);
    }
    return vec2<u32>(first, textureLoad(bstart_view, nb_texel(row + u32(last) + 1u), 0).x);
}

// Whether the disc of radius rr around o (from the grid's origin) meets the box of the
// particles of the boundary cell at `corner` (in cells) whose table texel is t: (first, low
// corner, high corner, -), corners as two 16-bit fractions of the side; never where it is empty.
fn bnd_box_meets(t: vec4<u32>, o: vec2<f32>, corner: vec2<f32>, rr: f32) -> bool {
    let lo = (corner + bnd_box_corner(t.y)) * prm.bcell;
    let hi = (corner + bnd_box_corner(t.z)) * prm.bcell;
    if (lo.x > hi.x) {
        return false;
    }
    let gap = max(max(lo - o, o - hi), vec2<f32>(0.0));
    return dot(gap, gap) < rr * rr;
}

// Boundary particles also go in chunks of BND_CHUNK consecutive slots (of the grid's cell
// order, so mostly a run along one wall), each with the box of its particles as f32 bits in the
// grid's table after its cells (boundary_grid.rs). A search's loop over a span passes over a
// chunk whose box lies beyond its support in one iteration: its particles are at r ≥ the
// support and would add nothing, and the rest keep their order.
const BND_CHUNK: u32 = 8u;

// Slot k of `span` itself, or, where k opens a chunk (or the span) whose box the disc of
// radius rr around x misses, the first slot after that chunk (at most the span's end).
fn bnd_next(k: u32, span: vec2<u32>, x: vec2<f32>, rr: f32) -> u32 {
    if (k % BND_CHUNK != 0u && k != span.x) {
        return k;
    }
    let t = textureLoad(bstart_view, nb_texel(prm.bnx * prm.bny + 1u + k / BND_CHUNK), 0);
    let gap = max(max(bitcast<vec2<f32>>(t.xy) - x, x - bitcast<vec2<f32>>(t.zw)), vec2<f32>(0.0));
    if (dot(gap, gap) < rr * rr) {
        return k;
    }
    return min((k / BND_CHUNK + 1u) * BND_CHUNK, span.y);
}

// A box corner of the boundary grid's table, in cells: x in the low 16 bits, y in the high.
fn bnd_box_corner(w: u32) -> vec2<f32> {
    return vec2<f32>(f32(w & 0xffffu), f32(w >> 16u)) / 65535.0;
}

fn shape_contains(s: u32, p: vec2<f32>) -> bool {
    let head = geo(3u * s);
    let bb = geo(3u * s + 1u);
    if (p.x < bb.x || p.y < bb.y || p.x > bb.z || p.y > bb.w) {
        return false;
    }
    let kind = u32(head.x);
    let q = geo(3u * s + 2u);
    if (kind == 0u) {
        return true;
    }
    if (kind == 1u) {
        let d = p - q.xy;
        return dot(d, d) <= q.z * q.z;
    }
    // The even–odd rule over the edges that the band table lists for p's grid row (shape_grid.rs):
    // the others do not straddle p.y, so the count is the same.
    let first = u32(head.y);
    let n = u32(head.z);
    let band = i32(clamp(floor(p.y / prm.shape_cell), 0.0, f32(prm.shape_ny - 1u))) - i32(q.y);
    if (band < 0 || band >= i32(q.z)) {
        return false;
    }
    let at = u32(q.x) + u32(band);
    var inside = false;
    for (var e = shape_word(at); e < shape_word(at + 1u); e++) {
        let i = shape_word(e);
        let a = geo(first + i).xy;
        let b = geo(first + (i + n - 1u) % n).xy;
        if ((a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x) {
            inside = !inside;
        }
    }
    return inside;
}

// Word k of the shape grid (src/gpu/backend/shape_grid.rs), four to a texel of `geo`.
fn shape_word(k: u32) -> u32 {
    let t = geo(prm.shape_words + k / 4u);
    return u32(t[k % 4u]);
}

// The shape of list entry k, and whether it holds the entry's whole cell (a containment test
// there passes).
fn listed_shape(k: u32) -> u32 {
    return shape_word(k) >> 1u;
}

fn listed_whole(k: u32) -> bool {
    return (shape_word(k) & 1u) != 0u;
}

// The word span of the shapes listed for the cell of p: every shape whose outline, grown by the
// guard's clearance, may meet p or that holds p's whole cell, in shape order (empty without
// shapes). A shape test over them is the test over every shape: the others fail it.
fn shapes_near(p: vec2<f32>) -> vec2<u32> {
    if (prm.shape_nx == 0u) {
        return vec2<u32>(0u);
    }
    let c = vec2<i32>(floor(p / prm.shape_cell));
    let cx = u32(clamp(c.x, 0, i32(prm.shape_nx) - 1));
    let cy = u32(clamp(c.y, 0, i32(prm.shape_ny) - 1));
    let cell = cy * prm.shape_nx + cx;
    let lists = prm.shape_nx * prm.shape_ny + 1u;
    return vec2<u32>(lists + shape_word(cell), lists + shape_word(cell + 1u));
}

// How far from an obstacle's outline the guard keeps the water, in spacings
// (integrate.rs' GUARD_CLEARANCE).
const GUARD_CLEARANCE: f32 = 0.3;

// Whether p lies in shape s's bounding box grown by c (cpu::integrate::push_out's prefilter).
fn shape_box_near(s: u32, p: vec2<f32>, c: f32) -> bool {
    let bb = geo(3u * s + 1u);
    return p.x >= bb.x - c && p.y >= bb.y - c && p.x <= bb.z + c && p.y <= bb.w + c;
}

// Nearest point of a shape's outline and the outward normal there (Region::nearest_on_outline).
fn shape_nearest(s: u32, p: vec2<f32>) -> array<vec2<f32>, 2> {
    let head = geo(3u * s);
    let kind = u32(head.x);
    let q = geo(3u * s + 2u);
    if (kind == 1u) {
        let d = p - q.xy;
        var n = vec2<f32>(1.0, 0.0);
        if (dot(d, d) > 0.0) {
            n = normalize(d);
        }
        return array<vec2<f32>, 2>(q.xy + n * q.z, n);
    }
    if (kind == 0u) {
        // Outside a rectangle: the nearest point of its box; inside: out through the nearest
        // side.
        if (p.x < q.x || p.y < q.y || p.x > q.z || p.y > q.w) {
            let c = clamp(p, q.xy, q.zw);
            var n = vec2<f32>(1.0, 0.0);
            if (any(p != c)) {
                n = normalize(p - c);
            }
            return array<vec2<f32>, 2>(c, n);
        }
        var d = p.x - q.x;
        var n = vec2<f32>(-1.0, 0.0);
        if (q.z - p.x < d) {
            d = q.z - p.x;
            n = vec2<f32>(1.0, 0.0);
        }
        if (p.y - q.y < d) {
            d = p.y - q.y;
            n = vec2<f32>(0.0, -1.0);
        }
        if (q.w - p.y < d) {
            d = q.w - p.y;
            n = vec2<f32>(0.0, 1.0);
        }
        return array<vec2<f32>, 2>(p + n * d, n);
    }
    let first = u32(head.y);
    let n = u32(head.z);
    var best = 3.0e38;
    var bq = p;
    var bn = vec2<f32>(1.0, 0.0);
    var twice_area = 0.0;
    for (var i = 0u; i < n; i++) {
        let a = geo(first + i).xy;
        let b = geo(first + (i + 1u) % n).xy;
        twice_area += a.x * b.y - a.y * b.x;
        let ab = b - a;
        let t = clamp(dot(p - a, ab) / max(dot(ab, ab), 1e-30), 0.0, 1.0);
        let c = a + ab * t;
        let d = dot(p - c, p - c);
        if (d < best) {
            best = d;
            bq = c;
            let perp = vec2<f32>(-ab.y, ab.x);
            if (dot(perp, perp) > 0.0) {
                bn = normalize(perp);
            } else {
                bn = vec2<f32>(1.0, 0.0);
            }
        }
    }
    // Outside: from the nearest point to p; inside: the edge's outward normal, to the right of
    // the edge for a counter-clockwise outline (bn is the left one).
    if (any(p != bq) && !shape_contains(s, p)) {
        return array<vec2<f32>, 2>(bq, normalize(p - bq));
    }
    if (twice_area > 0.0) {
        bn = -bn;
    }
    return array<vec2<f32>, 2>(bq, bn);
}

// Manning's n at a point: the last friction zone that contains it, else the scene's n.
fn manning_at(p: vec2<f32>) -> f32 {
    if (ZONES) {
        let near = shapes_near(p);
        for (var w = near.y; w > near.x; w--) {
            let s = listed_shape(w - 1u);
            if (s >= prm.zone_first && s < prm.zone_first + prm.zone_count) {
                if (listed_whole(w - 1u) || shape_contains(s, p)) {
                    return geo(3u * s).w;
                }
            }
        }
    }
    return prm.manning;
}

// Semi-implicit Manning friction over dt (integrate::manning).
fn manning(v: vec2<f32>, depth: f32, n: f32, dt: f32) -> vec2<f32> {
    if (n <= 0.0) {
        return v;
    }
    let d = max(depth, prm.wet_depth);
    return v / (1.0 + dt * prm.gravity * n * n * length(v) / pow(d, 4.0 / 3.0));
}
