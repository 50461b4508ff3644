//! Adapter selection and the device. Honours `WGPU_BACKEND` (which backends to look at) and
//! `WGPU_ADAPTER_NAME` (a case-insensitive part of the adapter's name); accepts software adapters
//! (`DeviceType::Cpu`, e.g. lavapipe); prefers Vulkan, then discrete, integrated, virtual and CPU
//! devices. Device errors become `Result`s.

use crate::error::{Error, Result};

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
        Ok(Some(GpuContext {
            device,
            queue,
            info: infos[k].clone(),
            limits,
        }))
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

/// A buffer of a one-shot dispatch, by its role. Bindings are numbered in slice order.
pub enum Buf<'a> {
    Uniform(&'a [u8]),
    /// Read-only input.
    Input(&'a [u8]),
    /// Written by the shader and read back (size in bytes).
    Output(u64),
    /// Written and read by the shader only (size in bytes).
    Scratch(u64),
}

impl GpuContext {
    /// Uploads `bufs`, runs `stages` (pipeline, workgroups) in order, one compute pass each (the
    /// pass boundaries order the stages' storage accesses), and returns the bytes of every
    /// `Output`, in order. The resident backend keeps its buffers on the GPU between steps; this
    /// form serves parity tests and one-off passes.
    pub fn run_oneshot(
        &self,
        label: &str,
        layout: &wgpu::BindGroupLayout,
        stages: &[(&wgpu::ComputePipeline, u32)],
        bufs: &[Buf],
    ) -> Result<Vec<Vec<u8>>> {
        use wgpu::util::DeviceExt;
        let dev = &self.device;
        let padded = |b: &[u8]| {
            let mut v = b.to_vec();
            v.resize(v.len().max(16).next_multiple_of(4), 0);
            v
        };
        let (staging, outputs) = self.checked(label, || {
            let mut outputs = Vec::new();
            let buffers: Vec<wgpu::Buffer> = bufs
                .iter()
                .map(|b| match b {
                    Buf::Uniform(d) => dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some(label),
                        contents: &padded(d),
                        usage: wgpu::BufferUsages::UNIFORM,
                    }),
                    Buf::Input(d) => dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some(label),
                        contents: &padded(d),
                        usage: wgpu::BufferUsages::STORAGE,
                    }),
                    Buf::Output(n) | Buf::Scratch(n) => {
                        let usage = if matches!(b, Buf::Output(_)) {
                            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC
                        } else {
                            wgpu::BufferUsages::STORAGE
                        };
                        dev.create_buffer(&wgpu::BufferDescriptor {
                            label: Some(label),
                            size: (*n).max(16).next_multiple_of(4),
                            usage,
                            mapped_at_creation: false,
                        })
                    }
                })
                .collect();
            let entries: Vec<wgpu::BindGroupEntry> = buffers
                .iter()
                .enumerate()
                .map(|(k, b)| wgpu::BindGroupEntry {
                    binding: k as u32,
                    resource: b.as_entire_binding(),
                })
                .collect();
            let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout,
                entries: &entries,
            });
            let mut total = 0u64;
            for (k, b) in bufs.iter().enumerate() {
                if let Buf::Output(n) = b {
                    outputs.push((k, total, *n));
                    total += n.next_multiple_of(4);
                }
            }
            let staging = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: total.max(16),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut enc =
                dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
            for (pipeline, groups) in stages {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some(label),
                    timestamp_writes: None,
                });
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, &group, &[]);
                pass.dispatch_workgroups((*groups).max(1), 1, 1);
            }
            for &(k, at, n) in &outputs {
                if n > 0 {
                    enc.copy_buffer_to_buffer(&buffers[k], 0, &staging, at, n.next_multiple_of(4));
                }
            }
            self.queue.submit([enc.finish()]);
            (staging, outputs)
        })?;
        let slice = staging.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        dev.poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: None,
        })
        .map_err(|e| Error::run(format!("{label}: GPU device lost or timed out: {e}")))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| Error::run(format!("{label}: cannot read back: {e}")))?;
        let out = outputs
            .iter()
            .map(|&(_, at, n)| data[at as usize..(at + n) as usize].to_vec())
            .collect();
        drop(data);
        staging.unmap();
        Ok(out)
    }

    /// A compute pipeline from WGSL, with its bind-group layout derived from the shader.
    pub fn pipeline(
        &self,
        label: &str,
        wgsl: &str,
        entry: &str,
        layout: Option<&wgpu::PipelineLayout>,
    ) -> Result<wgpu::ComputePipeline> {
        self.checked(label, || {
            let module = self
                .device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(label),
                    source: wgpu::ShaderSource::Wgsl(wgsl.into()),
                });
            self.device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(label),
                    layout,
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                })
        })
    }
}
