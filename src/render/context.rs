//! The GPU connection every renderer shares: instance, adapter, device and queue.
//!
//! Headless by default (no window needed). `TALKINGHEAD_ADAPTER=cpu` (or [`AdapterChoice::Cpu`],
//! what tests use) picks a software adapter such as lavapipe, whose renders are the same on every
//! machine; otherwise a hardware adapter is preferred and any adapter is accepted.

/// Which kind of adapter to prefer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterChoice {
    /// A software rasteriser (lavapipe, llvmpipe): deterministic, the same on every machine.
    Cpu,
    /// A hardware GPU if there is one, else whatever exists.
    Gpu,
}

impl AdapterChoice {
    /// `TALKINGHEAD_ADAPTER=cpu|gpu`; unset means `Gpu`.
    pub fn from_env() -> AdapterChoice {
        match std::env::var("TALKINGHEAD_ADAPTER").as_deref() {
            Ok("cpu") | Ok("CPU") => AdapterChoice::Cpu,
            _ => AdapterChoice::Gpu,
        }
    }
}

/// What can go wrong connecting to a GPU.
#[derive(Debug, thiserror::Error)]
pub enum ContextError {
    #[error("no graphics adapter found (backends from WGPU_BACKEND, default all); install a Vulkan driver such as mesa-vulkan-drivers (lavapipe) or run scripts/setup")]
    NoAdapter,
    #[error("the adapter {adapter} refused to create a device: {source}")]
    Device {
        adapter: String,
        source: wgpu::RequestDeviceError,
    },
}

/// Instance, adapter, device and queue.
pub struct GpuContext {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
}

impl GpuContext {
    /// A headless context, preferring the adapter `TALKINGHEAD_ADAPTER` asks for.
    pub fn new_headless() -> Result<GpuContext, ContextError> {
        Self::with_choice(AdapterChoice::from_env())
    }

    /// A headless context preferring `choice`.
    pub fn with_choice(choice: AdapterChoice) -> Result<GpuContext, ContextError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        Self::from_instance(instance, choice, None)
    }

    /// A context on `instance`, whose adapter can draw to `surface` when one is given.
    pub fn from_instance(
        instance: wgpu::Instance,
        choice: AdapterChoice,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<GpuContext, ContextError> {
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        let usable: Vec<wgpu::Adapter> = adapters
            .into_iter()
            .filter(|a| surface.is_none_or(|s| a.is_surface_supported(s)))
            .collect();
        let rank = |a: &wgpu::Adapter| {
            use wgpu::DeviceType as T;
            let t = a.get_info().device_type;
            match (choice, t) {
                (AdapterChoice::Cpu, T::Cpu) => 0,
                (AdapterChoice::Cpu, _) => 1,
                (AdapterChoice::Gpu, T::DiscreteGpu) => 0,
                (AdapterChoice::Gpu, T::IntegratedGpu) => 1,
                (AdapterChoice::Gpu, T::Cpu) => 3,
                (AdapterChoice::Gpu, _) => 2,
            }
        };
        let adapter = usable
            .into_iter()
            .min_by_key(rank)
            .ok_or(ContextError::NoAdapter)?;
        let info = adapter.get_info();
        log::info!(
            "adapter: {} ({:?}, {:?})",
            info.name,
            info.device_type,
            info.backend
        );
        let supported = adapter.limits();
        let required_limits = wgpu::Limits {
            max_storage_buffer_binding_size: supported.max_storage_buffer_binding_size,
            max_buffer_size: supported.max_buffer_size,
            ..wgpu::Limits::default()
        };
        // Timestamp queries, where the adapter has them, let the offscreen renderer time its
        // passes on the device.
        let required_features = adapter.features() & wgpu::Features::TIMESTAMP_QUERY;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("talkinghead"),
            required_features,
            required_limits,
            ..Default::default()
        }))
        .map_err(|source| ContextError::Device {
            adapter: info.name.clone(),
            source,
        })?;
        Ok(GpuContext {
            instance,
            adapter,
            device,
            queue,
        })
    }

    /// The adapter's name and type, for logs and reports.
    pub fn adapter_description(&self) -> String {
        let info = self.adapter.get_info();
        format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend)
    }
}
