//! Where libtorch runs and with how many threads: the device `runtime.device` asks for (loading
//! libtorch's CUDA backend where a driver is), and the sizes of its thread pools.

use tch::Device;

use crate::config::DeviceChoice;
use crate::error::ConfigError;

/// The device `runtime.device` asks for: `cuda` is an error where there is no usable CUDA device
/// (rather than libtorch's panic at the first tensor), `auto` is CUDA where there is one. Both
/// first load libtorch's CUDA backend ([`cuda_backend`]).
pub fn device(choice: DeviceChoice) -> Result<Device, ConfigError> {
    if choice == DeviceChoice::Cpu {
        return Ok(Device::Cpu);
    }
    let backend = cuda_backend();
    match choice {
        DeviceChoice::Cuda if !tch::Cuda::is_available() => Err(ConfigError::Invalid {
            key: "runtime.device".into(),
            reason: format!(
                "is \"cuda\", but libtorch sees no CUDA device ({}); set it to \"auto\" or \"cpu\"",
                match backend {
                    Ok(()) => "its CUDA backend is loaded, so this machine has no usable GPU",
                    Err(why) => why.as_str(),
                }
            ),
        }),
        DeviceChoice::Cuda => Ok(Device::Cuda(0)),
        DeviceChoice::Auto | DeviceChoice::Cpu => Ok(Device::cuda_if_available()),
    }
}

/// The libtorch this binary runs on, as results record it: `torch 2.13.0+cu130 (MKL, oneDNN,
/// OpenMP; CUDA device: none)`.
pub fn torch_build() -> String {
    let yes = |b: bool, name: &'static str| b.then_some(name);
    let parts: Vec<&str> = [
        yes(tch::utils::has_mkl(), "MKL"),
        yes(tch::utils::has_mkldnn(), "oneDNN"),
        yes(tch::utils::has_openmp(), "OpenMP"),
    ]
    .into_iter()
    .flatten()
    .collect();
    let cuda = if tch::Cuda::is_available() {
        format!("{} CUDA devices", tch::Cuda::device_count())
    } else {
        "no CUDA device".into()
    };
    format!(
        "torch {} ({}; {cuda})",
        env!("WT_TORCH_VERSION"),
        parts.join(", ")
    )
}

/// Loads libtorch's CUDA backend (`libtorch_cuda.so` of the torch this crate was built against)
/// into the process, once, where an NVIDIA driver is installed or `WT_CUDA=1` asks for it; the
/// reason where not. Linking it instead would not do: nothing calls into it, so the linker drops
/// it (tch-rs #980), and kept with `--no-as-needed` it costs every process, GPU or not, about
/// 380 MB of resident memory and 0.3 s of start-up (`wt --version`, measured here). It must load
/// before libtorch is first asked about CUDA, which caches the answer.
pub fn cuda_backend() -> &'static Result<(), String> {
    static BACKEND: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    BACKEND.get_or_init(|| {
        let forced = std::env::var("WT_CUDA").is_ok_and(|v| v == "1");
        if !forced && dl_open("libcuda.so.1", libc::RTLD_LAZY).is_err() {
            return Err("no NVIDIA driver here: libcuda.so.1 does not load".into());
        }
        let lib = std::path::Path::new(env!("WT_LIBTORCH_LIB")).join("libtorch_cuda.so");
        if !lib.exists() {
            return Err(format!(
                "the torch this binary was built against has no CUDA backend: no {}",
                lib.display()
            ));
        }
        // Global, so that the backend's symbols resolve for what libtorch loads after it.
        dl_open(&lib.to_string_lossy(), libc::RTLD_NOW | libc::RTLD_GLOBAL)
            .map_err(|why| format!("{} does not load: {why}", lib.display()))
    })
}

/// `dlopen(name, flags)`, keeping the library loaded for the process's life (libtorch's
/// registered backend, and the driver, must stay); dlerror's text where it fails.
fn dl_open(name: &str, flags: i32) -> Result<(), String> {
    let c_name = std::ffi::CString::new(name).map_err(|_| format!("{name}: a NUL in the name"))?;
    // SAFETY: dlopen reads a valid C string; the handle is deliberately never closed.
    if !unsafe { libc::dlopen(c_name.as_ptr(), flags) }.is_null() {
        return Ok(());
    }
    // SAFETY: dlerror returns null or a C string owned by libc, copied out before any other
    // dl* call could overwrite it.
    let why = unsafe { libc::dlerror() };
    Err(if why.is_null() {
        "unknown error".into()
    } else {
        unsafe { std::ffi::CStr::from_ptr(why) }
            .to_string_lossy()
            .into_owned()
    })
}

/// Sets libtorch's intra-op pool to `threads` for the calling thread (OpenMP keeps the setting
/// per thread: a thread of our own must call this itself), and its inter-op pool too on the
/// first call of the process: libtorch refuses (with an exception tch turns into a panic) to resize the inter-op
/// pool once it exists, so later calls leave it at the first size.
pub fn set_threads(threads: usize) {
    static INTEROP: std::sync::Once = std::sync::Once::new();
    tch::set_num_threads(threads as i32);
    INTEROP.call_once(|| tch::set_num_interop_threads(threads as i32));
}
