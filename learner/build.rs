//! Records where the libtorch this crate links lives (`WT_LIBTORCH_LIB`), so that `device()` can
//! load libtorch's CUDA backend from the same torch at run time (see `train::cuda_backend`).
fn main() {
    let dir = std::env::var("DEP_TCH_LIBTORCH_LIB").unwrap_or_default();
    println!("cargo:rustc-env=WT_LIBTORCH_LIB={dir}");
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
}
