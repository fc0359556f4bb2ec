//! The volume and blend options of `render --method volume|blend`.

use super::options::{field, OptionDef, Options, SpecError};
use super::parse::{parse_blend, parse_rgb, positive_f32};
use crate::math::Image;
use crate::raycast::Camera;
use crate::shade::{Brdf, Lighting};

#[derive(Clone, Debug, PartialEq)]
pub struct VolumeSpec {
    /// Voxels along the longest box side; `None`: a voxel ≈ the mean radius.
    pub grid: Option<u32>,
    /// Budget of the volume and its mip levels, in MiB.
    pub max_mib: u64,
    pub tf: crate::volume::TransferFunction,
    pub blend: crate::volume::BlendParams,
}

impl Default for VolumeSpec {
    fn default() -> Self {
        VolumeSpec {
            grid: None,
            max_mib: crate::volume::VolumeParams::default().max_bytes >> 20,
            tf: Default::default(),
            blend: Default::default(),
        }
    }
}

impl VolumeSpec {
    /// The volume's build parameters.
    pub fn params(&self) -> crate::volume::VolumeParams {
        crate::volume::VolumeParams {
            grid: self.grid,
            max_bytes: self.max_mib.saturating_mul(1 << 20),
            ..Default::default()
        }
    }

    /// The volume `vol` of `set` ray marched (`blend`: crisp glyphs of
    /// `scene` where particles are large enough), unexposed.
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        &self,
        vol: &crate::volume::Volume,
        scene: &crate::raycast::Scene,
        set: &crate::particles::ParticleSet,
        cam: &Camera,
        brdf: &dyn Brdf,
        lighting: &Lighting,
        blend: bool,
    ) -> Image {
        if blend {
            crate::volume::render_blend(vol, scene, set, cam, brdf, lighting, &self.tf, self.blend)
        } else {
            crate::volume::render_volume(vol, cam, brdf, lighting, &self.tf)
        }
    }
}

/// A whole number, or why `v` is not `what`.
fn count<T: std::str::FromStr>(what: &'static str) -> impl Fn(&str) -> Result<T, String> {
    move |v| v.parse().map_err(|_| format!("`{v}` is not {what}"))
}

impl Options for VolumeSpec {
    const OPTIONS: &'static [OptionDef] = &[
        OptionDef::value(
            "--volume-grid",
            "N",
            "Volume grid resolution along the longest box side (default: voxel ≈ mean particle \
             radius, within --volume-max-mib).",
        ),
        OptionDef::value(
            "--volume-max-mib",
            "MIB",
            "Memory budget of the volume and its mip levels, in MiB.",
        )
        .default("1024"),
        OptionDef::value(
            "--tf-density-scale",
            "K",
            "Transfer function: density scale of the linear opacity ramp.",
        )
        .default("1"),
        OptionDef::value(
            "--tf-opacity-scale",
            "K",
            "Transfer function: opacity scale (1 = the extinction of opaque spheres at that \
             volume fraction).",
        )
        .default("1"),
        OptionDef::value(
            "--tf-color",
            "RGB",
            "Transfer function: albedo colour of the volume, linear R,G,B or grey.",
        )
        .default("1"),
        OptionDef::value(
            "--blend-px",
            "V,P",
            "Blend thresholds VOLUME_PX,PARTICLE_PX: particle radius in pixels below which only \
             the volume shows, and above which only the glyph shows.",
        )
        .default("1,4"),
    ];

    fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError> {
        match name {
            "--volume-grid" => self.grid = Some(field(name, value, count::<u32>("a voxel count"))?),
            "--volume-max-mib" => self.max_mib = field(name, value, count::<u64>("a size in MiB"))?,
            "--tf-density-scale" => self.tf.density_scale = field(name, value, positive_f32)?,
            "--tf-opacity-scale" => self.tf.opacity_scale = field(name, value, positive_f32)?,
            "--tf-color" => self.tf.color = field(name, value, parse_rgb)?,
            "--blend-px" => {
                let (v, p) = field(name, value, parse_blend)?;
                self.blend = crate::volume::BlendParams {
                    volume_px: v,
                    particle_px: p,
                };
            }
            _ => return Ok(false),
        }
        Ok(true)
    }
}
