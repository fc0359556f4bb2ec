//! The particle data a live view shows: its live NDF, where it came from,
//! and its colouring (changed live from the panel).

use crate::color::{ColorBy, ColorError, ColorSpec, Legend};
use crate::ndf::{Imposter, LiveParams};
use crate::particles::ParticleSet;
use crate::raycast::{ColorSource, Scene};

use super::{self as live, LiveView};

use super::state::DataSource;

/// The particles: their scene (inside the live view) and where they came
/// from, for the printed `ndfi render` line.
pub struct Particles {
    pub live: LiveView,
    /// Where they came from and how they are read and coloured
    /// (`data.input.color` is the colouring shown).
    pub data: DataSource,
    /// Whether the scene is framed by the data's own bounding sphere, as
    /// `ndfi render DATA` frames it (an imposter's frame may differ when
    /// `--data` is not what it was baked from).
    pub own_frame: bool,
    /// The particles as read, with the file's own colours: every
    /// re-colouring starts from them.
    pub set: std::sync::Arc<ParticleSet>,
    /// The legend of the colouring shown (none for the file's colours).
    legend: Option<Legend>,
}

impl Particles {
    /// `set`, read by `data` without colouring it
    /// ([`crate::spec::InputSpec::read_uncolored`]), in `scene`, coloured
    /// per `data.input.color`.
    pub fn new(
        set: ParticleSet,
        data: DataSource,
        scene: Scene,
        own_frame: bool,
        params: LiveParams,
    ) -> Result<Particles, String> {
        let (albedo, legend) = colors_of(&set, &data.input.color)
            .map_err(|e| format!("{}: {e}", data.path.display()))?;
        Ok(Particles {
            live: LiveView::new(scene, params).with_albedo(albedo),
            data,
            own_frame,
            set: set.into(),
            legend,
        })
    }

    /// Another view of the same particles (another tab of `ndfi serve`):
    /// the set, the scene and the colouring are shared, the live NDF is
    /// its own.
    pub fn share(&self) -> Particles {
        Particles {
            live: self.live.share(),
            data: self.data.clone(),
            own_frame: self.own_frame,
            set: self.set.clone(),
            legend: self.legend.clone(),
        }
    }

    /// Colours the particles per `color`, resampling the live NDF. Another
    /// column than the one held reads the file again (readers keep only the
    /// column asked for); the scene stays, as positions and radii do not
    /// change. On error nothing changes.
    pub fn recolor(&mut self, color: ColorSpec) -> Result<(), String> {
        let path = &self.data.path;
        let held = self.set.column.as_ref().map(|c| c.name.as_str());
        if color.column().is_some_and(|c| Some(c) != held) {
            let mut input = self.data.input.clone();
            input.color = color.clone();
            let set = input.read_uncolored(path).map_err(|e| e.to_string())?;
            if set.len() != self.set.len() {
                return Err(format!(
                    "{}: the file now holds {} particles, not {}: reopen it",
                    path.display(),
                    set.len(),
                    self.set.len()
                ));
            }
            self.set = set.into();
        }
        let (albedo, legend) =
            colors_of(&self.set, &color).map_err(|e| format!("{}: {e}", path.display()))?;
        self.live.set_albedo(albedo);
        self.legend = legend;
        self.data.input.color = color;
        Ok(())
    }

    /// The colourings the data offers: its own colours, the keywords it
    /// has data for, and its value columns.
    pub fn color_choices(&self) -> Vec<ColorBy> {
        let s = &self.set;
        let mut out = vec![ColorBy::File];
        out.extend(s.kind.as_ref().map(|_| ColorBy::Type));
        out.extend(s.kind_labels.as_ref().map(|_| ColorBy::Element));
        out.extend(s.intensity.as_ref().map(|_| ColorBy::Intensity));
        out.extend(
            s.source
                .value_columns
                .iter()
                .map(|c| ColorBy::Column(c.clone())),
        );
        out
    }

    /// The legend of the colouring shown.
    pub fn legend(&self) -> Option<&Legend> {
        self.legend.as_ref()
    }
}

/// The particles of `data`, read without colouring them (every
/// re-colouring starts from the file's own colours); none is an error.
pub fn read(data: &DataSource) -> Result<ParticleSet, String> {
    let set = data
        .input
        .read_uncolored(&data.path)
        .map_err(|e| e.to_string())?;
    if set.is_empty() {
        return Err(format!(
            "{}: the file holds no particles",
            data.path.display()
        ));
    }
    Ok(set)
}

/// The colours `color` gives `set` (the file's own for `file`), as per-bin
/// albedos where they vary or a tint where all share one, and the
/// colouring's legend.
fn colors_of(set: &ParticleSet, color: &ColorSpec) -> Result<ColorsOf, ColorError> {
    Ok(match color.colors(set)? {
        Some(c) => (
            live::colors_from(c.colors.iter().map(|c| [c[0], c[1], c[2]]).collect()),
            Some(c.legend),
        ),
        None => {
            let colors = match ColorSource::of(set, true) {
                // Already known to vary: no second scan.
                ColorSource::Particles(set) => (Some(set.albedos().into()), [1.0; 3]),
                other => (None, other.tint()),
            };
            (colors, None)
        }
    })
}

type ColorsOf = (live::Colors, Option<Legend>);

/// What was loaded: an imposter, its particles, or both.
pub struct Loaded {
    pub imposter: Option<Imposter>,
    pub particles: Option<Particles>,
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::spec::InputSpec;

    /// A dump with types and two columns, written to a temporary file.
    fn dump(name: &str) -> PathBuf {
        let mut text = String::from(
            "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n\
             0 4\n0 4\n0 4\nITEM: ATOMS id type x y z c_pe vx\n",
        );
        for i in 0..3 {
            text += &format!(
                "{} {} {i} 0 0 {} {}\n",
                i + 1,
                1 + i % 2,
                -(i as f32),
                i * 10
            );
        }
        let p = std::env::temp_dir().join(format!("ndfi-live-{}-{name}", std::process::id()));
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn recolouring_reads_another_column_and_a_failure_changes_nothing() {
        let path = dump("recolor.dump");
        let data = DataSource {
            path: path.clone(),
            input: InputSpec::default(),
        };
        let set = data.input.read_uncolored(&path).unwrap();
        let scene = Scene::new(&set);
        let mut p = Particles::new(set, data, scene, true, LiveParams::default()).unwrap();
        assert!(p.legend().is_none() && !p.live.is_colored());
        let names: Vec<String> = p.color_choices().iter().map(|c| c.name().into()).collect();
        assert_eq!(names, ["file", "type", "c_pe", "vx"]);
        let by = |by: ColorBy| ColorSpec {
            by,
            ..ColorSpec::default()
        };
        p.recolor(by(ColorBy::Column("vx".into()))).unwrap();
        assert!(
            matches!(p.legend(), Some(Legend::Ramp { title, lo, hi, .. })
            if title == "vx" && *lo == 0.0 && *hi == 20.0)
        );
        assert!(p.live.is_colored());
        let v = p.live.version();
        let e = p.recolor(by(ColorBy::Column("c_ke".into()))).unwrap_err();
        assert!(e.contains("c_ke") && e.contains("c_pe vx"), "{e}");
        assert_eq!(p.data.input.color.by, ColorBy::Column("vx".into()));
        assert_eq!(p.live.version(), v, "a failed re-colouring resampled");
        p.recolor(by(ColorBy::Type)).unwrap();
        assert!(matches!(p.legend(), Some(Legend::Swatches { .. })));
        // Back to the file's colours: none in a dump, so white again.
        p.recolor(by(ColorBy::File)).unwrap();
        assert!(p.legend().is_none() && !p.live.is_colored());
        std::fs::remove_file(&path).ok();
    }
}
