//! The scene file as written by the user: TOML, every table `deny_unknown_fields`, every default
//! in this one file. Coordinates are the terrain's own (world) coordinates: metres in the DEM's
//! projection for real terrain, from (0, 0) for procedural terrain.
//!
//! These structs are kept flat (no internally tagged enums) so that serde reports every error at
//! the exact key, with line and column.

use crate::model::kernels::KernelKind;
use crate::model::params::{Bed, Pressure, Smoothing, Viscosity};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// Short name; the run directory is `<name>-<yyyymmdd-hhmmss>`. Defaults to the file stem.
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    pub terrain: TerrainSpec,
    #[serde(default)]
    pub particles: ParticlesSpec,
    #[serde(default)]
    pub model: ModelSpec,
    #[serde(default)]
    pub time: TimeSpec,
    #[serde(default)]
    pub boundary: BoundarySpec,
    #[serde(default)]
    pub output: OutputSpec,
    #[serde(default)]
    pub friction: FrictionSpec,
    #[serde(default)]
    pub water: Vec<WaterSpec>,
    #[serde(default)]
    pub inflow: Vec<InflowSpec>,
    #[serde(default)]
    pub outflow: Vec<OutflowSpec>,
    #[serde(default)]
    pub obstacle: Vec<ObstacleSpec>,
    #[serde(default)]
    pub gauge: Vec<GaugeSpec>,
    /// How `freshet render` draws the scene (camera, filter, water colour); ignored by `run`.
    #[serde(default)]
    pub render: RenderSpec,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerrainKind {
    /// H = base.
    Flat,
    /// H = base + slope · (x, y).
    Slope,
    /// Paraboloid H = bowl_depth · (r²/bowl_radius² − 1) around `center` (Thacker's bowl).
    Bowl,
    /// Parabolic ridge across x: H = max(0, ridge_height − ridge_curvature (x − ridge_x)²)
    /// (the SWASHES lake-at-rest bed).
    Ridge,
    /// Seeded fractal value noise (fBm), like the paper's Unity terrain.
    Noise,
    /// A DEM file: ESRI ASCII `.asc`, GeoTIFF `.tif`, 16-bit PNG `.png`, NumPy `.npz`.
    File,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NoDataPolicy {
    /// NoData cells become walls (static boundary particles along their edge).
    #[default]
    Wall,
    /// Any NoData cell is an error.
    Refuse,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainSpec {
    pub kind: TerrainKind,
    /// Procedural: extent [Lx, Ly] in metres.
    #[serde(default)]
    pub size: Option<[f64; 2]>,
    /// Procedural: grid spacing of the sampled heightfield (m). PNG: cell size (m).
    #[serde(default)]
    pub cell: Option<f64>,
    #[serde(default)]
    pub base: f64,
    #[serde(default)]
    pub slope: Option<[f64; 2]>,
    #[serde(default)]
    pub center: Option<[f64; 2]>,
    #[serde(default)]
    pub bowl_depth: Option<f64>,
    #[serde(default)]
    pub bowl_radius: Option<f64>,
    #[serde(default)]
    pub ridge_x: Option<f64>,
    #[serde(default)]
    pub ridge_height: Option<f64>,
    #[serde(default)]
    pub ridge_curvature: Option<f64>,
    /// Noise: peak-to-peak amplitude (m), feature size of the first octave (m), octaves, seed.
    #[serde(default)]
    pub amplitude: Option<f64>,
    #[serde(default)]
    pub feature: Option<f64>,
    #[serde(default)]
    pub octaves: Option<u32>,
    #[serde(default)]
    pub seed: Option<u64>,
    /// Gaussian bumps (positive height) and pits (negative height) added to procedural terrain.
    #[serde(default)]
    pub bumps: Vec<BumpSpec>,
    /// File: path, relative to the scene file, or `data:REL` under `$FRESHET_DATA`.
    #[serde(default)]
    pub path: Option<String>,
    #[serde(default)]
    pub nodata: NoDataPolicy,
    /// PNG: metres per grey level and the height of grey level 0.
    #[serde(default)]
    pub height_scale: Option<f64>,
    #[serde(default)]
    pub height_offset: Option<f64>,
    /// NPZ: the array name of the elevations.
    #[serde(default)]
    pub array: Option<String>,
    /// Optional crop of a DEM, [xmin, ymin, xmax, ymax] in world coordinates.
    #[serde(default)]
    pub crop: Option<[f64; 4]>,
    /// File: the EPSG code of the DEM's coordinate system where the file does not state one
    /// (the Zürich GeoTIFF has no GeoKeys: 21781, Swiss LV03). Written into every GeoTIFF.
    #[serde(default)]
    pub epsg: Option<u16>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BumpSpec {
    pub center: [f64; 2],
    pub radius: f64,
    pub height: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlesSpec {
    /// Initial particle spacing Δx (m). Particle mass is ρw · depth · Δx².
    #[serde(default = "d_spacing")]
    pub spacing: f64,
    /// Kernel support radius as a multiple of the spacing: h0 = h_factor · Δx (paper: 2.66).
    #[serde(default = "d_h_factor")]
    pub h_factor: f64,
    /// Bounds on the variable smoothing length, as multiples of h0.
    #[serde(default = "d_h_min")]
    pub h_min: f64,
    #[serde(default = "d_h_max")]
    pub h_max: f64,
    /// Refuse scenes that would need more particles than this (initial + all inflow).
    #[serde(default = "d_max_particles")]
    pub max_particles: u64,
}

fn d_spacing() -> f64 {
    0.05
}
fn d_h_factor() -> f64 {
    2.66
}
fn d_h_min() -> f64 {
    0.25
}
fn d_h_max() -> f64 {
    3.0
}
fn d_max_particles() -> u64 {
    4_000_000
}

impl Default for ParticlesSpec {
    fn default() -> Self {
        ParticlesSpec {
            spacing: d_spacing(),
            h_factor: d_h_factor(),
            h_min: d_h_min(),
            h_max: d_h_max(),
            max_particles: d_max_particles(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    #[serde(default)]
    pub kernel: KernelKind,
    #[serde(default)]
    pub smoothing: Smoothing,
    #[serde(default)]
    pub pressure: Pressure,
    #[serde(default)]
    pub bed: Bed,
    /// Support of the kernel through which the particles see the bed, in multiples of h0
    /// (`Heightfield::smoothed`); 0 samples the DEM as it is. Default: 1 with the balanced bed,
    /// 0 with the analytic one.
    #[serde(default)]
    pub bed_smoothing: Option<f64>,
    #[serde(default)]
    pub viscosity: Viscosity,
    /// Monaghan's α for `artificial`; the scale of the Lax–Friedrichs flux for `lax_friedrichs`.
    #[serde(default = "d_alpha")]
    pub alpha: f64,
    /// Monaghan's β of `artificial`: the term quadratic in the approach speed, which stops
    /// supercritical sheets from running through one another (Monaghan 1992). Default 2α.
    #[serde(default)]
    pub beta: Option<f64>,
    /// A particle overrun by one at least this many times heavier is absorbed into it
    /// (docs/architecture.md §4.13); 0 turns it off.
    #[serde(default = "d_merge_ratio")]
    pub merge_ratio: f64,
    /// Between particles whose masses differ by more than this factor, the balanced bed's depth
    /// gradient is blended into the momentum-conserving pressure pair, fully at 10× it
    /// (docs/architecture.md §4.6); 0 turns it off.
    #[serde(default = "d_momentum_ratio")]
    pub momentum_ratio: f64,
    /// τ (s) of the still-water form of the balanced bed (docs/architecture.md §4.6): each
    /// particle's rest level follows its level over this time, and where the water is still
    /// against the bed the surface gradient is the exact gradient of the water's energy about
    /// those levels, which keeps a lake at rest stable. A lake whose level changes at w m/s is
    /// measured from a level w τ behind. 0 turns it off (the pair sum alone, as before).
    #[serde(default = "d_rest_time")]
    pub rest_time: f64,
    /// Dynamic viscosity μ of `viscosity = "paper"` (Table 1: 0.1).
    #[serde(default = "d_mu")]
    pub mu: f64,
    /// Gas constant k of `pressure = "gas"` (Table 1: 10) and its rest density ρ0 (kg/m²).
    #[serde(default = "d_gas_k")]
    pub gas_k: f64,
    #[serde(default = "d_rho0")]
    pub gas_rho0: f64,
    /// Newton solve of density and smoothing length: relative tolerance, most iterations.
    #[serde(default = "d_newton_tol")]
    pub newton_tol: f64,
    #[serde(default = "d_newton_iters")]
    pub newton_iters: u32,
    #[serde(default = "d_g")]
    pub gravity: f64,
    #[serde(default = "d_rho_w")]
    pub water_density: f64,
    #[serde(default)]
    pub restraint: RestraintSpec,
    /// The geometric guard behind the obstacles' boundary particles: a particle found inside an
    /// obstacle after the drift, or within 0.3 Δx of its outline, is put back 0.3 Δx out from it
    /// (`cpu::integrate::GUARD_CLEARANCE`). `false` leaves the boundary
    /// particles alone to stop the water (to measure them: `freshet paper fig9`).
    #[serde(default = "d_true")]
    pub obstacle_guard: bool,
}

fn d_alpha() -> f64 {
    0.3
}
fn d_merge_ratio() -> f64 {
    100.0
}
fn d_momentum_ratio() -> f64 {
    10.0
}
fn d_rest_time() -> f64 {
    120.0
}
fn d_mu() -> f64 {
    0.1
}
fn d_gas_k() -> f64 {
    10.0
}
fn d_rho0() -> f64 {
    1000.0
}
fn d_newton_tol() -> f64 {
    1e-3
}
fn d_newton_iters() -> u32 {
    8
}
fn d_g() -> f64 {
    9.81
}
fn d_rho_w() -> f64 {
    1000.0
}

impl Default for ModelSpec {
    fn default() -> Self {
        toml::from_str("").expect("model defaults")
    }
}

/// The paper's terrain-difference restraint (eqs 11–12). See `model::restraint` for the reading
/// of the equations that freshet implements.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestraintSpec {
    #[serde(default)]
    pub enabled: bool,
    /// Dimensionless strength β.
    #[serde(default = "d_strength")]
    pub strength: f64,
    /// The paper's α: stencil half-width h_D = α h0 (ρ0/ρ)^½ (paper: 0.5).
    #[serde(default = "d_stencil")]
    pub alpha: f64,
}

fn d_strength() -> f64 {
    1.0
}
fn d_stencil() -> f64 {
    0.5
}

impl Default for RestraintSpec {
    fn default() -> Self {
        RestraintSpec {
            enabled: false,
            strength: d_strength(),
            alpha: d_stencil(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    /// Simulated duration (s).
    #[serde(default = "d_end")]
    pub end: f64,
    /// Fixed step (s); absent means adaptive (CFL).
    #[serde(default)]
    pub dt: Option<f64>,
    /// Courant number C of the adaptive step dt = C · min h/(c + |v|).
    #[serde(default = "d_cfl")]
    pub cfl: f64,
    /// A fixed dt that breaks the CFL bound mid-run is sub-stepped when true, else the run stops.
    #[serde(default)]
    pub substep: bool,
    /// Interval between output frames (s): stats, gauges, max depth.
    #[serde(default = "d_output_every")]
    pub output_every: f64,
    /// Times (s) at which depth fields are written to `fields/depth_<t>.asc`.
    #[serde(default)]
    pub fields: Vec<f64>,
}

fn d_end() -> f64 {
    10.0
}
fn d_cfl() -> f64 {
    0.3
}
fn d_output_every() -> f64 {
    0.5
}

impl Default for TimeSpec {
    fn default() -> Self {
        toml::from_str("").expect("time defaults")
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Edge {
    /// Reflecting wall (mirror particles).
    #[default]
    Wall,
    /// Water that crosses the edge leaves the domain and is counted as outflow.
    Open,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    #[serde(default)]
    pub west: Edge,
    #[serde(default)]
    pub east: Edge,
    #[serde(default)]
    pub south: Edge,
    #[serde(default)]
    pub north: Edge,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Cell size of the depth fields and the max-depth raster; default: the terrain's grid.
    #[serde(default)]
    pub field_cell: Option<f64>,
    /// Depth (m) below which a cell counts as dry (max-depth raster, fronts).
    #[serde(default = "d_wet")]
    pub wet_depth: f64,
    /// Write the flood rasters: largest depth, largest speed, highest level and arrival time
    /// (`max_depth`, `max_speed`, `max_stage`, `arrival_time`, each `.asc`, `.tif`, `.png`).
    #[serde(default = "d_true", alias = "max_depth")]
    pub rasters: bool,
    /// Depth (m) the arrival time waits for.
    #[serde(default = "d_arrival")]
    pub arrival_depth: f64,
    /// Draw each raster as a PNG map over the hillshade.
    #[serde(default = "d_true")]
    pub maps: bool,
    /// Files the depth fields at `time.fields` are written as: "asc", "geotiff" or "both".
    #[serde(default)]
    pub format: crate::report::raster::Format,
    /// Name of the reference model whose peaks gauges carry as `reference_peak`.
    #[serde(default)]
    pub reference_model: Option<String>,
}

fn d_arrival() -> f64 {
    0.01
}

fn d_wet() -> f64 {
    1e-4
}
fn d_true() -> bool {
    true
}

impl Default for OutputSpec {
    fn default() -> Self {
        toml::from_str("").expect("output defaults")
    }
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionSpec {
    /// Manning's n everywhere (s/m^⅓); 0 = no friction.
    #[serde(default)]
    pub manning: f64,
    /// Polygons with their own n (the last zone containing a point wins).
    #[serde(default)]
    pub zone: Vec<FrictionZoneSpec>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionZoneSpec {
    pub region: RegionSpec,
    pub manning: f64,
}

/// Exactly one of `rect`, `circle`, `polygon`, `file`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionSpec {
    /// [xmin, ymin, xmax, ymax]
    #[serde(default)]
    pub rect: Option<[f64; 4]>,
    /// [cx, cy, radius]
    #[serde(default)]
    pub circle: Option<[f64; 3]>,
    #[serde(default)]
    pub polygon: Option<Vec<[f64; 2]>>,
    /// A CSV polygon, one `x,y` vertex a line (a header line is skipped).
    #[serde(default)]
    pub file: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaterSpec {
    pub region: RegionSpec,
    /// Water depth (m), or ...
    #[serde(default)]
    pub depth: Option<f64>,
    /// ... a surface level η (m): depth = η − H where positive. The surface may be tilted and
    /// curved: η(x) = level + level_slope · (x − level_center) − level_curvature |x − level_center|²
    /// (Thacker's initial surfaces).
    #[serde(default)]
    pub level: Option<f64>,
    #[serde(default)]
    pub level_center: [f64; 2],
    #[serde(default)]
    pub level_slope: [f64; 2],
    #[serde(default)]
    pub level_curvature: f64,
    #[serde(default)]
    pub velocity: [f64; 2],
    /// Start the particles this high (m) above the terrain: they fall and join the sheet.
    #[serde(default)]
    pub drop_height: f64,
    /// Adjust the masses so that the SPH depth equals the stated depth at every particle (a lake
    /// starts at rest; `cpu::balance`). Default: on for a still, flat `level` (a lake at rest by
    /// definition), off otherwise. The volume arrived at is reported against the one asked for.
    #[serde(default)]
    pub balance: Option<bool>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InflowSpec {
    pub region: RegionSpec,
    /// Constant discharge Q (m³/s), or ...
    #[serde(default)]
    pub discharge: Option<f64>,
    /// ... a hydrograph CSV of `t,Q` rows (s, m³/s), linear in between.
    #[serde(default)]
    pub hydrograph: Option<String>,
    /// Depth (m) one emitted particle represents: its volume is depth · Δx².
    #[serde(default = "d_emit_depth")]
    pub emit_depth: f64,
    #[serde(default)]
    pub velocity: [f64; 2],
}

fn d_emit_depth() -> f64 {
    0.1
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutflowSpec {
    pub region: RegionSpec,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleKind {
    Cylinder,
    Box,
    Polygon,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    pub kind: ObstacleKind,
    /// Cylinder: centre and radius.
    #[serde(default)]
    pub center: Option<[f64; 2]>,
    #[serde(default)]
    pub radius: Option<f64>,
    /// Box: [xmin, ymin, xmax, ymax].
    #[serde(default)]
    pub rect: Option<[f64; 4]>,
    /// Polygon: vertices, or CSV files (a glob over file names is allowed: `houses/*.csv`).
    #[serde(default)]
    pub vertices: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    pub files: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaugeSpec {
    pub name: String,
    pub at: [f64; 2],
    /// What the point is called in a report (e.g. the survey's point id).
    #[serde(default)]
    pub label: Option<String>,
    /// The observed peak water level (stage, m), compared in `gauges_summary.csv`.
    #[serde(default)]
    pub observed_peak: Option<f64>,
    /// A reference model's peak stage at the point (`output.reference_model` names it).
    #[serde(default)]
    pub reference_peak: Option<f64>,
}

/// What a rendered frame looks like (`freshet render`, `freshet run --frames`). Points are in the
/// scene's coordinates (as regions are); heights in metres of the terrain. Flags given on the
/// command line win over these keys.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderSpec {
    /// Camera position [x, y, z]; default: framed on the terrain from the south-south-west.
    #[serde(default)]
    pub eye: Option<[f64; 3]>,
    /// The point the camera looks at [x, y, z]; default: the middle of the terrain.
    #[serde(default)]
    pub target: Option<[f64; 3]>,
    /// Vertical field of view (degrees).
    #[serde(default = "d_fov")]
    pub fov: f64,
    /// Degrees the camera turns about the target (anticlockwise seen from above) over the run.
    #[serde(default)]
    pub orbit: f64,
    /// Vertical exaggeration of terrain and water (1: true scale).
    #[serde(default = "d_one")]
    pub exaggeration: f64,
    /// Bilateral filter iterations on the particle depth (paper: several; 0: unfiltered).
    #[serde(default = "d_filter_iterations")]
    pub filter_iterations: u32,
    /// Sphere radius of a particle, in particle spacings.
    #[serde(default = "d_particle_radius")]
    pub particle_radius: f64,
    /// Height (m) obstacles are drawn to above the highest ground under them (in the model
    /// they are walls of any height).
    #[serde(default = "d_obstacle_height")]
    pub obstacle_height: f64,
    /// Frames per second of the assembled video.
    #[serde(default = "d_fps")]
    pub fps: f64,
    /// A camera path instead of `eye`/`target`/`orbit`: the camera passes through each
    /// keyframe's eye and target at its simulated time, linearly in between, and holds before
    /// the first and after the last.
    #[serde(default)]
    pub keyframe: Vec<KeyframeSpec>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyframeSpec {
    /// Simulated time (s).
    pub t: f64,
    pub eye: [f64; 3],
    pub target: [f64; 3],
}

fn d_fov() -> f64 {
    40.0
}
fn d_one() -> f64 {
    1.0
}
fn d_filter_iterations() -> u32 {
    3
}
fn d_particle_radius() -> f64 {
    1.0
}
fn d_obstacle_height() -> f64 {
    3.0
}
fn d_fps() -> f64 {
    25.0
}

impl Default for RenderSpec {
    fn default() -> Self {
        toml::from_str("").expect("render defaults")
    }
}
