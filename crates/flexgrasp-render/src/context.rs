//! Starting the GPU: choosing a backend, an adapter and a device, once at start-up.
//!
//! The page starts with [`BackendPreference::Auto`] (WebGPU where the browser has it, WebGL2
//! otherwise) and lets `?renderer=webgl|webgpu` force one; natively the choice is Vulkan (Metal on
//! Apple). A browser WebGL2 adapter needs the canvas surface to exist first, so the page creates
//! the instance with [`GpuContext::create_instance`], its surface from the canvas, and then the
//! context with [`GpuContext::from_instance`]. Headless code calls [`GpuContext::new_headless`].
//!
//! Every backend gets the same limits (WebGL2's, with the adapter's texture size, buffer size and
//! alignments), so what works in one works in the others.

use crate::error::RenderError;

/// Which graphics API to use, chosen at start-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum BackendPreference {
    /// The best available: in the browser WebGPU if it works, else WebGL2; natively the
    /// platform's primary API (Vulkan, Metal).
    #[default]
    Auto,
    /// Only WebGPU in the browser; natively the same as [`BackendPreference::Auto`].
    WebGpu,
    /// Only WebGL2 (OpenGL ES). Natively this finds no adapter: the GL backend is not built in.
    WebGl,
}

impl BackendPreference {
    /// Parses `auto`, `webgpu` or `webgl` (as in the page's `?renderer=` parameter), ignoring
    /// case; `None` for anything else.
    pub fn from_name(name: &str) -> Option<Self> {
        match name.to_ascii_lowercase().as_str() {
            "auto" => Some(Self::Auto),
            "webgpu" => Some(Self::WebGpu),
            "webgl" | "webgl2" => Some(Self::WebGl),
            _ => None,
        }
    }

    /// The wgpu backends this preference allows.
    pub fn backends(self) -> wgpu::Backends {
        match self {
            Self::Auto if cfg!(target_arch = "wasm32") => {
                wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL
            }
            Self::Auto => wgpu::Backends::PRIMARY,
            Self::WebGpu if cfg!(target_arch = "wasm32") => wgpu::Backends::BROWSER_WEBGPU,
            Self::WebGpu => wgpu::Backends::PRIMARY,
            Self::WebGl => wgpu::Backends::GL,
        }
    }
}

/// An open GPU: the wgpu instance, the adapter chosen and its device and queue. Cloning is cheap
/// (wgpu handles are reference counted).
#[derive(Debug, Clone)]
pub struct GpuContext {
    instance: wgpu::Instance,
    adapter: wgpu::Adapter,
    device: wgpu::Device,
    queue: wgpu::Queue,
    preference: BackendPreference,
}

impl GpuContext {
    /// Creates the wgpu instance for `preference`. With [`BackendPreference::Auto`] in the browser
    /// this checks that WebGPU really yields an adapter and otherwise falls back to WebGL2.
    pub async fn create_instance(preference: BackendPreference) -> wgpu::Instance {
        let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle();
        descriptor.backends = preference.backends();
        if preference == BackendPreference::Auto && cfg!(target_arch = "wasm32") {
            wgpu::util::new_instance_with_webgpu_detection(descriptor).await
        } else {
            wgpu::Instance::new(descriptor)
        }
    }

    /// Picks an adapter of `instance` (one that can present to `compatible_surface`, if given:
    /// required for WebGL2) and opens its device.
    pub async fn from_instance(
        instance: wgpu::Instance,
        preference: BackendPreference,
        compatible_surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<Self, RenderError> {
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: false,
                compatible_surface,
                apply_limit_buckets: false,
            })
            .await
            .map_err(|source| RenderError::NoAdapter { preference, source })?;
        let adapter_limits = adapter.limits();
        let required_limits = wgpu::Limits {
            max_buffer_size: adapter_limits.max_buffer_size,
            ..wgpu::Limits::downlevel_webgl2_defaults()
                .using_resolution(adapter_limits.clone())
                .using_alignment(adapter_limits)
        };
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("flexgrasp-render"),
                required_limits,
                ..Default::default()
            })
            .await
            .map_err(|source| RenderError::RequestDevice {
                adapter: adapter.get_info().name,
                source,
            })?;
        Ok(Self {
            instance,
            adapter,
            device,
            queue,
            preference,
        })
    }

    /// Opens a device for rendering off screen (no surface): natively, the usual start.
    pub async fn new_headless(preference: BackendPreference) -> Result<Self, RenderError> {
        let instance = Self::create_instance(preference).await;
        Self::from_instance(instance, preference, None).await
    }

    /// The wgpu instance (to create surfaces).
    pub fn instance(&self) -> &wgpu::Instance {
        &self.instance
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &wgpu::Adapter {
        &self.adapter
    }

    /// The device.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// The preference this context was opened with.
    pub fn preference(&self) -> BackendPreference {
        self.preference
    }

    /// The backend in use (Vulkan, BrowserWebGpu, Gl, …).
    pub fn backend(&self) -> wgpu::Backend {
        self.adapter.get_info().backend
    }

    /// A one-line description of the adapter, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu)`.
    pub fn describe(&self) -> String {
        let info = self.adapter.get_info();
        format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn preference_names_and_backends() {
        assert_eq!(
            BackendPreference::from_name("WebGL"),
            Some(BackendPreference::WebGl)
        );
        assert_eq!(
            BackendPreference::from_name("webgpu"),
            Some(BackendPreference::WebGpu)
        );
        assert_eq!(BackendPreference::from_name("vulkan"), None);
        assert_eq!(BackendPreference::WebGl.backends(), wgpu::Backends::GL);
        assert!(!BackendPreference::Auto.backends().is_empty());
    }
}
