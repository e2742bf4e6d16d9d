//! Creating the wgpu device: a real GPU when there is one, else lavapipe, never a silent GL
//! fallback (GL lacks the features our kernels rely on).

use std::sync::OnceLock;

use tracing::info;

/// Features our kernels can use when the adapter offers them; none is required yet.
const OPTIONAL_FEATURES: wgpu::Features = wgpu::Features::SUBGROUP
    .union(wgpu::Features::SHADER_F16)
    .union(wgpu::Features::SHADER_FLOAT32_ATOMIC)
    .union(wgpu::Features::TIMESTAMP_QUERY);

/// Set (to anything but `0`), every device times its kernels ([`Gpu::profile_kernels`]).
pub const PROFILE_ENV: &str = "COMVS_PROFILE_KERNELS";

/// Quiets the Vulkan loader on a headless machine. Mesa's device-select layer connects to a
/// Wayland display to rank GPUs and, with no `XDG_RUNTIME_DIR`, libwayland prints
/// "error: XDG_RUNTIME_DIR is invalid or not set in the environment." twice — which users read
/// as a failure. Without a usable runtime directory there is no display to rank by, so the
/// layer is turned off (`NODEVICE_SELECT=1`; wgpu still picks the adapter). Set
/// `NODEVICE_SELECT` yourself to override.
///
/// # Safety
/// Changes the process environment: call it first thing in `main`, before any other thread
/// exists (the binaries do; library users may set the variable themselves).
pub unsafe fn quiet_headless_vulkan() {
    let runtime_dir_ok = std::env::var_os("XDG_RUNTIME_DIR")
        .is_some_and(|d| !d.is_empty() && std::path::Path::new(&d).is_dir());
    if !runtime_dir_ok && std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: the caller guarantees no other thread reads or writes the environment.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no Vulkan, Metal or DX12 adapter found ({0}); on Linux without a GPU install the CPU \
         driver: apt-get install -y mesa-vulkan-drivers libvulkan1"
    )]
    NoAdapter(String),
    #[error("cannot create the GPU device on {adapter}: {message}")]
    RequestDevice { adapter: String, message: String },
    #[error("shader {name}: {message}")]
    Shader { name: String, message: String },
    #[error("GPU read-back failed: {0}")]
    Readback(String),
    #[error("{what} is too large for this device: {message}")]
    TooLarge { what: String, message: String },
}

/// The device, its queue, and what the adapter is.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: wgpu::AdapterInfo,
    pub features: wgpu::Features,
    pub limits: wgpu::Limits,
    /// Error scopes are a per-device stack in wgpu-core: pipeline creation from several threads
    /// must not interleave its push/pop.
    error_scope: std::sync::Mutex<()>,
    /// Read-backs so far ([`Gpu::read_backs`]).
    pub(crate) read_backs: std::sync::atomic::AtomicU64,
    /// Per-kernel timing when turned on ([`Gpu::profile_kernels`]).
    pub(super) profiler: std::sync::Mutex<Option<super::profile::Profiler>>,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu")
            .field("adapter", &self.adapter.name)
            .finish_non_exhaustive()
    }
}

impl Gpu {
    /// Creates a device on the best adapter. `WGPU_BACKEND` (e.g. `vulkan`) narrows the choice.
    pub fn new() -> Result<Gpu, GpuError> {
        pollster::block_on(Self::new_async(None))
    }

    /// [`Gpu::new`] with the storage-binding limit lowered to `bytes` on the device itself
    /// (wgpu then refuses any larger binding): how tests exercise code that splits its
    /// buffers for a device that binds less than it needs.
    pub fn with_binding_limit(bytes: u64) -> Result<Gpu, GpuError> {
        pollster::block_on(Self::new_async(Some(bytes)))
    }

    /// One device shared by the whole process (tests create many kernels; one device is enough).
    pub fn shared() -> Result<&'static Gpu, GpuError> {
        static SHARED: OnceLock<Result<Gpu, String>> = OnceLock::new();
        match SHARED.get_or_init(|| Gpu::new().map_err(|e| e.to_string())) {
            Ok(g) => Ok(g),
            Err(e) => Err(GpuError::NoAdapter(e.clone())),
        }
    }

    async fn new_async(binding_limit: Option<u64>) -> Result<Gpu, GpuError> {
        let backends = wgpu::Backends::from_env()
            .unwrap_or(wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12);
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let features = adapter.features() & OPTIONAL_FEATURES;
        let mut limits = adapter.limits();
        if let Some(bytes) = binding_limit {
            limits.max_storage_buffer_binding_size =
                limits.max_storage_buffer_binding_size.min(bytes);
        }
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("comvs"),
                required_features: features,
                required_limits: limits.clone(),
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|e| GpuError::RequestDevice {
                adapter: info.name.clone(),
                message: e.to_string(),
            })?;
        info!(
            adapter = %info.name,
            backend = ?info.backend,
            device_type = ?info.device_type,
            driver = %info.driver_info,
            features = ?features,
            max_storage_buffer_binding = limits.max_storage_buffer_binding_size,
            "GPU device ready"
        );
        let gpu = Gpu {
            device,
            queue,
            adapter: info,
            features,
            limits,
            error_scope: std::sync::Mutex::new(()),
            read_backs: Default::default(),
            profiler: Default::default(),
        };
        // Per-kernel timing for any run (the training benchmark's --profile-kernels sets it).
        if std::env::var_os(PROFILE_ENV).is_some_and(|v| !v.is_empty() && v != "0") {
            match gpu.profile_kernels() {
                Ok(()) => info!("timing every kernel ({PROFILE_ENV})"),
                Err(e) => tracing::warn!("{PROFILE_ENV}: {e}"),
            }
        }
        Ok(gpu)
    }

    /// What `comvs gpu` prints: adapter, backend, type, driver, features, binding limit.
    pub fn describe(&self) -> String {
        format!(
            "adapter   {}\nbackend   {:?}\ntype      {:?}{}\ndriver    {} {}\nfeatures  {:?}\n\
             max storage buffer binding  {} bytes\n",
            self.adapter.name,
            self.adapter.backend,
            self.adapter.device_type,
            if self.is_cpu() {
                " (CPU: timings are CPU timings)"
            } else {
                ""
            },
            self.adapter.driver,
            self.adapter.driver_info,
            self.features,
            self.limits.max_storage_buffer_binding_size
        )
    }

    /// True on a CPU implementation such as lavapipe: timings are CPU timings.
    pub fn is_cpu(&self) -> bool {
        self.adapter.device_type == wgpu::DeviceType::Cpu
    }

    /// Compiles a composed shader from `shaders/` into a compute pipeline with an automatic
    /// layout. Validation errors are returned, not panicked.
    pub fn compute_pipeline(
        &self,
        shader: &str,
        entry: &str,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        self.compute_pipeline_with_layout(shader, entry, None)
    }

    /// [`Gpu::compute_pipeline`] with an explicit layout (kernels sharing one bind group).
    pub fn compute_pipeline_with_layout(
        &self,
        shader: &str,
        entry: &str,
        layout: Option<&wgpu::PipelineLayout>,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        let source = super::shader::compose(shader).map_err(|e| GpuError::Shader {
            name: shader.into(),
            message: e.to_string(),
        })?;
        self.compute_pipeline_source(shader, &source, entry, layout)
    }

    /// [`Gpu::compute_pipeline`] from WGSL text.
    pub fn compute_pipeline_wgsl(
        &self,
        shader: &str,
        source: &str,
        entry: &str,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        self.compute_pipeline_source(shader, source, entry, None)
    }

    pub(crate) fn compute_pipeline_source(
        &self,
        shader: &str,
        source: &str,
        entry: &str,
        layout: Option<&wgpu::PipelineLayout>,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        let _serial = self.error_scope.lock().unwrap_or_else(|e| e.into_inner());
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(shader),
                source: wgpu::ShaderSource::Wgsl(source.to_owned().into()),
            });
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(shader),
                layout,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            });
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader {
                name: shader.into(),
                message: err.to_string(),
            });
        }
        Ok(pipeline)
    }

    /// Checks that a 2-D dispatch of `groups` fits the device.
    pub fn check_workgroups(&self, what: &str, groups: (u32, u32)) -> Result<(), GpuError> {
        let max = self.limits.max_compute_workgroups_per_dimension;
        if groups.0 > max || groups.1 > max {
            return Err(GpuError::TooLarge {
                what: what.into(),
                message: format!("{groups:?} workgroups, at most {max} per dimension"),
            });
        }
        Ok(())
    }
}
