//! The exact sparse imposter (docs/design.md §5.1.1). It stores level 0
//! only, as a CSR matrix over every view's pixels (row
//! `view·W² + row·W + column`) and the `B²` bins (columns), in one of two
//! forms:
//!
//! ```text
//! level0.indptr  U32|U64 [V²·W² + 1]  row starts; U64 only past 2³² entries
//! level0.bins    U8|U16  [n]          samples form: the bin of every hit sample,
//!                                     ascending (a count is its repeats);
//!                                     counts form: each non-empty bin once
//! level0.counts  U8…     [n]          counts form only: samples in the bin
//! level0.color   F32     [n, 3]       colour files (counts form): the bin's albedo sums
//! ```
//!
//! Each channel of the film (`crate::Channel`) is one `level0.{stem}`
//! tensor of `[n, width]` f32 per-entry sums in the counts form.
//!
//! Level `l` is never stored: its pixel's count is the sum over its
//! `2^l × 2^l` block of level 0, and every level's value is
//! `count / (S²·4^l)`, one correctly rounded division, which is the dense
//! bake's value bit for bit (`crate::mip::canonical_mips` holds the dense bake to that
//! definition where its f32 mean chain would round). Channel sums of
//! level `l` are the bake's own f32 mean chain over the stored level 0. The writer
//! keeps whichever form is smaller (samples at few samples a pixel: one
//! byte a hit).
//!
//! The bake writes each tensor to an anonymous scratch file beside the
//! output as the views stream by, and assembles the file (header first)
//! when the last view is in: the sizes are known only then.

// Importers name the submodule they use: the layout sits below the header
// (which parses it), the reader and writer above it.
pub(crate) mod layout;
pub(crate) mod read;
pub(crate) mod write;

pub use layout::{SparseForm, SparseInfo};
