use ndfi_math::Vec3;
use ndfi_particles::BoundingSphere;
use ndfi_shade::az_el_direction;

use crate::geom::f32v;

/// Orthonormal, right-handed view frame (docs/design.md §2): `omega` points from the
/// scene towards the camera, `right × up = omega`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewBasis {
    pub omega: Vec3,
    pub right: Vec3,
    pub up: Vec3,
}

/// Below this `|f × up|` the up hint is treated as parallel to the view.
const PARALLEL_EPS: f64 = 1e-9;

impl ViewBasis {
    /// `f = −ω; right = normalize(f × up); up' = right × f`. When `ω ∥ up`
    /// the fallback up is `+y` (or `+z` if `ω ∥ +y`), so looking straight down
    /// `+z` gives `right = +x`, `up' = +y` (a map view).
    pub fn from_direction(omega: Vec3, up: Vec3) -> ViewBasis {
        let omega = omega.normalize();
        let f = -omega;
        let mut r = f.cross(up.normalize());
        if r.length() < PARALLEL_EPS {
            let fallback = if f.cross(Vec3::Y).length() < PARALLEL_EPS {
                Vec3::Z
            } else {
                Vec3::Y
            };
            r = f.cross(fallback);
        }
        let right = r.normalize();
        let up = right.cross(f).normalize();
        ViewBasis { omega, right, up }
    }

    /// View from azimuth/elevation in degrees, `+z` up: az = 0, el = 0 looks
    /// from `+x`. At the poles (`el = ±90`) the `+z` up is parallel to the view
    /// and the fallback of [`Self::from_direction`] applies.
    pub fn from_az_el(az_deg: f64, el_deg: f64) -> ViewBasis {
        ViewBasis::from_direction(az_el_direction(az_deg, el_deg), Vec3::Z)
    }

    /// `(n·right, n·up', n·ω)`.
    #[inline]
    pub fn to_view(&self, n: Vec3) -> Vec3 {
        Vec3::new(n.dot(self.right), n.dot(self.up), n.dot(self.omega))
    }

    /// Inverse of [`Self::to_view`].
    #[inline]
    pub fn to_world(&self, n: Vec3) -> Vec3 {
        self.right * n.x + self.up * n.y + self.omega * n.z
    }
}

/// Parallel projection along `−ω`. The window is the square `[−R/zoom, R/zoom]²`
/// in (right, up') around `c + pan` fitted to the shorter image side, with
/// square pixels; row 0 at the top.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrthoCamera {
    pub basis: ViewBasis,
    pub frame: BoundingSphere,
    pub zoom: f64,
    /// Window centre offset in (right, up') world units.
    pub pan: [f64; 2],
    pub width: u32,
    pub height: u32,
}

impl PerspectiveCamera {
    /// Unit direction `normalize(f + x·right + y·up')` of the ray through
    /// plane point `(x, y)` at unit distance.
    #[inline]
    pub(crate) fn dir(&self, x: f64, y: f64) -> [f32; 3] {
        f32v((-self.basis.omega + self.basis.right * x + self.basis.up * y).normalize())
    }
}

/// Pinhole camera at `c + ω·distance` looking at `c`; `fov_y_deg` spans the
/// image height, square pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PerspectiveCamera {
    pub basis: ViewBasis,
    pub frame: BoundingSphere,
    pub distance: f64,
    pub fov_y_deg: f64,
    pub width: u32,
    pub height: u32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Camera {
    Ortho(OrthoCamera),
    Perspective(PerspectiveCamera),
}

/// A ray in coordinates relative to the frame centre `c` (f32 after the
/// offset is removed in f64). `dir` is unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: [f32; 3],
    pub dir: [f32; 3],
}

impl Camera {
    /// The framing of docs/design.md §2: the bounding sphere exactly fills the square.
    pub fn ortho(frame: BoundingSphere, basis: ViewBasis, width: u32, height: u32) -> Camera {
        Camera::Ortho(OrthoCamera {
            basis,
            frame,
            zoom: 1.0,
            pan: [0.0; 2],
            width,
            height,
        })
    }

    pub fn perspective(
        frame: BoundingSphere,
        basis: ViewBasis,
        distance: f64,
        fov_y_deg: f64,
        width: u32,
        height: u32,
    ) -> Camera {
        Camera::Perspective(PerspectiveCamera {
            basis,
            frame,
            distance,
            fov_y_deg,
            width,
            height,
        })
    }

    pub fn basis(&self) -> &ViewBasis {
        match self {
            Camera::Ortho(c) => &c.basis,
            Camera::Perspective(c) => &c.basis,
        }
    }

    pub fn frame(&self) -> BoundingSphere {
        match self {
            Camera::Ortho(c) => c.frame,
            Camera::Perspective(c) => c.frame,
        }
    }

    pub fn width(&self) -> u32 {
        match self {
            Camera::Ortho(c) => c.width,
            Camera::Perspective(c) => c.width,
        }
    }

    pub fn height(&self) -> u32 {
        match self {
            Camera::Ortho(c) => c.height,
            Camera::Perspective(c) => c.height,
        }
    }

    /// The same view at another resolution (the pyramid's finest level).
    pub fn with_resolution(mut self, width: u32, height: u32) -> Camera {
        match &mut self {
            Camera::Ortho(c) => (c.width, c.height) = (width, height),
            Camera::Perspective(c) => (c.width, c.height) = (width, height),
        }
        self
    }

    /// Point `(px, py)` of the image (pixel units, `(0,0)` the top-left
    /// corner, y down) mapped to centred coordinates: `(a, b)` with the
    /// shorter side spanning `[−1, 1]`, b up.
    #[inline]
    fn centred(&self, px: f64, py: f64) -> (f64, f64) {
        let (w, h) = (self.width() as f64, self.height() as f64);
        let s = 2.0 / w.min(h);
        ((px - 0.5 * w) * s, (0.5 * h - py) * s)
    }

    /// Orthographic image-plane coordinates `(u, v)` (world units along
    /// right/up' relative to `c`) of the centred point `(a, b)` (see
    /// [`Self::centred`]); every sample position of an orthographic view
    /// goes through here.
    #[inline]
    pub(crate) fn ortho_uv(c: &OrthoCamera, a: f64, b: f64) -> (f64, f64) {
        let half = c.frame.radius / c.zoom;
        (c.pan[0] + a * half, c.pan[1] + b * half)
    }

    /// The ray through image point `(px, py)`, relative to `c`.
    /// Orthographic rays start on the plane `ω·x = R` (in front of every
    /// sphere); perspective rays start at the eye.
    pub fn ray(&self, px: f64, py: f64) -> Ray {
        let (a, b) = self.centred(px, py);
        match self {
            Camera::Ortho(c) => {
                let (u, v) = Self::ortho_uv(c, a, b);
                let o = c.basis.right * u + c.basis.up * v + c.basis.omega * c.frame.radius;
                Ray {
                    origin: f32v(o),
                    dir: f32v(-c.basis.omega),
                }
            }
            Camera::Perspective(c) => {
                let (x, y) = Self::persp_xy(c, a, b);
                Ray {
                    origin: f32v(c.basis.omega * c.distance),
                    dir: c.dir(x, y),
                }
            }
        }
    }

    /// Perspective image-plane coordinates at unit distance along `f`: the
    /// ray through a sample has direction `normalize(f + x·right + y·up')`.
    #[inline]
    fn persp_xy(c: &PerspectiveCamera, a: f64, b: f64) -> (f64, f64) {
        let t = (0.5 * c.fov_y_deg.to_radians()).tan();
        let (w, h) = (c.width as f64, c.height as f64);
        // `centred` scales by the shorter side; fov spans the height.
        let k = t * w.min(h) / h;
        (a * k, b * k)
    }

    /// Plane coordinates of image point `(px, py)` that the tile splatter
    /// bins by: orthographic `(u, v)` in world units, perspective `(x, y)`
    /// of [`Self::persp_xy`]. Both grow to the right and upwards.
    #[inline]
    pub(crate) fn plane_xy(&self, px: f64, py: f64) -> (f64, f64) {
        let (a, b) = self.centred(px, py);
        match self {
            Camera::Ortho(c) => Self::ortho_uv(c, a, b),
            Camera::Perspective(c) => Self::persp_xy(c, a, b),
        }
    }
}
