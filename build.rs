//! Puts libtorch's and libpython's directories on the `wt` binary's rpath, so it runs without
//! LD_LIBRARY_PATH or the venv on PATH.
fn main() {
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    pyo3_build_config::add_libpython_rpath_link_args();
}
