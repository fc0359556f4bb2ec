//! Writing a sparse file (docs/design.md §5.1.1): each view's level 0 is
//! encoded in both forms into scratch streams as the views go by, and the
//! file (header first) is assembled from the smaller form when the last view
//! is in: the sizes are known only then.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use ndfi_atomic::AtomicFile;

use super::layout::{tensors, types, SparseForm, UInt};
use crate::container::header_json;
use crate::error::{NdfError, Result};
use crate::header::{keys, STATE_COMPLETE, STATE_PARTIAL};
use crate::mip::level0_count;
use crate::params::BakeParams;

/// The scratch streams of the level-0 data as the views go by, in both
/// forms, and the current view's bytes of each.
struct Streams {
    /// Row starts (u64, narrowed when assembled) and bins of the samples
    /// form; row starts, bins and counts of the counts form; then each
    /// channel's per-entry sums.
    files: Vec<File>,
    bufs: Vec<Vec<u8>>,
    hits: u64,
    entries: u64,
}

const SAMPLE_PTR: usize = 0;
const SAMPLE_BINS: usize = 1;
const COUNT_PTR: usize = 2;
const COUNT_BINS: usize = 3;
const COUNT_COUNTS: usize = 4;
/// The first channel's sums; the others follow in file order.
const CHANNEL_SUMS: usize = 5;

/// Streams a sparse imposter: view after view into scratch files, then the
/// file under [`ndfi_atomic::partial_path`] of `OUT`, renamed when complete.
pub(crate) struct SparseWriter {
    file: AtomicFile,
    params: BakeParams,
    meta: BTreeMap<String, String>,
    streams: Streams,
    next_view: usize,
}

impl SparseWriter {
    /// `meta` must not contain `state`; the writer owns that key.
    pub fn create(
        path: &Path,
        mut meta: BTreeMap<String, String>,
        params: &BakeParams,
    ) -> Result<Self> {
        let mut file =
            AtomicFile::create(path).map_err(|e| NdfError::io(&crate::partial_path(path), e))?;
        // Until the end the file is just a header saying `partial`, which
        // every reader refuses.
        meta.insert(keys::STATE.into(), STATE_PARTIAL.into());
        let header = header_json(&meta, &[], 0);
        meta.remove(keys::STATE);
        let f = file.file();
        f.write_all(&(header.len() as u64).to_le_bytes())
            .and_then(|_| f.write_all(&header))
            .map_err(|e| NdfError::io(file.tmp_path(), e))?;
        let kinds = CHANNEL_SUMS + params.channels().len();
        let files = (0..kinds)
            .map(|_| ndfi_atomic::scratch_file(path))
            .collect::<std::io::Result<Vec<_>>>()
            .map_err(|e| NdfError::io(path, e))?;
        let mut bufs = vec![Vec::new(); kinds];
        for k in [SAMPLE_PTR, COUNT_PTR] {
            bufs[k].extend_from_slice(&0u64.to_le_bytes());
        }
        Ok(SparseWriter {
            file,
            params: params.clone(),
            meta,
            streams: Streams {
                files,
                bufs,
                hits: 0,
                entries: 0,
            },
            next_view: 0,
        })
    }

    /// Encodes view `view` (the next in order) from its level-0 counts and
    /// each channel's level-0 sums (`sums`, in file order), dense, and
    /// appends it.
    pub fn write_view(&mut self, view: usize, level0: &[f32], sums: &[&[f32]]) -> Result<()> {
        assert_eq!(view, self.next_view, "views arrive in file order");
        let channels = self.params.channels();
        assert_eq!(sums.len(), channels.len(), "the sums of every channel");
        self.next_view += 1;
        let p = &self.params;
        let b2 = (p.bins * p.bins) as usize;
        let s2 = p.spp * p.spp;
        let t = types(p, 0);
        let st = &mut self.streams;
        for (px, bins) in level0.chunks_exact(b2).enumerate() {
            // Most pixels of most views are empty: skip them on their bits.
            if bins.iter().fold(0, |a, v| a | v.to_bits()) != 0 {
                for (b, &v) in bins.iter().enumerate() {
                    if v.to_bits() == 0 {
                        continue;
                    }
                    let k = level0_count(v, s2).ok_or_else(|| {
                        NdfError::Internal(format!(
                            "view {view}, pixel {px}, bin {b}: {v} is not a count over S² = {s2}"
                        ))
                    })?;
                    if k == 0 {
                        // -0.0, say, from a converted file: no samples.
                        continue;
                    }
                    t.bins.put_n(&mut st.bufs[SAMPLE_BINS], b as u64, k);
                    t.bins.put(&mut st.bufs[COUNT_BINS], b as u64);
                    t.counts.put(&mut st.bufs[COUNT_COUNTS], k);
                    for (k, (s, c)) in sums.iter().zip(&channels).enumerate() {
                        let (out, width) = (&mut st.bufs[CHANNEL_SUMS + k], c.width());
                        for ch in 0..width {
                            out.extend_from_slice(&s[(px * width + ch) * b2 + b].to_le_bytes());
                        }
                    }
                    st.hits += k;
                    st.entries += 1;
                }
            }
            st.bufs[SAMPLE_PTR].extend_from_slice(&st.hits.to_le_bytes());
            st.bufs[COUNT_PTR].extend_from_slice(&st.entries.to_le_bytes());
        }
        for (file, buf) in st.files.iter_mut().zip(&mut st.bufs) {
            file.write_all(buf)
                .map_err(|e| NdfError::io(self.file.tmp_path(), e))?;
            buf.clear();
        }
        Ok(())
    }

    /// The form to write: counts where channels need it (their sums go
    /// with each bin) or where it is smaller.
    fn form(&self) -> SparseForm {
        let p = &self.params;
        let t = types(p, 0);
        let samples = self.streams.hits * t.bins.size() as u64;
        let counts = self.streams.entries * (t.bins.size() + t.counts.size()) as u64;
        if !p.channels().is_empty() || counts < samples {
            SparseForm::Counts
        } else {
            SparseForm::Samples
        }
    }

    /// Assembles the file from the scratch streams (written with
    /// `state = partial`, then the header is rewritten `complete`), syncs
    /// and renames it. On a failure the partial file is removed.
    pub fn finish(mut self) -> Result<()> {
        let views = (self.params.views as usize).pow(2);
        assert_eq!(self.next_view, views, "every view was written");
        let form = self.form();
        let entries = match form {
            SparseForm::Samples => self.streams.hits,
            SparseForm::Counts => self.streams.entries,
        };
        let table = tensors(&self.params, form, entries);
        self.meta.insert(keys::STATE.into(), STATE_COMPLETE.into());
        let final_header = header_json(&self.meta, &table, 0);
        self.meta.insert(keys::STATE.into(), STATE_PARTIAL.into());
        let partial_header = header_json(&self.meta, &table, final_header.len());
        assert_eq!(partial_header.len(), final_header.len());
        let narrow = types(&self.params, entries).indptr == UInt::U32;
        let parts: Vec<usize> = match form {
            SparseForm::Samples => vec![SAMPLE_PTR, SAMPLE_BINS],
            SparseForm::Counts => [COUNT_PTR, COUNT_BINS, COUNT_COUNTS]
                .into_iter()
                .chain(CHANNEL_SUMS..self.streams.files.len())
                .collect(),
        };
        let tmp = self.file.tmp_path().to_path_buf();
        let io = |e| NdfError::io(&tmp, e);
        let out = self.file.file();
        out.set_len(0).map_err(io)?;
        out.seek(SeekFrom::Start(0)).map_err(io)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, &mut *out);
        w.write_all(&(final_header.len() as u64).to_le_bytes())
            .map_err(io)?;
        w.write_all(&partial_header).map_err(io)?;
        for k in parts {
            let file = &mut self.streams.files[k];
            file.seek(SeekFrom::Start(0)).map_err(io)?;
            if narrow && (k == SAMPLE_PTR || k == COUNT_PTR) {
                copy_narrowed(file, &mut w).map_err(io)?;
            } else {
                std::io::copy(file, &mut w).map_err(io)?;
            }
        }
        w.flush().map_err(io)?;
        drop(w);
        out.seek(SeekFrom::Start(8)).map_err(io)?;
        out.write_all(&final_header).map_err(io)?;
        let path = self.file.path().to_path_buf();
        self.file.commit().map_err(|e| NdfError::io(&path, e))
    }

    /// Removes the partial file (and, with the writer, the scratch files).
    pub fn abandon(self) {}
}

/// Copies a stream of u64 LE as u32 LE (every value fits: checked by the
/// caller through the entry count).
fn copy_narrowed(src: &mut File, dst: &mut impl Write) -> std::io::Result<()> {
    let mut buf = vec![0u8; 1 << 20];
    let mut out = Vec::with_capacity(buf.len() / 2);
    loop {
        let mut n = 0;
        while n < buf.len() {
            match src.read(&mut buf[n..])? {
                0 => break,
                r => n += r,
            }
        }
        if n % 8 != 0 {
            return Err(std::io::Error::other("row-start stream is not whole u64s"));
        }
        out.clear();
        for c in buf[..n].chunks_exact(8) {
            let v = u64::from_le_bytes(c.try_into().expect("8 bytes"));
            out.extend_from_slice(&(v as u32).to_le_bytes());
        }
        dst.write_all(&out)?;
        if n < buf.len() {
            return Ok(());
        }
    }
}
