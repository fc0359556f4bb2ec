//! MegaMol particle list data (MMPLD) 1.0–1.3, as MegaMol's own
//! `MMPLDDataSource` reads and `MMPLDWriter` writes it. All values are
//! little-endian.
//!
//! ```text
//! file   = "MMPLD\0"  u16 version  u32 frames
//!          f32[6] bbox  f32[6] clipbox  u64 seek[frames + 1]
//! frame  = [f32 timestamp if version >= 102]  u32 lists  list*
//! list   = u8 vertex_type  u8 colour_type
//!          [f32 global_radius      if vertex_type is FLOAT_XYZ, SHORT_XYZ or DOUBLE_XYZ]
//!          [u8[4] global_rgba      if colour_type is NONE]
//!          [f32 min, f32 max       if colour_type is FLOAT_I or DOUBLE_I]
//!          u64 count
//!          [f32[6] list_bbox       if version >= 103]
//!          count × (vertex, colour) interleaved
//!          [u32 clusters  u64 bytes  u8[bytes]   if version == 101]
//! ```
//!
//! Quirks kept from MegaMol:
//! - Version 0 marks a write in progress: MegaMol's writer stores 0 first and
//!   patches the real version in when the last frame is complete.
//! - A list with vertex type NONE has no per-particle data at all (its colour
//!   type still decides which header fields follow), so it yields no particles.
//! - SHORT_XYZ coordinates are signed 16-bit integers used as coordinates
//!   unscaled (MegaMol's `VertexData_Impl<short>` is a plain `static_cast<float>`).
//! - The global colour is four bytes; MegaMol itself keeps only RGB of it. We
//!   keep all four, as stated.
//! - Unknown vertex or colour type bytes are errors here; MegaMol would read
//!   them as NONE and misparse the rest of the frame.
//! - Lists without a stored global radius (NONE, FLOAT_XYZR) get MegaMol's
//!   default of 0.05 as [`ListInfo::radius`](crate::ListInfo::radius).
//! - Before MegaMol commit fc4e784 (Dec 2019) only version 102 carried the frame
//!   timestamp, so many real version-103 files have none. We decide per frame
//!   from the seek table which reading fits.

mod read;
mod write;

pub use read::parse;
pub use write::{write, write_to, MmpldVersion, WriteOptions};

/// The file magic, NUL included.
pub(crate) const MAGIC: &[u8; 6] = b"MMPLD\0";
/// Bytes before the seek table: magic, version, frame count, two boxes.
pub(crate) const HEADER_LEN: u64 = 6 + 2 + 4 + 24 + 24;
/// Radius MegaMol assigns to lists that store none globally.
pub(crate) const MEGAMOL_DEFAULT_RADIUS: f32 = 0.05;

/// How a list stores each particle's position (MMPLD vertex type byte).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum VertexType {
    None,
    FloatXyz,
    FloatXyzr,
    ShortXyz,
    DoubleXyz,
}

impl VertexType {
    pub(crate) fn from_byte(b: u8) -> Option<Self> {
        Some(match b {
            0 => Self::None,
            1 => Self::FloatXyz,
            2 => Self::FloatXyzr,
            3 => Self::ShortXyz,
            4 => Self::DoubleXyz,
            _ => return None,
        })
    }

    pub(crate) fn byte(self) -> u8 {
        self as u8
    }

    pub(crate) fn size(self) -> usize {
        match self {
            Self::None => 0,
            Self::FloatXyz => 12,
            Self::FloatXyzr => 16,
            Self::ShortXyz => 6,
            Self::DoubleXyz => 24,
        }
    }

    /// Whether the list header carries a global radius.
    pub(crate) fn has_global_radius(self) -> bool {
        matches!(self, Self::FloatXyz | Self::ShortXyz | Self::DoubleXyz)
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Self::None => "NONE",
            Self::FloatXyz => "FLOAT_XYZ",
            Self::FloatXyzr => "FLOAT_XYZR",
            Self::ShortXyz => "SHORT_XYZ",
            Self::DoubleXyz => "DOUBLE_XYZ",
        }
    }
}

/// How a list stores each particle's colour (MMPLD colour type byte).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ColourType {
    None,
    Uint8Rgb,
    Uint8Rgba,
    FloatI,
    FloatRgb,
    FloatRgba,
    UshortRgba,
    DoubleI,
}

impl ColourType {
    pub(crate) fn from_byte(b: u8) -> Option<Self> {
        Some(match b {
            0 => Self::None,
            1 => Self::Uint8Rgb,
            2 => Self::Uint8Rgba,
            3 => Self::FloatI,
            4 => Self::FloatRgb,
            5 => Self::FloatRgba,
            6 => Self::UshortRgba,
            7 => Self::DoubleI,
            _ => return None,
        })
    }

    pub(crate) fn byte(self) -> u8 {
        self as u8
    }

    pub(crate) fn size(self) -> usize {
        match self {
            Self::None => 0,
            Self::Uint8Rgb => 3,
            Self::Uint8Rgba | Self::FloatI => 4,
            Self::FloatRgb => 12,
            Self::FloatRgba => 16,
            Self::UshortRgba | Self::DoubleI => 8,
        }
    }

    pub(crate) fn is_intensity(self) -> bool {
        matches!(self, Self::FloatI | Self::DoubleI)
    }

    pub(crate) fn is_rgb(self) -> bool {
        !matches!(self, Self::None) && !self.is_intensity()
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Self::None => "NONE",
            Self::Uint8Rgb => "UINT8_RGB",
            Self::Uint8Rgba => "UINT8_RGBA",
            Self::FloatI => "FLOAT_I",
            Self::FloatRgb => "FLOAT_RGB",
            Self::FloatRgba => "FLOAT_RGBA",
            Self::UshortRgba => "USHORT_RGBA",
            Self::DoubleI => "DOUBLE_I",
        }
    }
}
