//! Benchmarks that print numbers: the training step against PyTorch's (`train`), and the
//! inference engine per batch size against the machine's matrix-product rate (`infer`).

mod infer;
mod train;

pub use infer::{infer, InferBench};
pub use train::{train, TrainBench};

/// The median, or None for no values (callers say which flag or input left them empty).
pub(crate) fn median(v: &mut [f64]) -> Option<f64> {
    quantile(v, 0.5)
}

/// The value a share `q` of `v` lies below (the upper median for q = 0.5), or None for no values.
pub(crate) fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(((v.len() as f64 * q) as usize).min(v.len().saturating_sub(1)))
        .copied()
}
