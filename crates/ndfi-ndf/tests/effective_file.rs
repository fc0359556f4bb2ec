//! The effective-BRDF table survives its file: what `write` stores,
//! `try_open` returns bit for bit; other files are told apart or rejected.

mod common;

use common::{bake_open, random_spheres, scratch};
use ndfi_ndf::{BakeParams, EffectiveBrdf};
use ndfi_shade::Lambert;

#[test]
fn write_then_open_round_trips_and_imposters_are_not_tables() {
    let params = BakeParams {
        res: 8,
        views: 2,
        bins: 4,
        spp: 2,
        ..BakeParams::default()
    };
    let imp = bake_open(&random_spheres(30, 3), &params, "eff-src.ndf");
    let brdf = Lambert { albedo: [0.7; 3] };
    let eff = EffectiveBrdf::compute(&imp, &brdf, 4, 1).unwrap();
    let out = scratch("eff.ndf");
    eff.write(&out, "lambert").unwrap();
    let back = EffectiveBrdf::try_open(&out).unwrap().expect("a table");
    assert_eq!(back, eff);
    // An imposter is a safetensors file too, but not a table.
    assert!(EffectiveBrdf::try_open(imp.path()).unwrap().is_none());
    // A table cut short is an error, not a smaller table.
    let bytes = std::fs::read(&out).unwrap();
    let cut = scratch("eff-cut.ndf");
    std::fs::write(&cut, &bytes[..bytes.len() - 4]).unwrap();
    assert!(EffectiveBrdf::try_open(&cut).is_err());
}
