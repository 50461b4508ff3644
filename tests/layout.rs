//! Pins the byte layouts that Rust and WGSL share: every `#[repr(C)]` block the host uploads or
//! reads back against the WGSL struct the passes declare for it, as naga lays it out (its
//! reflection of the parsed module, not a reading of the text). For each pair: the total size,
//! and per member, name by name, the byte offset, the size and (for scalars) the scalar type.
//!
//! - `StepParams` (src/gpu/resident.rs), whose first member is `SimParams`
//!   (src/model/params.rs), ↔ `Params` (shaders/common.wgsl, the uniform block);
//! - `Control`, whose first member is `BatchHeader` (src/gpu/resident.rs), ↔ `Control`;
//! - the statistics record, which is no struct on either side: 16 `f32` per record
//!   (`STAT_QUANTITIES` ↔ `NQ` in shaders/stats.wgsl) in `partials: array<f32>`, plus the
//!   `hist: array<atomic<u32>>` histogram the host reads as `u32`.
//!
//! The mapping tables below are the one place where Rust and WGSL names meet. A WGSL member
//! missing from a table, a table entry missing from WGSL, or Rust bytes no table entry covers,
//! fails the test by name; a Rust field missing from a table is also a compile error (each table
//! destructures its struct exhaustively).

use bytemuck::Zeroable;
use freshet::gpu::resident::{
    BatchHeader, Control, StepParams, HIST_BINS, HIST_LO, HIST_PER_OCTAVE, STAT_QUANTITIES,
};
use freshet::model::params::SimParams;
use naga::{ArraySize, Expression, Literal, Module, Scalar, ScalarKind, TypeInner};
use std::collections::BTreeMap;
use std::mem::{offset_of, size_of};

/// One Rust field (or array element) as the table maps it.
#[derive(Debug, Clone)]
struct Field {
    /// The WGSL member it must match.
    wgsl: &'static str,
    /// Its path from the outermost Rust struct (`batch.active`, `pad[0]`).
    rust: String,
    offset: usize,
    size: usize,
    /// `std::any::type_name` of the field (of an element for arrays).
    ty: String,
}

/// What a table says a Rust field maps to.
trait Maps {
    fn fields(self, rust: &str, offset: usize, size: usize, ty: &str) -> Vec<Field>;
}

/// A scalar field: one WGSL member of that name.
impl Maps for &'static str {
    fn fields(self, rust: &str, offset: usize, size: usize, ty: &str) -> Vec<Field> {
        vec![Field {
            wgsl: self,
            rust: rust.to_string(),
            offset,
            size,
            ty: ty.to_string(),
        }]
    }
}

/// An array field (padding): one WGSL member per element, in element order.
impl<const N: usize> Maps for [&'static str; N] {
    fn fields(self, rust: &str, offset: usize, size: usize, ty: &str) -> Vec<Field> {
        // "[u32; 4]" → "u32".
        let elem = ty.trim_start_matches('[').split(';').next().unwrap_or(ty);
        let step = size / N;
        self.iter()
            .enumerate()
            .map(|(i, &wgsl)| Field {
                wgsl,
                rust: format!("{rust}[{i}]"),
                offset: offset + i * step,
                size: step,
                ty: elem.to_string(),
            })
            .collect()
    }
}

/// A nested struct: its own table, moved to where it sits in the outer one.
impl Maps for Vec<Field> {
    fn fields(self, rust: &str, offset: usize, _size: usize, _ty: &str) -> Vec<Field> {
        self.into_iter()
            .map(|f| Field {
                rust: format!("{rust}.{}", f.rust),
                offset: offset + f.offset,
                ..f
            })
            .collect()
    }
}

/// The mapping table of a `#[repr(C)]` struct: `rust_field => wgsl`, where `wgsl` is a member
/// name, an array of member names (one per element) or the table of a nested struct. Every
/// field of the struct must be listed (the pattern below does not compile otherwise).
macro_rules! table {
    ($t:ident { $($f:ident => $w:expr),* $(,)? }) => {{
        #[allow(dead_code)]
        fn exhaustive(v: $t) {
            let $t { $($f: _),* } = v;
        }
        let z: $t = Zeroable::zeroed();
        let mut v: Vec<Field> = Vec::new();
        $(
            v.extend(Maps::fields(
                $w,
                stringify!($f),
                offset_of!($t, $f),
                std::mem::size_of_val(&z.$f),
                std::any::type_name_of_val(&z.$f),
            ));
        )*
        v
    }};
}

/// `SimParams`: the WGSL names are the Rust names.
fn sim_params() -> Vec<Field> {
    table!(SimParams {
        gravity => "gravity",
        water_density => "water_density",
        h0 => "h0",
        h_min => "h_min",
        h_max => "h_max",
        kappa => "kappa",
        spacing => "spacing",
        alpha_visc => "alpha_visc",
        beta_visc => "beta_visc",
        merge_ratio => "merge_ratio",
        momentum_ratio => "momentum_ratio",
        mu => "mu",
        gas_k => "gas_k",
        gas_rho0 => "gas_rho0",
        newton_tol => "newton_tol",
        newton_iters => "newton_iters",
        kernel => "kernel",
        smoothing => "smoothing",
        pressure => "pressure",
        bed => "bed",
        viscosity => "viscosity",
        restraint_on => "restraint_on",
        restraint_strength => "restraint_strength",
        restraint_alpha => "restraint_alpha",
        manning => "manning",
        friction_on => "friction_on",
        cfl => "cfl",
        width => "width",
        height => "height",
        open_edges => "open_edges",
        wet_depth => "wet_depth",
    })
}

/// `StepParams` ↔ `Params`: `SimParams` flattened in front, then the GPU-only members.
/// Padding: Rust `pad` is WGSL `pad0`.
fn step_params() -> Vec<Field> {
    table!(StepParams {
        sim => sim_params(),
        tnx => "tnx",
        tny => "tny",
        tdx => "tdx",
        tdy => "tdy",
        thx => "thx",
        tlx => "tlx",
        thy => "thy",
        tly => "tly",
        bnx => "bnx",
        bny => "bny",
        bcell => "bcell",
        borigin_x => "borigin_x",
        borigin_y => "borigin_y",
        obst_first => "obst_first",
        obst_count => "obst_count",
        out_first => "out_first",
        out_count => "out_count",
        zone_first => "zone_first",
        zone_count => "zone_count",
        shape_cell => "shape_cell",
        shape_nx => "shape_nx",
        shape_ny => "shape_ny",
        shape_words => "shape_words",
        fixed_dt => "fixed_dt",
        substep => "substep",
        rate_floor => "rate_floor",
        max_cells => "max_cells",
        mass_unit => "mass_unit",
        spacing2 => "spacing2",
        n_items => "n_items",
        n_inflows => "n_inflows",
        capacity => "capacity",
        pad => "pad0",
    })
}

/// `BatchHeader`, the first eight words of `Control`. Renamed: Rust `active` is WGSL `running`.
fn batch_header() -> Vec<Field> {
    table!(BatchHeader {
        remaining => "remaining",
        dt => "dt",
        active => "running",
        budget => "budget",
        taken => "taken",
        landed => "landed",
        n_alive => "n_alive",
        n_sheet => "n_sheet",
    })
}

/// `Control` ↔ `Control`: `BatchHeader` flattened in front. WGSL `atomic<u32>` members are
/// plain `u32` to the host; the census array ends the block on a 16-byte boundary.
fn control() -> Vec<Field> {
    table!(Control {
        batch => batch_header(),
        n_prev => "n_prev",
        cell => "cell",
        nx => "nx",
        ny => "ny",
        ncells => "ncells",
        nblocks => "nblocks",
        cfl_last => "cfl_last",
        err => "err",
        rate_bits => "rate_bits",
        accdt_bits => "accdt_bits",
        hmax_bits => "hmax_bits",
        removed => "removed",
        removed_lo => "removed_lo",
        removed_hi => "removed_hi",
        bad_count => "bad_count",
        bad_id => "bad_id",
        bad_kind => "bad_kind",
        bad_x => "bad_x",
        bad_y => "bad_y",
        bad_step => "bad_step",
        stable => "stable",
        t_base => "t_base",
        elapsed => "elapsed",
        next_id => "next_id",
        census => "census",
        gx0 => "gx0",
        gy0 => "gy0",
        lo_x => "lo_x",
        lo_y => "lo_y",
        hi_x => "hi_x",
        hi_y => "hi_y",
        merged => "merged",
        merged_total => "merged_total",
        peak_bits => "peak_bits",
        reach => "reach",
        max_reach => "max_reach",
        pad => "pad_end",
        h_hist => "h_hist",
    })
}

fn parse(name: &str, src: &str) -> Module {
    naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)))
}

fn layouter(module: &Module) -> naga::proc::Layouter {
    let mut l = naga::proc::Layouter::default();
    l.update(module.to_ctx()).expect("WGSL type layouts");
    l
}

/// The Rust name of a WGSL scalar (or atomic scalar) type; None for anything else.
fn scalar_name(inner: &TypeInner) -> Option<String> {
    let s = match *inner {
        TypeInner::Scalar(s) | TypeInner::Atomic(s) => s,
        _ => return None,
    };
    let kind = match s.kind {
        ScalarKind::Float => "f",
        ScalarKind::Uint => "u",
        ScalarKind::Sint => "i",
        _ => return Some(format!("{s:?}")),
    };
    Some(format!("{kind}{}", 8 * s.width))
}

/// Every disagreement between a Rust struct of `rust_size` bytes, described by `table`, and the
/// WGSL struct `wgsl` of `module`.
fn struct_errors(
    module: &Module,
    wgsl: &str,
    rust_type: &str,
    rust_size: usize,
    table: &[Field],
) -> Vec<String> {
    let mut errors = Vec::new();
    let Some(ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(wgsl))
        .map(|(_, t)| t)
    else {
        return vec![format!("no struct {wgsl} in the WGSL module")];
    };
    let TypeInner::Struct { members, span } = &ty.inner else {
        return vec![format!("WGSL {wgsl} is not a struct: {:?}", ty.inner)];
    };
    let l = layouter(module);

    if *span as usize != rust_size {
        errors.push(format!(
            "size: WGSL {wgsl} is {span} bytes, Rust {rust_type} is {rust_size}"
        ));
    }

    // Duplicate names in the table would hide a member.
    let mut by_name: BTreeMap<&str, &Field> = BTreeMap::new();
    for f in table {
        if let Some(g) = by_name.insert(f.wgsl, f) {
            errors.push(format!(
                "table: WGSL {wgsl}.{} is mapped twice ({} and {})",
                f.wgsl, g.rust, f.rust
            ));
        }
    }

    // WGSL → Rust, name by name.
    for m in members {
        let name = m.name.as_deref().unwrap_or("<unnamed>");
        let m_size = l[m.ty].size as usize;
        let Some(f) = by_name.get(name) else {
            errors.push(format!(
                "WGSL {wgsl}.{name} (offset {}, {m_size} bytes) has no Rust counterpart in {rust_type}'s table",
                m.offset
            ));
            continue;
        };
        if m.offset as usize != f.offset {
            errors.push(format!(
                "offset: WGSL {wgsl}.{name} at {}, Rust {rust_type}.{} at {}",
                m.offset, f.rust, f.offset
            ));
        }
        if m_size != f.size {
            errors.push(format!(
                "size: WGSL {wgsl}.{name} is {m_size} bytes, Rust {rust_type}.{} is {}",
                f.rust, f.size
            ));
        }
        if let Some(s) = scalar_name(&module.types[m.ty].inner) {
            if s != f.ty {
                errors.push(format!(
                    "type: WGSL {wgsl}.{name} is {s}, Rust {rust_type}.{} is {}",
                    f.rust, f.ty
                ));
            }
        }
    }

    // Rust → WGSL: table entries naming no member.
    for f in table {
        if !members.iter().any(|m| m.name.as_deref() == Some(f.wgsl)) {
            errors.push(format!(
                "Rust {rust_type}.{} (offset {}) maps to {wgsl}.{}, which WGSL does not have",
                f.rust, f.offset, f.wgsl
            ));
        }
    }

    // The table covers every Rust byte exactly once (no field left out, none overlapping).
    let mut sorted: Vec<&Field> = table.iter().collect();
    sorted.sort_by_key(|f| f.offset);
    let mut at = 0;
    let mut prev = "the start";
    for f in &sorted {
        if f.offset > at {
            errors.push(format!(
                "Rust {rust_type} bytes {at}..{} (after {prev}) are in no table entry",
                f.offset
            ));
        } else if f.offset < at {
            errors.push(format!(
                "Rust {rust_type}.{} at {} overlaps {prev}, which ends at {at}",
                f.rust, f.offset
            ));
        }
        at = at.max(f.offset + f.size);
        prev = &f.rust;
    }
    if at < rust_size {
        errors.push(format!(
            "Rust {rust_type} bytes {at}..{rust_size} (after {prev}) are in no table entry"
        ));
    }
    errors
}

/// Errors of the parameter and control blocks in one module.
fn block_errors(module: &Module) -> Vec<String> {
    let mut e = struct_errors(
        module,
        "Params",
        "StepParams",
        size_of::<StepParams>(),
        &step_params(),
    );
    // SimParams is exactly the front of Params: the members the SimParams table names, with
    // SimParams' own offsets, and Params' next member where SimParams ends.
    if offset_of!(StepParams, sim) != 0 {
        e.push(format!(
            "StepParams.sim is at {}, not 0",
            offset_of!(StepParams, sim)
        ));
    }
    if let Some(TypeInner::Struct { members, .. }) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("Params"))
        .map(|(_, t)| &t.inner)
    {
        let sim = sim_params();
        match members.get(sim.len()) {
            Some(next) if next.offset as usize == size_of::<SimParams>() => {}
            next => e.push(format!(
                "SimParams is {} bytes ({} members), but WGSL Params' member {} is {:?}",
                size_of::<SimParams>(),
                sim.len(),
                sim.len(),
                next.map(|m| (m.name.as_deref(), m.offset))
            )),
        }
        for (f, m) in sim.iter().zip(members) {
            if m.name.as_deref() != Some(f.wgsl) || m.offset as usize != f.offset {
                e.push(format!(
                    "SimParams.{} at {} is not WGSL Params' member in its place: {:?} at {}",
                    f.rust,
                    f.offset,
                    m.name.as_deref(),
                    m.offset
                ));
            }
        }
    }
    e.extend(struct_errors(
        module,
        "Control",
        "Control",
        size_of::<Control>(),
        &control(),
    ));
    e
}

fn constant<'a>(module: &'a Module, name: &str) -> Option<&'a Literal> {
    let (_, c) = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))?;
    match &module.global_expressions[c.init] {
        Expression::Literal(l) => Some(l),
        _ => None,
    }
}

fn global<'a>(module: &'a Module, name: &str) -> Option<&'a TypeInner> {
    let (_, g) = module
        .global_variables
        .iter()
        .find(|(_, g)| g.name.as_deref() == Some(name))?;
    Some(&module.types[g.ty].inner)
}

/// Errors of the statistics record and histogram (stats.wgsl): no struct on either side, so the
/// record is pinned by its length, element type and stride.
fn stats_errors(module: &Module) -> Vec<String> {
    let mut e = Vec::new();
    let f32_ = Scalar::F32;
    let record_bytes = STAT_QUANTITIES as usize * size_of::<f32>();
    match constant(module, "NQ") {
        Some(&Literal::U32(n)) if n == STAT_QUANTITIES => {}
        c => e.push(format!(
            "stats: WGSL const NQ is {c:?}, Rust STAT_QUANTITIES is {STAT_QUANTITIES}"
        )),
    }
    match constant(module, "HIST_BINS") {
        Some(&Literal::U32(n)) if n == HIST_BINS => {}
        c => e.push(format!(
            "stats: WGSL const HIST_BINS is {c:?}, Rust HIST_BINS is {HIST_BINS}"
        )),
    }
    for (name, rust) in [("HIST_LO", HIST_LO), ("HIST_PER_OCTAVE", HIST_PER_OCTAVE)] {
        match constant(module, name) {
            Some(&Literal::F32(x)) if x as f64 == rust => {}
            c => e.push(format!("stats: WGSL const {name} is {c:?}, Rust {rust}")),
        }
    }
    // One record per workgroup lane in the reduction: array<array<f32, NQ>, 64>.
    let l = layouter(module);
    match global(module, "red") {
        Some(&TypeInner::Array { base, .. }) => match module.types[base].inner {
            TypeInner::Array {
                base: elem,
                size: ArraySize::Constant(n),
                stride,
            } if module.types[elem].inner == TypeInner::Scalar(f32_)
                && n.get() == STAT_QUANTITIES
                && stride as usize == size_of::<f32>()
                && l[base].size as usize == record_bytes => {}
            ref t => e.push(format!(
                "stats: WGSL red's record is {t:?} ({} bytes), Rust reads {STAT_QUANTITIES} f32 ({record_bytes} bytes)",
                l[base].size
            )),
        },
        t => e.push(format!("stats: WGSL red is {t:?}")),
    }
    // The records as the host reads them back: f32 words, STAT_QUANTITIES per record.
    match global(module, "partials") {
        Some(&TypeInner::Array {
            base,
            size: ArraySize::Dynamic,
            stride,
        }) if module.types[base].inner == TypeInner::Scalar(f32_)
            && stride as usize == size_of::<f32>() => {}
        t => e.push(format!(
            "stats: WGSL partials is {t:?}, Rust reads records of f32 words"
        )),
    }
    match global(module, "hist") {
        Some(&TypeInner::Array {
            base,
            size: ArraySize::Dynamic,
            stride,
        }) if module.types[base].inner == TypeInner::Atomic(Scalar::U32)
            && stride as usize == size_of::<u32>() => {}
        t => e.push(format!(
            "stats: WGSL hist is {t:?}, Rust reads {HIST_BINS} u32 words"
        )),
    }
    e
}

/// Every layout error of the modules: the blocks in each (they come from the shared header), the
/// statistics record in stats.wgsl. Equal errors of several modules are reported once.
fn layout_errors(sources: &[(&str, String)]) -> Vec<String> {
    let mut seen: BTreeMap<String, Vec<&str>> = BTreeMap::new();
    let mut stats = false;
    for (name, src) in sources {
        let module = parse(name, src);
        let mut e = block_errors(&module);
        if *name == "stats.wgsl" {
            stats = true;
            e.extend(stats_errors(&module));
        }
        for msg in e {
            seen.entry(msg).or_default().push(name);
        }
    }
    let mut out: Vec<String> = seen
        .into_iter()
        .map(|(msg, names)| format!("{msg} [{}]", names.join(", ")))
        .collect();
    if !stats {
        out.push("no stats.wgsl among the shader sources".into());
    }
    out
}

fn sources() -> Vec<(&'static str, String)> {
    freshet::gpu::shader_sources()
}

#[test]
fn rust_and_wgsl_layouts_agree() {
    let errors = layout_errors(&sources());
    assert!(
        errors.is_empty(),
        "Rust and WGSL layouts disagree:\n  {}",
        errors.join("\n  ")
    );
}

/// The sources with `from` replaced by `to` in every module (the shared header is in each);
/// `from` must occur.
fn mutated(from: &str, to: &str) -> Vec<(&'static str, String)> {
    sources()
        .into_iter()
        .map(|(name, src)| {
            assert!(src.contains(from), "{name}: no {from:?} to mutate");
            (name, src.replacen(from, to, 1))
        })
        .collect()
}

fn assert_caught(what: &str, sources: &[(&str, String)], expect: &[&str]) {
    let errors = layout_errors(sources);
    eprintln!("{what}:\n  {}", errors.join("\n  "));
    for x in expect {
        assert!(
            errors.iter().any(|e| e.contains(x)),
            "{what}: no error mentions {x:?}; errors: {errors:#?}"
        );
    }
}

/// The check is not vacuous: swapping two members of a WGSL block moves both offsets.
#[test]
fn a_swap_of_two_wgsl_members_is_caught() {
    assert_caught(
        "Params: gravity and water_density swapped",
        &mutated(
            "    gravity: f32,\n    water_density: f32,\n",
            "    water_density: f32,\n    gravity: f32,\n",
        ),
        &[
            "offset: WGSL Params.gravity at 4, Rust StepParams.sim.gravity at 0",
            "offset: WGSL Params.water_density at 0",
        ],
    );
    assert_caught(
        "Control: bad_id and bad_kind swapped",
        &mutated(
            "    bad_id: u32,\n    bad_kind: u32,\n",
            "    bad_kind: u32,\n    bad_id: u32,\n",
        ),
        &[
            "offset: WGSL Control.bad_id",
            "offset: WGSL Control.bad_kind",
        ],
    );
    assert_caught(
        "Params: tnx and tdx swapped (u32 and f32)",
        &mutated(
            "    tnx: u32,\n    tny: u32,\n    tdx: f32,\n",
            "    tdx: f32,\n    tny: u32,\n    tnx: u32,\n",
        ),
        &["offset: WGSL Params.tnx", "offset: WGSL Params.tdx"],
    );
}

/// A member on one side only is named.
#[test]
fn a_member_on_one_side_only_is_caught() {
    assert_caught(
        "Params: pad0 removed from WGSL",
        &mutated(
            "    capacity: u32,\n    pad0: u32,\n",
            "    capacity: u32,\n",
        ),
        &[
            &format!(
                "Rust StepParams.pad (offset {}) maps to Params.pad0, which WGSL does not have",
                offset_of!(StepParams, pad)
            ),
            &format!(
                "size: WGSL Params is {} bytes, Rust StepParams is {}",
                size_of::<StepParams>() - 4,
                size_of::<StepParams>()
            ),
        ],
    );
    assert_caught(
        "Control: extra WGSL member",
        &mutated(
            "    next_id: u32,\n",
            "    next_id: u32,\n    extra: u32,\n",
        ),
        &["WGSL Control.extra (offset", "size: WGSL Control"],
    );
    assert_caught(
        "Params: a member's type changed",
        &mutated(
            "    capacity: u32,\n    pad0: u32,\n",
            "    capacity: u32,\n    pad0: f32,\n",
        ),
        &["type: WGSL Params.pad0 is f32, Rust StepParams.pad is u32"],
    );
    assert_caught(
        "stats: record length changed",
        &sources()
            .into_iter()
            .map(|(name, src)| {
                (
                    name,
                    src.replacen("const NQ: u32 = 16u;", "const NQ: u32 = 17u;", 1),
                )
            })
            .collect::<Vec<_>>(),
        &["stats: WGSL const NQ is Some(U32(17))"],
    );
    // A Rust field the table leaves out (the table is the Rust side's only reflection).
    let mut table = control();
    table.retain(|f| f.rust != "stable");
    let (name, src) = &sources()[0];
    let module = parse(name, src);
    let errors = struct_errors(&module, "Control", "Control", size_of::<Control>(), &table);
    eprintln!("table without stable:\n  {}", errors.join("\n  "));
    assert!(errors
        .iter()
        .any(|e| e.contains("WGSL Control.stable (offset 112, 4 bytes) has no Rust counterpart")));
    assert!(errors
        .iter()
        .any(|e| e.contains("Rust Control bytes 112..116 (after bad_step) are in no table entry")));
}
