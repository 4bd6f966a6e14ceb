//! Puts libtorch's directory on the rpath of this crate's test binaries, so they run without
//! LD_LIBRARY_PATH (torch-sys tells its direct dependents where it found libtorch).
fn main() {
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
