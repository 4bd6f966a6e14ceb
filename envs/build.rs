//! Makes this crate's binaries and tests find the libpython they were linked against, and bakes in
//! the venv the build used.
//!
//! Without the rpath the loader picks whatever `libpython3.11.so` the system has (Debian's 3.11.2
//! here) instead of the one `PYO3_PYTHON` was built from (pyenv's 3.11.7).
fn main() {
    pyo3_build_config::add_libpython_rpath_link_args();

    // `envs::env::init_python` falls back to this venv when WT_VENV is unset at run time.
    println!("cargo:rerun-if-env-changed=WT_VENV");
    if let Ok(venv) = std::env::var("WT_VENV") {
        if !venv.is_empty() {
            println!("cargo:rustc-env=WT_VENV_BUILT={venv}");
        }
    }
}
