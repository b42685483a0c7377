//! Backend choice and GPU device creation.
//!
//! Picks a wgpu backend ([`BackendChoice`]), finds an adapter and opens a device with
//! downlevel limits, so the renderer runs on Mesa llvmpipe (GL through EGL, no GPU) as well
//! as on real GPUs. It does not render; see [`crate::Renderer`].

use std::fmt;
use std::str::FromStr;
use std::sync::{Arc, Mutex};

use crate::error::RenderError;

/// Which wgpu backend to use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum BackendChoice {
    /// `WGPU_BACKEND` from the environment if set (e.g. `gl`, `vulkan`), else the best
    /// available (Vulkan before GL where both exist).
    #[default]
    Auto,
    /// OpenGL / GLES through EGL. Works on Mesa llvmpipe with no GPU.
    Gl,
    /// Vulkan (on a machine without a GPU: Mesa lavapipe).
    Vulkan,
    /// Metal (macOS).
    Metal,
    /// Direct3D 12 (Windows).
    Dx12,
}

impl BackendChoice {
    /// The wgpu backend set this choice enables.
    pub fn backends(self) -> wgpu::Backends {
        match self {
            Self::Auto => wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all()),
            Self::Gl => wgpu::Backends::GL,
            Self::Vulkan => wgpu::Backends::VULKAN,
            Self::Metal => wgpu::Backends::METAL,
            Self::Dx12 => wgpu::Backends::DX12,
        }
    }

    /// What to install when no adapter is found for this choice.
    fn install_hint(self) -> &'static str {
        match self {
            Self::Auto => {
                "install a GL or Vulkan driver: on Debian `apt-get install libegl1 \
                 libgl1-mesa-dri` (GL, llvmpipe) or `apt-get install mesa-vulkan-drivers` \
                 (Vulkan, lavapipe); or set WGPU_BACKEND=gl"
            }
            Self::Gl => {
                "install EGL and Mesa's GL driver: on Debian `apt-get install libegl1 \
                 libgl1-mesa-dri`; do not set GALLIUM_DRIVER=softpipe"
            }
            Self::Vulkan => {
                "install a Vulkan driver: on Debian `apt-get install mesa-vulkan-drivers` \
                 (lavapipe, CPU) or your GPU vendor's driver"
            }
            Self::Metal => "Metal exists only on macOS",
            Self::Dx12 => "Direct3D 12 exists only on Windows",
        }
    }
}

impl fmt::Display for BackendChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Auto => "auto",
            Self::Gl => "gl",
            Self::Vulkan => "vulkan",
            Self::Metal => "metal",
            Self::Dx12 => "dx12",
        })
    }
}

impl FromStr for BackendChoice {
    type Err = RenderError;

    /// Parses `auto`, `gl` (or `gles`, `opengl`), `vulkan` (or `vk`), `metal`, `dx12`;
    /// case-insensitive.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" | "" => Ok(Self::Auto),
            "gl" | "gles" | "opengl" => Ok(Self::Gl),
            "vulkan" | "vk" => Ok(Self::Vulkan),
            "metal" => Ok(Self::Metal),
            "dx12" | "d3d12" => Ok(Self::Dx12),
            _ => Err(RenderError::UnknownBackend(s.to_owned())),
        }
    }
}

/// What the renderer runs on, for logs and benchmark tables.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AdapterSummary {
    /// Adapter name, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub name: String,
    /// Backend in use, e.g. `Gl`, `Vulkan`.
    pub backend: String,
    /// Device type, e.g. `Cpu`, `DiscreteGpu`.
    pub device_type: String,
    /// Driver name and version where the backend reports them (may be empty).
    pub driver: String,
}

impl fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}, {})", self.name, self.backend, self.device_type)?;
        if !self.driver.is_empty() {
            write!(f, " driver {}", self.driver)?;
        }
        Ok(())
    }
}

/// An open device and the first error wgpu reported on it since the last check.
pub(crate) struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub summary: AdapterSummary,
    pub limits: wgpu::Limits,
    /// Filled by the uncaptured-error handler instead of wgpu's default panic.
    errors: Arc<Mutex<Option<String>>>,
}

impl Gpu {
    /// Creates an instance for `choice`, picks an adapter and opens a device.
    pub fn open(choice: BackendChoice) -> Result<Self, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = choice.backends();
        let instance = wgpu::Instance::new(desc);
        let options = wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        };
        let adapter = pollster::block_on(instance.request_adapter(&options)).map_err(|e| {
            RenderError::NoAdapter {
                backend: choice.to_string(),
                hint: choice.install_hint().to_owned(),
                reason: e.to_string(),
            }
        })?;
        let info = adapter.get_info();
        let summary = AdapterSummary {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: format!("{} {}", info.driver, info.driver_info)
                .trim()
                .to_owned(),
        };
        let limits = wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits());
        let device_desc = wgpu::DeviceDescriptor {
            label: Some("roboloop-render"),
            required_limits: limits.clone(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        };
        let (device, queue) =
            pollster::block_on(adapter.request_device(&device_desc)).map_err(|source| {
                RenderError::RequestDevice {
                    adapter: info.name.clone(),
                    source,
                }
            })?;
        let errors = Arc::new(Mutex::new(None::<String>));
        let sink = Arc::clone(&errors);
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut slot) = sink.lock() {
                slot.get_or_insert_with(|| e.to_string());
            }
        }));
        Ok(Self {
            device,
            queue,
            summary,
            limits,
            errors,
        })
    }

    /// Returns (and clears) the first error wgpu reported since the last call.
    pub fn take_error(&self) -> Result<(), RenderError> {
        let taken = match self.errors.lock() {
            Ok(mut slot) => slot.take(),
            Err(poisoned) => poisoned.into_inner().take(),
        };
        match taken {
            Some(msg) => Err(RenderError::Gpu(msg)),
            None => Ok(()),
        }
    }
}
