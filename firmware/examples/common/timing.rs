//! The timing method of `step_timing` and `part_timing`, the same as
//! `bench/pinocchio/pinocchio_bench.cpp`'s: the median, over batches, of the time per call.

use std::time::Instant;

/// Median ns per call of `f` over `batches` batches of `batch` calls (`f` gets the call's index
/// within its batch).
pub fn median_ns(mut f: impl FnMut(usize), batch: usize, batches: usize) -> f64 {
    let mut t: Vec<f64> = (0..batches)
        .map(|_| {
            let t0 = Instant::now();
            for i in 0..batch {
                f(i);
            }
            t0.elapsed().as_nanos() as f64 / batch as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}
