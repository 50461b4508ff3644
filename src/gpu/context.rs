//! Adapter selection and the device. Honours `WGPU_BACKEND` (which backends to look at) and
//! `WGPU_ADAPTER_NAME` (a case-insensitive part of the adapter's name); accepts software adapters
//! (`DeviceType::Cpu`, e.g. lavapipe); prefers Vulkan, then discrete, integrated, virtual and CPU
//! devices. Device errors become `Result`s.

use crate::error::{Error, Result};
use std::sync::{Arc, Mutex};

/// What `freshet adapters` lists.
#[derive(Debug, Clone)]
pub struct AdapterSummary {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    /// Would be chosen.
    pub chosen: bool,
    /// Why the GPU backend cannot run on it (a limit it lacks), if it cannot.
    pub unfit: Option<String>,
}

/// A device and its queue (cheap to clone: a renderer may share the solver's device).
#[derive(Clone)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    /// Why the renderer cannot draw on this device (its target formats), if it cannot.
    pub render_unfit: Option<String>,
    /// Errors outside any error scope (wgpu's default handler would panic), and a lost device,
    /// kept for the backend to report as a failed step.
    faults: Arc<Mutex<Vec<String>>>,
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let backend = if info.backend == wgpu::Backend::Vulkan {
        0
    } else {
        1
    };
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    (backend, kind)
}

/// All adapters, with the one [`GpuContext::new`] would take marked.
pub fn adapters() -> Vec<AdapterSummary> {
    let all = ranked();
    let infos: Vec<wgpu::AdapterInfo> = all.iter().map(|a| a.get_info()).collect();
    let chosen = choose(&infos);
    infos
        .iter()
        .zip(&all)
        .enumerate()
        .map(|(k, (i, a))| AdapterSummary {
            unfit: required_limits(&a.limits()).err(),
            name: i.name.clone(),
            backend: format!("{:?}", i.backend),
            device_type: format!("{:?}", i.device_type),
            driver: format!("{} {}", i.driver, i.driver_info).trim().to_string(),
            chosen: chosen == Some(k),
        })
        .collect()
}

fn choose(infos: &[wgpu::AdapterInfo]) -> Option<usize> {
    let wanted = std::env::var("WGPU_ADAPTER_NAME")
        .ok()
        .map(|s| s.to_lowercase());
    (0..infos.len())
        .filter(|&k| {
            wanted
                .as_ref()
                .is_none_or(|w| infos[k].name.to_lowercase().contains(w))
        })
        .min_by_key(|&k| rank(&infos[k]))
}

/// The limits the GPU backend's pipelines need, on an adapter that allows `adapter`: the
/// downlevel defaults raised to the storage buffers per stage the binding plan needs, two bind
/// groups (the probe's points are the second), full-width dispatches, and the adapter's own
/// buffer-size limits (the particle buffers grow during a run). Refused with the limit, the
/// value needed and the value allowed when the adapter falls short.
pub fn required_limits(adapter: &wgpu::Limits) -> std::result::Result<wgpu::Limits, String> {
    let plan = super::bindings::plan();
    let need = wgpu::Limits {
        max_storage_buffers_per_shader_stage: plan.storage_per_stage,
        max_bind_groups: 2,
        max_compute_workgroups_per_dimension: super::resident::MAX_DIM,
        max_compute_invocations_per_workgroup: 256,
        max_compute_workgroup_size_x: 256,
        max_storage_buffer_binding_size: adapter.max_storage_buffer_binding_size,
        max_buffer_size: adapter.max_buffer_size,
        ..wgpu::Limits::downlevel_defaults()
    };
    let mut short = Vec::new();
    need.check_limits_with_fail_fn(adapter, false, |name, needed, allowed| {
        let why = if name == "max_storage_buffers_per_shader_stage" {
            format!(" ({} in {})", plan.widest.1, plan.widest.0)
        } else {
            String::new()
        };
        short.push(format!("{name}: needs {needed}{why}, allows {allowed}"));
    });
    if short.is_empty() {
        Ok(need)
    } else {
        Err(format!(
            "the GPU backend's pipelines need more than this adapter allows: {}",
            short.join("; ")
        ))
    }
}

/// Every adapter the environment allows, best first (the order `auto` tries them in).
fn ranked() -> Vec<wgpu::Adapter> {
    let mut all = pollster::block_on(
        instance().enumerate_adapters(wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all())),
    );
    all.sort_by_key(|a| rank(&a.get_info()));
    all
}

/// A `WGPU_ADAPTER_NAME` that matches none of `infos` (when there are any) is bad input (for
/// `gpu` and `auto` alike: a misspelt name must not quietly mean the CPU).
fn check_adapter_name(infos: &[wgpu::AdapterInfo]) -> Result<()> {
    let Ok(w) = std::env::var("WGPU_ADAPTER_NAME") else {
        return Ok(());
    };
    if infos.is_empty() || choose(infos).is_some() {
        return Ok(());
    }
    let names: Vec<&str> = infos.iter().map(|i| i.name.as_str()).collect();
    Err(Error::bad(format!(
        "WGPU_ADAPTER_NAME={w} matches none of the adapters: {}",
        names.join(", ")
    )))
}

/// Why the renderer's targets cannot be drawn on `adapter` (R32Uint, Rgba16Float with blending).
fn render_unfit(adapter: &wgpu::Adapter, name: &str) -> Option<String> {
    use wgpu::TextureFormat as F;
    [(F::R32Uint, false), (F::Rgba16Float, true)]
        .into_iter()
        .find(|&(format, blend)| {
            let f = adapter.get_texture_format_features(format);
            let renders = f
                .allowed_usages
                .contains(wgpu::TextureUsages::RENDER_ATTACHMENT);
            let blends = f.flags.contains(wgpu::TextureFormatFeatureFlags::BLENDABLE);
            !renders || (blend && !blends)
        })
        .map(|(format, blend)| {
            format!(
                "the renderer draws into {format:?} targets{}, which adapter {name} cannot",
                if blend { " with blending" } else { "" }
            )
        })
}

impl GpuContext {
    /// The chosen adapter's device, or `Ok(None)` when there is no adapter at all.
    pub fn new() -> Result<Option<GpuContext>> {
        let all = ranked();
        let infos: Vec<wgpu::AdapterInfo> = all.iter().map(|a| a.get_info()).collect();
        check_adapter_name(&infos)?;
        let Some(k) = choose(&infos) else {
            return Ok(None);
        };
        GpuContext::open(&all[k]).map(Some)
    }

    /// A device on each adapter `WGPU_ADAPTER_NAME` allows, best first, opened lazily; an
    /// adapter that cannot run the backend yields its refusal instead. A name that matches
    /// none of the adapters is refused up front.
    pub fn each() -> Result<impl Iterator<Item = Result<GpuContext>>> {
        let all = ranked();
        let infos: Vec<wgpu::AdapterInfo> = all.iter().map(|a| a.get_info()).collect();
        check_adapter_name(&infos)?;
        let wanted = std::env::var("WGPU_ADAPTER_NAME")
            .ok()
            .map(|s| s.to_lowercase());
        Ok(all
            .into_iter()
            .filter(move |a| {
                wanted
                    .as_ref()
                    .is_none_or(|w| a.get_info().name.to_lowercase().contains(w))
            })
            .map(|a| GpuContext::open(&a)))
    }

    /// A device for `freshet render` on the adapter `--backend gpu` would take, or `Ok(None)`
    /// without an adapter: WebGPU's downlevel defaults (the render passes use vertex buffers
    /// and fragment shaders only, so GL adapters qualify) with the adapter's own largest
    /// texture, for frames up to 4K.
    pub fn for_rendering() -> Result<Option<GpuContext>> {
        let all = ranked();
        let infos: Vec<wgpu::AdapterInfo> = all.iter().map(|a| a.get_info()).collect();
        check_adapter_name(&infos)?;
        let Some(k) = choose(&infos) else {
            return Ok(None);
        };
        let adapter = &all[k];
        let a = adapter.limits();
        let limits = wgpu::Limits {
            max_texture_dimension_2d: a.max_texture_dimension_2d,
            max_buffer_size: a.max_buffer_size,
            max_storage_buffer_binding_size: a.max_storage_buffer_binding_size,
            ..wgpu::Limits::downlevel_defaults()
        };
        let ctx = GpuContext::open_with(adapter, limits)?;
        if let Some(why) = &ctx.render_unfit {
            return Err(Error::bad(why.clone()));
        }
        Ok(Some(ctx))
    }

    /// Opens a device on `adapter` with only the limits the pipelines need.
    fn open(adapter: &wgpu::Adapter) -> Result<GpuContext> {
        let info = adapter.get_info();
        let name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        let required = required_limits(&adapter.limits())
            .map_err(|why| Error::bad(format!("{why} (adapter {name})")))?;
        // Frames as large as the adapter draws, for a renderer sharing the solver's device.
        let required = wgpu::Limits {
            max_texture_dimension_2d: adapter.limits().max_texture_dimension_2d,
            ..required
        };
        GpuContext::open_with(adapter, required)
    }

    /// Opens a device with `required` limits, timestamps where the adapter has them, and its
    /// own texture-format features (GL adapters render to the renderer's targets only so).
    fn open_with(adapter: &wgpu::Adapter, required: wgpu::Limits) -> Result<GpuContext> {
        let wanted = wgpu::Features::TIMESTAMP_QUERY
            | wgpu::Features::TEXTURE_ADAPTER_SPECIFIC_FORMAT_FEATURES;
        let info = adapter.get_info();
        let name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        let desc = wgpu::DeviceDescriptor {
            label: Some("freshet"),
            // Timestamps only where the adapter has them (`freshet bench`'s device times).
            required_features: adapter.features() & wanted,
            required_limits: required,
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| Error::run(format!("cannot open the GPU device on {name}: {e}")))?;
        let limits = device.limits();
        let faults = Arc::new(Mutex::new(Vec::new()));
        let sink = faults.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut f) = sink.lock() {
                f.push(format!("GPU error: {e}"));
            }
        }));
        let sink = faults.clone();
        device.set_device_lost_callback(move |reason, msg| {
            if let Ok(mut f) = sink.lock() {
                f.push(format!("GPU device lost ({reason:?}): {msg}"));
            }
        });
        Ok(GpuContext {
            render_unfit: render_unfit(adapter, &name),
            device,
            queue,
            info,
            limits,
            faults,
        })
    }

    /// Maps `buffer` for reading and waits until it is (a blocking readback's last step).
    pub fn map_read(&self, buffer: &wgpu::Buffer) -> Result<()> {
        buffer.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map(|_| ())
            .map_err(|e| Error::run(format!("GPU device lost or timed out: {e}")))
    }

    /// The first error met outside an error scope, or a lost device, since the last call.
    pub fn take_fault(&self) -> Option<String> {
        let mut f = self.faults.lock().ok()?;
        let first = f.first().cloned();
        f.clear();
        first
    }

    /// "name (Vulkan, Cpu)".
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    /// Runs `f` inside a validation error scope and turns an error into a `Result`.
    pub fn checked<T>(&self, what: &str, f: impl FnOnce() -> T) -> Result<T> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        match pollster::block_on(scope.pop()) {
            None => Ok(out),
            Some(e) => Err(Error::run(format!("GPU validation error in {what}: {e}"))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_adapter_short_of_a_limit_is_refused_with_the_limit_and_the_value_needed() {
        let need = required_limits(&wgpu::Limits::default()).unwrap();
        // Only what the pipelines need: not the adapter's 8 (or Vulkan's hundreds) if fewer do.
        assert!(need.max_storage_buffers_per_shader_stage <= 8);
        assert_eq!(need.max_bind_groups, 2);
        let e = required_limits(&wgpu::Limits::downlevel_defaults()).unwrap_err();
        assert!(
            e.contains("max_storage_buffers_per_shader_stage: needs")
                && e.contains("allows 4")
                && e.contains(".wgsl"),
            "{e}"
        );
    }
}
