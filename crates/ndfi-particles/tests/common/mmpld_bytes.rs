//! A tiny MMPLD builder, written from the format description (not the
//! reader): hand-built files for the reader's tests (`tests/mmpld.rs`) and
//! for other crates' tests, which include this file by path
//! (`#[path = ".../ndfi-particles/tests/common/mmpld_bytes.rs"]`).
//!
//! `ListSpec::data` is the list's interleaved (vertex, colour) records,
//! as the caller encodes them; everything around them is built here.
#![allow(dead_code)]

#[derive(Clone)]
pub struct ListSpec {
    pub vertex: u8,
    pub colour: u8,
    pub radius: f32,
    pub rgba: [u8; 4],
    pub range: (f32, f32),
    pub count: u64,
    pub bbox: [f32; 6],
    pub data: Vec<u8>,
    pub clusters: (u32, Vec<u8>),
}

impl ListSpec {
    pub fn new(vertex: u8, colour: u8, count: u64, data: Vec<u8>) -> Self {
        ListSpec {
            vertex,
            colour,
            radius: 0.75,
            rgba: [51, 102, 153, 204],
            range: (-1.0, 2.0),
            count,
            bbox: [-9.0, -8.0, -7.0, 7.0, 8.0, 9.0],
            data,
            clusters: (3, vec![1, 2, 3, 4, 5]),
        }
    }

    pub fn bytes(&self, version: u16) -> Vec<u8> {
        let mut b = vec![self.vertex, self.colour];
        if matches!(self.vertex, 1 | 3 | 4) {
            b.extend(self.radius.to_le_bytes());
        }
        if self.colour == 0 {
            b.extend(self.rgba);
        } else if matches!(self.colour, 3 | 7) {
            b.extend(self.range.0.to_le_bytes());
            b.extend(self.range.1.to_le_bytes());
        }
        b.extend(self.count.to_le_bytes());
        if version >= 103 {
            self.bbox.iter().for_each(|v| b.extend(v.to_le_bytes()));
        }
        b.extend(&self.data);
        if version == 101 {
            b.extend(self.clusters.0.to_le_bytes());
            b.extend((self.clusters.1.len() as u64).to_le_bytes());
            b.extend(&self.clusters.1);
        }
        b
    }
}

pub fn frame_bytes(version: u16, timestamp: Option<f32>, lists: &[ListSpec]) -> Vec<u8> {
    let mut b = Vec::new();
    if let Some(t) = timestamp {
        b.extend(t.to_le_bytes());
    }
    b.extend((lists.len() as u32).to_le_bytes());
    for l in lists {
        b.extend(l.bytes(version));
    }
    b
}

pub const HEADER_BOX: [f32; 6] = [-10.0, -20.0, -30.0, 10.0, 20.0, 30.0];

pub fn file_bytes(version: u16, frames: &[Vec<u8>]) -> Vec<u8> {
    let mut b = b"MMPLD\0".to_vec();
    b.extend(version.to_le_bytes());
    b.extend((frames.len() as u32).to_le_bytes());
    for v in HEADER_BOX.iter().chain(&HEADER_BOX) {
        b.extend(v.to_le_bytes());
    }
    let mut at = (60 + 8 * (frames.len() + 1)) as u64;
    for f in frames {
        b.extend(at.to_le_bytes());
        at += f.len() as u64;
    }
    b.extend(at.to_le_bytes());
    frames.iter().for_each(|f| b.extend(f));
    b
}

/// One frame with the timestamp the version prescribes (1.3: current layout).
pub fn one_frame(version: u16, lists: &[ListSpec]) -> Vec<u8> {
    let ts = (version >= 102).then_some(4.5);
    file_bytes(version, &[frame_bytes(version, ts, lists)])
}
