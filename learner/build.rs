//! Puts libtorch's directory on the rpath of this crate's binaries and test binaries, so they run
//! without LD_LIBRARY_PATH (torch-sys tells its direct dependents where it found libtorch), and
//! records it as `WT_LIBTORCH_LIB`, so that `runtime::cuda_backend` can load the CUDA backend of
//! the same torch at run time.
fn main() {
    let dir = std::env::var("DEP_TCH_LIBTORCH_LIB").unwrap_or_default();
    if !dir.is_empty() {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    println!("cargo:rustc-env=WT_LIBTORCH_LIB={dir}");
}
