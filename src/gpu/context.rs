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
}

pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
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
    let all = pollster::block_on(
        instance().enumerate_adapters(wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all())),
    );
    let infos: Vec<wgpu::AdapterInfo> = all.iter().map(|a| a.get_info()).collect();
    let chosen = choose(&infos);
    infos
        .iter()
        .enumerate()
        .map(|(k, i)| AdapterSummary {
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

impl GpuContext {
    /// The chosen adapter's device, or `Ok(None)` when there is no adapter at all.
    pub fn new() -> Result<Option<GpuContext>> {
        let inst = instance();
        let all = pollster::block_on(
            inst.enumerate_adapters(wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all())),
        );
        let infos: Vec<wgpu::AdapterInfo> = all.iter().map(|a| a.get_info()).collect();
        let Some(k) = choose(&infos) else {
            if let Ok(w) = std::env::var("WGPU_ADAPTER_NAME") {
                if !infos.is_empty() {
                    let names: Vec<&str> = infos.iter().map(|i| i.name.as_str()).collect();
                    return Err(Error::bad(format!(
                        "WGPU_ADAPTER_NAME={w} matches none of the adapters: {}",
                        names.join(", ")
                    )));
                }
            }
            return Ok(None);
        };
        let adapter = &all[k];
        let limits = adapter.limits();
        let desc = wgpu::DeviceDescriptor {
            label: Some("freshet"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc)).map_err(|e| {
            Error::run(format!(
                "cannot open the GPU device on {}: {e}",
                infos[k].name
            ))
        })?;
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
        Ok(Some(GpuContext {
            device,
            queue,
            info: infos[k].clone(),
            limits,
            faults,
        }))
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
