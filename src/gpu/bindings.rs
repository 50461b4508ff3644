//! Which bindings each entry point uses, read from the WGSL with naga (no device needed).
//!
//! Every pass is compiled with the one binding table of `shaders/common.wgsl` (a uniform block,
//! 19 storage buffers and the textures of the static, neighbour and cell views), but a
//! pipeline's layout holds only the bindings its entry point uses. That keeps every pipeline
//! within WebGPU's default of 8 storage buffers per stage (GL adapters give 16, Metal and some
//! mobile and integrated adapters less than Vulkan's hundreds), and it is what the device is
//! asked for: [`BindingPlan::storage_per_stage`], not the adapter's maximum.

use std::collections::BTreeMap;
use std::sync::OnceLock;

/// What a `@group(0)` binding is, read from its WGSL type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Uniform,
    Storage,
    /// A `texture_2d<f32>` or `texture_2d<u32>` read with `textureLoad` (the neighbour and cell
    /// views).
    Texture {
        uint: bool,
    },
    /// A `texture_storage_2d<rgba32float | rgba32uint, write>` (a view's writer).
    StorageTexture {
        uint: bool,
    },
}

/// The bindings one entry point uses: bit b of `group0` is `@group(0) @binding(b)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Usage {
    pub group0: u32,
    /// Bit b: `@group(1) @binding(b)` (the probe's points).
    pub group1: u32,
    /// Storage buffers among them (the rest are the uniform parameter block).
    pub storage: u32,
}

/// The usage of every entry point of every pass, and the distinct layouts they need.
#[derive(Debug)]
pub struct BindingPlan {
    /// (file, entry point) → index into `slots`.
    by_entry: BTreeMap<(String, String), usize>,
    /// One bind-group layout per distinct usage.
    pub slots: Vec<Usage>,
    /// What each `@group(0)` binding of the shared table is.
    pub kinds: BTreeMap<u32, Kind>,
    /// The largest storage-buffer count of any entry point, and which one it is.
    pub storage_per_stage: u32,
    pub widest: (&'static str, String),
}

impl BindingPlan {
    /// The layout slot of `entry` in `file`; panics on a name the shaders lack (a programming
    /// error the GPU tests catch at once).
    pub fn slot(&self, file: &str, entry: &str) -> usize {
        *self
            .by_entry
            .get(&(file.to_string(), entry.to_string()))
            .unwrap_or_else(|| panic!("{file} has no entry point {entry}"))
    }
}

/// The plan, computed once per process from the shaders as compiled.
pub fn plan() -> &'static BindingPlan {
    static PLAN: OnceLock<BindingPlan> = OnceLock::new();
    PLAN.get_or_init(|| {
        let mut by_entry = BTreeMap::new();
        let mut slots: Vec<Usage> = Vec::new();
        let mut widest = ("", String::new());
        let mut most = 0;
        let mut kinds = BTreeMap::new();
        for (file, src) in super::shader_sources() {
            let (entries, file_kinds) = reflect(file, &src);
            kinds.extend(file_kinds);
            for (entry, usage) in entries {
                if usage.storage > most {
                    most = usage.storage;
                    widest = (file, entry.clone());
                }
                let slot = slots.iter().position(|u| *u == usage).unwrap_or_else(|| {
                    slots.push(usage);
                    slots.len() - 1
                });
                by_entry.insert((file.to_string(), entry), slot);
            }
        }
        BindingPlan {
            by_entry,
            slots,
            kinds,
            storage_per_stage: most,
            widest,
        }
    })
}

/// One assembled pass parsed and validated by naga (panics with the error: the shaders ship with
/// the binary, so a failure is a programming error the tests catch).
fn validated(file: &str, src: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let module = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{file}: {}", e.emit_to_string(src)));
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{file}: {e:?}"));
    (module, info)
}

/// Each entry point of one assembled pass and the bindings it uses, and what each group-0
/// binding is.
fn reflect(file: &str, src: &str) -> (Vec<(String, Usage)>, BTreeMap<u32, Kind>) {
    let (module, info) = validated(file, src);
    let mut kinds = BTreeMap::new();
    for (_, var) in module.global_variables.iter() {
        let Some(b) = &var.binding else { continue };
        if b.group != 0 {
            continue;
        }
        let kind = match (&var.space, &module.types[var.ty].inner) {
            (naga::AddressSpace::Uniform, _) => Kind::Uniform,
            (naga::AddressSpace::Storage { .. }, _) => Kind::Storage,
            (
                _,
                naga::TypeInner::Image {
                    class: naga::ImageClass::Storage { format, .. },
                    ..
                },
            ) => Kind::StorageTexture {
                uint: *format == naga::StorageFormat::Rgba32Uint,
            },
            (
                _,
                naga::TypeInner::Image {
                    class: naga::ImageClass::Sampled { kind, .. },
                    ..
                },
            ) => Kind::Texture {
                uint: *kind == naga::ScalarKind::Uint,
            },
            _ => panic!(
                "{file}: binding {} is of a kind the layout lacks",
                b.binding
            ),
        };
        kinds.insert(b.binding, kind);
    }
    let entries = module
        .entry_points
        .iter()
        .enumerate()
        .map(|(k, ep)| {
            let uses = info.get_entry_point(k);
            let mut u = Usage {
                group0: 0,
                group1: 0,
                storage: 0,
            };
            for (handle, var) in module.global_variables.iter() {
                let Some(b) = &var.binding else { continue };
                if uses[handle].is_empty() {
                    continue;
                }
                match b.group {
                    0 => u.group0 |= 1 << b.binding,
                    1 => u.group1 |= 1 << b.binding,
                    g => panic!("{file}: bind group {g} is not in the layout"),
                }
                if matches!(var.space, naga::AddressSpace::Storage { .. }) {
                    u.storage += 1;
                }
            }
            (ep.name.clone(), u)
        })
        .collect();
    (entries, kinds)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The neighbour search reads this step's grid from a private copy (`sgrid` in common.wgsl);
    /// an entry point that reads it without calling `load_grid()` would search a grid of zero
    /// cells. naga's usage flags include the functions an entry point calls.
    #[test]
    fn every_entry_point_that_reads_the_grid_loads_it() {
        let mut readers = 0;
        for (file, src) in super::super::shader_sources() {
            let (module, info) = validated(file, &src);
            let (grid, _) = module
                .global_variables
                .iter()
                .find(|(_, v)| v.name.as_deref() == Some("sgrid"))
                .expect("common.wgsl declares the private grid");
            for (k, ep) in module.entry_points.iter().enumerate() {
                let uses = info.get_entry_point(k)[grid];
                if uses.contains(naga::valid::GlobalUse::READ) {
                    readers += 1;
                    assert!(
                        uses.contains(naga::valid::GlobalUse::WRITE),
                        "{file}: {} reads sgrid without load_grid()",
                        ep.name
                    );
                }
            }
        }
        // density, forces_cell_rows, forces_cells, forces, probe_points, stats_partial, the
        // sort's bounds, count, scatter, and merge_pick, merge_absorb.
        assert_eq!(readers, 11);
    }

    #[test]
    fn every_entry_point_fits_webgpu_default_storage_limit() {
        let p = plan();
        assert!(
            p.storage_per_stage <= wgpu::Limits::default().max_storage_buffers_per_shader_stage,
            "{:?} binds {} storage buffers",
            p.widest,
            p.storage_per_stage
        );
        // The reflection sees real usage: the sort's scatter reads positions, the final
        // statistics fold only its records.
        let pv = 1 << 3;
        assert_ne!(p.slots[p.slot("sort.wgsl", "scatter")].group0 & pv, 0);
        assert_eq!(p.slots[p.slot("stats.wgsl", "stats_final")].storage, 1);
        assert_ne!(p.slots[p.slot("probe.wgsl", "probe_points")].group1, 0);
        // `Sizes::buffers` is in binding order: one entry per group-0 binding.
        let highest = p.slots.iter().map(|u| 32 - u.group0.leading_zeros()).max();
        assert_eq!(
            Some(crate::gpu::resident::per_particle_bytes().len() as u32),
            highest
        );
    }
}
