//! Makes `wt-actor` find the libpython it was linked against (through `envs`): without the rpath
//! the loader picks whatever `libpython3.11.so` the system has instead of the one `PYO3_PYTHON`
//! was built from.
fn main() {
    pyo3_build_config::add_libpython_rpath_link_args();
}
