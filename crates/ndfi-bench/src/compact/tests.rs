//! The compact forms on tiny hand-made and baked imposters.

use ndfi::math::{NormalBins, NormalMapping};
use ndfi::ndf::downsample_ndf;
use ndfi::particles::synth::SynthKind;

use super::codec::{encode, Codec};
use super::gauss::{gauss_fit, gauss_quantize, gauss_render};
use super::geom::{area_distribution, Geom};
use super::lean::{lean_lobe, lean_moments, Plane};
use super::linear::{hsh_basis, sym_eigen, Moments};
use super::measure::{measure, Config};
use super::metric::mip_error;
use super::quant::Quant;
use super::sparse::{csr_bytes, Csr};
use super::table::median_worst;

/// A deterministic tiny imposter view: counts per pixel at level 0 and
/// its mips, `[w, w, B²]`.
fn tiny_levels(g: &Geom, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = ndfi::math::SplitMix64::new(seed);
    let b2 = g.b2();
    let s = g.spp2 as usize;
    let mut l0 = vec![0.0f32; g.pixels(0) * b2];
    for px in l0.chunks_exact_mut(b2) {
        // Some pixels empty, the others a cluster of bins plus noise.
        if rng.next_f64() < 0.2 {
            continue;
        }
        let centre = (rng.next_u64() % b2 as u64) as usize;
        for _ in 0..s {
            if rng.next_f64() < 0.1 {
                continue;
            }
            let b = if rng.next_f64() < 0.6 {
                centre
            } else {
                (rng.next_u64() % b2 as u64) as usize
            };
            px[b] += 1.0;
        }
        px.iter_mut().for_each(|v| *v /= s as f32);
    }
    let mut out = vec![l0];
    for l in 1..g.levels() {
        let d = downsample_ndf(&out[l - 1], g.sides[l - 1], b2);
        out.push(d);
    }
    out
}

fn moments_of(levels: &[Vec<f32>], b2: usize) -> Moments {
    let mut m = Moments::new(b2);
    for l in levels {
        m.add(l);
    }
    m
}

#[test]
fn pca_with_every_component_reproduces_dense() {
    let g = Geom::new(8, 4, 2);
    let bins = NormalBins::new(NormalMapping::EqualArea, 4);
    let levels = tiny_levels(&g, 3);
    let u = area_distribution(&bins);
    let (basis, _) = moments_of(&levels, g.b2()).pca(&u, g.b2() - 1);
    assert_eq!(basis.k, g.b2() - 1);
    let codec = Codec::Linear {
        name: "PCA".into(),
        basis,
        quant: Quant::F32,
    };
    let refs: Vec<&[f32]> = levels.iter().map(Vec::as_slice).collect();
    let need = vec![true; g.levels()];
    let enc = encode(&codec, &g, &bins, &refs, &need);
    for (l, dec) in enc.decoded.iter().enumerate() {
        let dec = dec.as_ref().unwrap();
        let err = dec
            .iter()
            .zip(&levels[l])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(err < 1e-5, "level {l}: {err}");
    }
    assert!(enc.lin_err < 1e-5, "{}", enc.lin_err);
    assert!(mip_error(&g, &enc.decoded) < 1e-5);
    // Fewer components lose something on this noisy data.
    let (small, _) = moments_of(&levels, g.b2()).pca(&u, 2);
    let codec = Codec::Linear {
        name: "PCA".into(),
        basis: small,
        quant: Quant::F32,
    };
    let enc = encode(&codec, &g, &bins, &refs, &need);
    let err = enc.decoded[0]
        .as_ref()
        .unwrap()
        .iter()
        .zip(&levels[0])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(err > 1e-3);
}

#[test]
fn pca_loses_exactly_the_dropped_variance() {
    // The covariance accumulated from the non-zero bins is the one of
    // the residuals: K components lose the sum of the other eigenvalues.
    let g = Geom::new(8, 4, 4);
    let bins = NormalBins::new(NormalMapping::EqualArea, 4);
    let levels = tiny_levels(&g, 5);
    let u = area_distribution(&bins);
    let refs: Vec<&[f32]> = levels.iter().map(Vec::as_slice).collect();
    let need = vec![true; g.levels()];
    for k in [1, 3, 7] {
        let (basis, values) = moments_of(&levels, g.b2()).pca(&u, k);
        let dropped: f64 = values[k..].iter().sum();
        let codec = Codec::Linear {
            name: "PCA".into(),
            basis,
            quant: Quant::F32,
        };
        let enc = encode(&codec, &g, &bins, &refs, &need);
        let err: f64 = enc
            .decoded
            .iter()
            .zip(&levels)
            .map(|(d, h)| {
                d.as_ref()
                    .unwrap()
                    .iter()
                    .zip(h)
                    .map(|(a, b)| ((a - b) as f64).powi(2))
                    .sum::<f64>()
            })
            .sum();
        assert!(
            (err - dropped).abs() <= 1e-4 * dropped.max(1e-6),
            "K {k}: error {err}, dropped eigenvalues {dropped}"
        );
    }
}

#[test]
fn eigen_pairs_satisfy_the_equation() {
    let n = 5;
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            a[i * n + j] = 1.0 / (1.0 + i as f64 + j as f64) + if i == j { i as f64 } else { 0.0 };
        }
    }
    let eig = sym_eigen(a.clone(), n);
    for w in eig.windows(2) {
        assert!(w[0].0 >= w[1].0);
    }
    for (lambda, v) in &eig {
        for i in 0..n {
            let av: f64 = (0..n).map(|j| a[i * n + j] * v[j]).sum();
            assert!((av - lambda * v[i]).abs() < 1e-10);
        }
    }
}

#[test]
fn hsh_basis_is_orthonormal_and_keeps_coverage() {
    let bins = NormalBins::new(NormalMapping::EqualArea, 8);
    for (order, k) in [(1, 3), (2, 8), (3, 15)] {
        let basis = hsh_basis(&bins, order);
        assert_eq!(basis.k, k);
        let b2 = basis.b2;
        for i in 0..k {
            let ei = &basis.e[i * b2..(i + 1) * b2];
            assert!(ei.iter().sum::<f32>().abs() < 1e-5);
            for j in 0..k {
                let ej = &basis.e[j * b2..(j + 1) * b2];
                let d: f32 = ei.iter().zip(ej).map(|(a, b)| a * b).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-5, "{order}: {i} {j} {d}");
            }
        }
    }
}

#[test]
fn sparse_size_is_the_hand_count_on_two_pixels() {
    // B² = 4, S² = 4: pixel 0 all samples in bin 0, pixel 1 in 0, 1, 1, 3.
    let slice = [1.0, 0.0, 0.0, 0.0, 0.25, 0.5, 0.0, 0.25];
    let csr = Csr::encode(&slice, 4, 4);
    assert_eq!(csr.indptr, vec![0, 1, 4]);
    assert_eq!(csr.indices, vec![0, 0, 1, 3]);
    assert_eq!(csr.counts, vec![4, 1, 2, 1]);
    // indptr 3 × 4 B, indices 4 × 1 B, counts 4 × 1 B (4 fits u8).
    assert_eq!(csr.bytes(4, 4), 12 + 4 + 4);
    assert_eq!(csr.decode(4, 4), slice.to_vec());
    // At level 2 (S²·16 = 64) still u8, at level 3 (256) u16 counts.
    assert_eq!(csr_bytes(2, 4, 4, 64), 20);
    assert_eq!(csr_bytes(2, 4, 4, 256), 12 + 4 + 8);
    // More than 256 bins: u16 indices.
    assert_eq!(csr_bytes(2, 4, 17 * 17, 4), 12 + 8 + 4);
}

#[test]
fn level0_sparse_forms_are_the_hand_count_and_sum_their_mips() {
    // W 2, B 2, S 2: four pixels of counts over four bins.
    let g = Geom::new(2, 2, 2);
    let bins = NormalBins::new(NormalMapping::EqualArea, 2);
    let counts = [4, 0, 0, 0, 1, 2, 0, 1, 0, 0, 0, 0, 0, 0, 4, 0];
    let l0: Vec<f32> = counts.iter().map(|&c| c as f32 / 4.0).collect();
    let l1 = downsample_ndf(&l0, 2, 4);
    let levels = [&l0[..], &l1[..]];
    let need = [true, true];
    // indptr 4 × 4 B; counts form 5 non-zeros × (u8 bin + u8 count),
    // samples form 12 hits × u8 bin.
    for (samples, bytes) in [(false, 16 + 10), (true, 16 + 12)] {
        let enc = encode(&Codec::SparseLevel0 { samples }, &g, &bins, &levels, &need);
        assert_eq!(enc.bytes, bytes);
        assert_eq!(enc.decoded[0].as_deref(), Some(&l0[..]));
        assert_eq!(enc.decoded[1].as_deref(), Some(&l1[..]));
    }
}

#[test]
fn a_single_bin_comes_back_from_lean_and_gaussian() {
    let bins = NormalBins::new(NormalMapping::EqualArea, 8);
    let plane = Plane::new(&bins);
    let b2 = 64;
    for target in [0usize, 19, 36, 63] {
        let mut h = vec![0.0f32; b2];
        h[target] = 0.75;
        let m = lean_moments(&h, &plane);
        let mut out = vec![0.0f32; b2];
        lean_lobe(&m, 0.75, &plane, &mut out);
        assert!(
            out[target] > 0.9 * 0.75,
            "LEAN bin {target}: {}",
            out[target]
        );
        assert!((out.iter().sum::<f32>() - 0.75).abs() < 1e-5);
        let (mut lobes, mut w0) = gauss_fit(&h, 8);
        gauss_quantize(&mut lobes, &mut w0, 8);
        gauss_render(&lobes, w0, 8, 0.75, &mut out);
        assert!(
            out[target] > 0.95 * 0.75,
            "Gaussian bin {target}: {}",
            out[target]
        );
        assert!((out.iter().sum::<f32>() - 0.75).abs() < 1e-5);
    }
}

#[test]
fn the_lean_lobe_keeps_the_stored_mean() {
    // A broad cluster at the rim: the binned lobe, cut off there, is
    // moved until its mean is the stored one.
    let bins = NormalBins::new(NormalMapping::EqualArea, 8);
    let plane = Plane::new(&bins);
    let mut h = vec![0.0f32; 64];
    for (b, v) in [
        (6, 0.2),
        (7, 0.3),
        (14, 0.1),
        (15, 0.2),
        (23, 0.1),
        (5, 0.1),
    ] {
        h[b] = v;
    }
    let m = lean_moments(&h, &plane);
    let mut out = vec![0.0f32; 64];
    lean_lobe(&m, 1.0, &plane, &mut out);
    let back = lean_moments(&out, &plane);
    for i in 0..2 {
        assert!(
            (back[i] - m[i]).abs() < 0.01,
            "{i}: {} vs {}",
            back[i],
            m[i]
        );
    }
}

#[test]
fn tiny_bake_measures_every_candidate() {
    let set = SynthKind::parse("sphere-vgroove", 3000)
        .unwrap()
        .generate(1);
    let cfg = Config {
        res: 16,
        views: 2,
        bins: 8,
        spp: 4,
        pca_k: vec![4, 63],
        hsh_orders: vec![1, 3],
        gauss: true,
    };
    let t = measure(&set, "sphere-vgroove", &cfg).unwrap();
    let row = |name: &str| t.rows.iter().find(|r| r.name.starts_with(name)).unwrap();
    let dense = row("dense f32");
    assert_eq!(dense.bytes, 4 * 64 * 4 * (256 + 64 + 16 + 4 + 1));
    let sparse = row("sparse");
    assert!(sparse.exact && sparse.mip_err == Some(0.0));
    // Against the ground truth: the lossless forms lose nothing, and
    // dense f32 itself is close to it.
    for r in [dense, sparse] {
        assert!(!r.gt_loss[0].is_empty() && r.gt_loss.iter().flatten().all(|&x| x == 0.0));
    }
    assert!(median_worst(&dense.gt_psnr[0]).0 > 20.0);
    for name in [
        "sparse level 0 only, counts",
        "sparse level 0 only, samples",
    ] {
        let r = row(name);
        assert!(r.exact && r.bytes < sparse.bytes, "{name}");
    }
    assert!(dense.masked.unwrap() < dense.bytes as f64);
    assert!(sparse.bytes < dense.bytes);
    assert!(sparse.psnr[0].iter().all(|p| p.is_infinite()));
    let f16 = row("dense f16");
    assert_eq!(f16.bytes * 2, dense.bytes);
    assert!(median_worst(&f16.psnr[0]).1 > 50.0);
    let full = row("PCA K 63 f16");
    assert!(median_worst(&full.psnr[0]).1 > 45.0);
    for r in &t.rows {
        assert!(r.psnr.iter().all(|p| !p.is_empty()), "{}", r.name);
        assert_eq!(r.psnr.len(), 3, "levels 0, 2, 4");
    }
    // The fewest components lose the most.
    let k4 = median_worst(&row("PCA K 4 f16").psnr[0]).0;
    assert!(k4 < median_worst(&full.psnr[0]).0);
}
