//! Conversion between representations (`ndfi convert`): every view's dense
//! slices of the source, decoded as the shading reads them, go through the
//! same writer a bake uses, so a converted file equals a bake straight to
//! that representation (sparse ↔ dense round trips are bit-identical).

use std::path::Path;

use crate::error::{NdfError, Result};
use crate::format::{Imposter, ImposterSink};
use crate::header::{keys, set_storage};
use crate::layout::Dtype;
use crate::params::{BakeParams, Repr};

/// Writes `src` to `out` as `repr` with values in `dtype` (the counts of a
/// sparse file are integers whatever the dtype; its colour sums take it).
/// `progress(k, V²)` after each view. Memory: one view's dense slices.
pub fn convert(
    src: &Imposter,
    out: &Path,
    repr: Repr,
    dtype: Dtype,
    progress: &dyn Fn(usize, usize),
) -> Result<()> {
    if out == src.path() || same_file(src.path(), out) {
        return Err(NdfError::Params(format!(
            "{}: the output must differ from the input",
            out.display()
        )));
    }
    let params = BakeParams {
        repr,
        dtype,
        ..src.info().params.clone()
    };
    let mut meta = src.metadata().clone();
    meta.remove(keys::STATE);
    set_storage(&mut meta, &params);
    let mut sink = ImposterSink::create(out, meta, &params)?;
    // A sparse writer takes level 0 only (see `ImposterSink`).
    let levels = match repr {
        Repr::Dense => src.info().levels.len(),
        Repr::Sparse => 1,
    };
    let views = (params.views as usize).pow(2);
    for k in 0..views {
        let counts = (0..levels).map(|l| src.view_slice(l, k));
        let sums = params
            .channels()
            .into_iter()
            .flat_map(|c| (0..levels).map(move |l| src.channel_slice(c, l, k)));
        let slices: Option<Vec<_>> = counts.chain(sums).collect();
        let slices = slices.expect("every level and view of a checked file");
        let refs: Vec<&[f32]> = slices.iter().map(|s| &s[..]).collect();
        if let Err(e) = sink.write_view(k, &refs) {
            sink.abandon();
            return Err(match e {
                // A value no bake writes (a dense count that is no count):
                // the source file is corrupt.
                NdfError::Internal(m) => NdfError::format(src.path(), None, m),
                e => e,
            });
        }
        progress(k + 1, views);
    }
    sink.finish()
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}
