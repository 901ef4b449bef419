//! One wgpu instance, adapter, device and queue per process, shared by every pipeline (and later
//! by Burn, which must receive this same device).

use crate::{Error, Result};
use std::fmt;

/// Storage buffers per shader stage the simulator binds at most (its solve layout; a compile-time
/// assertion there keeps the two equal): a device allowing fewer is refused when the context opens.
pub const STORAGE_BUFFERS_PER_STAGE: u32 = 15;

/// Which kind of adapter to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum AdapterChoice {
    /// A hardware GPU when there is one, else the software (CPU) adapter.
    #[default]
    Auto,
    /// A hardware GPU only.
    Gpu,
    /// The software adapter only (lavapipe/llvmpipe).
    Cpu,
}

/// The process-wide GPU context.
pub struct GpuContext {
    // Field order is drop order: Burn's handle, then the queue and device go before the adapter
    // and instance, which keeps software Vulkan from crashing at exit (wgpu issue 2949).
    /// Burn's device on this same wgpu device, made on first use (Burn registers one runtime per
    /// hand-over, so it is made once per process).
    #[cfg(feature = "learn")]
    burn: std::sync::OnceLock<burn::tensor::Device>,
    pub queue: wgpu::Queue,
    pub device: wgpu::Device,
    pub adapter: wgpu::Adapter,
    pub instance: wgpu::Instance,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
}

impl fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GpuContext").field("adapter", &self.info.name).finish()
    }
}

const INSTALL_HINT: &str =
    "install a Vulkan driver: on Debian/Ubuntu `apt-get install mesa-vulkan-drivers libvulkan1` \
     provides the lavapipe software adapter";

fn is_software(info: &wgpu::AdapterInfo) -> bool {
    info.device_type == wgpu::DeviceType::Cpu
        || info.name.to_lowercase().contains("llvmpipe")
        || info.name.to_lowercase().contains("lavapipe")
        || info.name.to_lowercase().contains("swiftshader")
}

fn device_type_rank(info: &wgpu::AdapterInfo) -> u32 {
    match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

impl GpuContext {
    /// Opens the adapter chosen by `choice`, honouring `WGPU_BACKEND` (which backends to look at)
    /// and `WGPU_ADAPTER_NAME` (a case-insensitive substring of the adapter's name).
    pub fn new(choice: AdapterChoice) -> Result<Self> {
        pollster::block_on(Self::new_async(choice))
    }

    async fn new_async(choice: AdapterChoice) -> Result<Self> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        if std::env::var_os("WGPU_BACKEND").is_none() {
            // Vulkan first: it is the backend lavapipe and the NVIDIA drivers share with Burn.
            desc.backends = wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12;
        }
        let instance = wgpu::Instance::new(desc);
        let mut adapters = instance.enumerate_adapters(wgpu::Backends::all()).await;
        let found: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        if let Ok(name) = std::env::var("WGPU_ADAPTER_NAME") {
            let name = name.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&name));
            if adapters.is_empty() {
                return Err(Error::NoAdapter(format!(
                    "no GPU adapter matches WGPU_ADAPTER_NAME={name:?} (found: {}); {INSTALL_HINT}",
                    if found.is_empty() { "none".to_string() } else { found.join(", ") }
                )));
            }
        }
        adapters.retain(|a| match choice {
            AdapterChoice::Auto => true,
            AdapterChoice::Gpu => !is_software(&a.get_info()),
            AdapterChoice::Cpu => is_software(&a.get_info()),
        });
        adapters.sort_by_key(|a| {
            let i = a.get_info();
            (is_software(&i), device_type_rank(&i))
        });
        let Some(adapter) = adapters.into_iter().next() else {
            let kind = match choice {
                AdapterChoice::Auto => "GPU adapter",
                AdapterChoice::Gpu => "hardware GPU adapter (try --adapter cpu)",
                AdapterChoice::Cpu => "software (CPU) adapter",
            };
            return Err(Error::NoAdapter(format!(
                "no {kind} found (found: {}); {INSTALL_HINT}",
                if found.is_empty() { "none".to_string() } else { found.join(", ") }
            )));
        };
        let info = adapter.get_info();
        // The adapter's own limits and features: wgpu's defaults are far lower (e.g. 256
        // invocations per workgroup, 128 MiB buffers), and Burn wants the same device later.
        let limits = adapter.limits();
        let needed = STORAGE_BUFFERS_PER_STAGE;
        if limits.max_storage_buffers_per_shader_stage < needed {
            return Err(Error::Device(format!(
                "{} allows {} storage buffers per shader stage; the simulator needs {needed}",
                info.name, limits.max_storage_buffers_per_shader_stage
            )));
        }
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("cloth-gpu device"),
                required_features: adapter.features(),
                required_limits: limits.clone(),
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|e| Error::Device(e.to_string()))?;
        log::info!(
            "adapter: {} ({:?}, {:?}, driver {} {}); max storage binding {} MiB, max buffer {} MiB, \
             {} invocations/workgroup, {} workgroups/dimension",
            info.name,
            info.backend,
            info.device_type,
            info.driver,
            info.driver_info,
            limits.max_storage_buffer_binding_size >> 20,
            limits.max_buffer_size >> 20,
            limits.max_compute_invocations_per_workgroup,
            limits.max_compute_workgroups_per_dimension,
        );
        Ok(Self {
            #[cfg(feature = "learn")]
            burn: std::sync::OnceLock::new(),
            queue,
            device,
            adapter,
            instance,
            info,
            limits,
        })
    }

    /// Burn's wgpu device on this context's own instance, adapter, device and queue, so training
    /// shares the device that simulates and renders. Made once; later calls clone it.
    #[cfg(feature = "learn")]
    pub fn burn_device(&self) -> Result<burn::tensor::Device> {
        if let Some(d) = self.burn.get() {
            return Ok(d.clone());
        }
        let setup = burn::tensor::wgpu::WgpuSetup {
            instance: self.instance.clone(),
            adapter: self.adapter.clone(),
            device: self.device.clone(),
            queue: self.queue.clone(),
            backend: self.info.backend,
        };
        let device = burn::tensor::Device::wgpu_options()
            .setup(setup)
            .init()
            .map_err(|e| Error::Device(format!("handing the device to Burn: {e}")))?;
        Ok(self.burn.get_or_init(|| device).clone())
    }

    /// A one-line description: name, backend and type.
    pub fn describe(&self) -> String {
        format!("{} ({:?}, {:?})", self.info.name, self.info.backend, self.info.device_type)
    }

    pub fn is_software(&self) -> bool {
        is_software(&self.info)
    }

    /// Copies `size` bytes of `buffer` from offset 0 back to the CPU (blocking).
    pub fn read_buffer(&self, buffer: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
        self.read_buffer_via(buffer, &self.staging_buffer(size), size)
    }

    /// A mappable buffer to read back up to `size` bytes through [`Self::read_buffer_via`].
    pub fn staging_buffer(&self, size: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back staging"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Copies `size` bytes of `buffer` back through `staging` (for reads repeated in a loop).
    pub fn read_buffer_via(&self, buffer: &wgpu::Buffer, staging: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("read-back") });
        enc.copy_buffer_to_buffer(buffer, 0, staging, 0, size);
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..size);
        self.map_read_blocking(slice)?;
        let data = slice.get_mapped_range().map_err(|e| Error::ReadBack(e.to_string()))?.to_vec();
        staging.unmap();
        Ok(data)
    }

    /// Maps `slice` for reading and waits until the GPU work before it is done.
    pub fn map_read_blocking(&self, slice: wgpu::BufferSlice<'_>) -> Result<()> {
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::ReadBack(e.to_string()))?;
        rx.recv().map_err(|e| Error::ReadBack(e.to_string()))?.map_err(|e| Error::ReadBack(e.to_string()))
    }
}
