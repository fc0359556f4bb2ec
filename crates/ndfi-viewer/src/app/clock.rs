//! Frame times for `--frame-times` and the panel: each re-render's cost,
//! and each frame's whole interval (egui and GL painting included).

use std::time::Instant;

/// One re-rendered frame for `--frame-times`.
#[derive(Clone, Copy, Debug)]
pub struct FrameTime {
    pub frame: u64,
    /// What the frame did (`view`, `refine`, `exact`, `mips`, `reshade`, `baked`).
    pub kind: &'static str,
    pub render_ms: f64,
    /// From this frame's start to the next one's (its whole cost,
    /// egui and GL painting included).
    pub interval_ms: Option<f64>,
}

/// The frames drawn so far and the last one's figures.
#[derive(Default)]
pub struct FrameClock {
    last_frame: Option<Instant>,
    /// The last frame's interval, ms.
    pub interval_ms: f64,
    /// The last re-render's time, ms.
    pub render_ms: f64,
    times: Vec<FrameTime>,
}

impl FrameClock {
    /// A frame starts at `now`: the interval that just ended is the last
    /// frame's whole cost.
    pub fn tick(&mut self, frame_no: u64, now: Instant) {
        if let Some(t) = self.last_frame {
            self.interval_ms = (now - t).as_secs_f64() * 1e3;
            if let Some(last) = self.times.last_mut() {
                if last.frame + 1 == frame_no {
                    last.interval_ms = Some(self.interval_ms);
                }
            }
        }
        self.last_frame = Some(now);
    }

    /// Frame `frame_no` re-rendered (`kind`) in `total` ms.
    pub fn record(&mut self, frame_no: u64, kind: &'static str, total: f64) {
        self.render_ms = total;
        self.times.push(FrameTime {
            frame: frame_no,
            kind,
            render_ms: total,
            interval_ms: None,
        });
    }

    /// Render and frame-interval statistics for `--frame-times`: over all
    /// re-rendered frames, then by what the frame did.
    pub fn summary(&self) -> Option<String> {
        let times = &self.times[..];
        if times.is_empty() {
            return None;
        }
        let stat = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            let n = v.len().max(1);
            let mean = v.iter().sum::<f64>() / n as f64;
            let at = |q: usize| {
                v.get((v.len() * q / 100).min(v.len().saturating_sub(1)))
                    .copied()
            };
            (mean, at(50).unwrap_or(f64::NAN), at(95).unwrap_or(f64::NAN))
        };
        // The first frame pays for texture creation and window start.
        let rest = if times.len() > 1 { &times[1..] } else { times };
        let line = |ts: &[&FrameTime]| {
            let (rm, r50, r95) = stat(ts.iter().map(|t| t.render_ms).collect());
            let (im, i50, _) = stat(ts.iter().filter_map(|t| t.interval_ms).collect());
            format!(
                "render mean {rm:.2} ms, median {r50:.2}, p95 {r95:.2}; \
                 frame interval mean {im:.2} ms, median {i50:.2} ({:.1} fps)",
                1e3 / i50.max(1e-9)
            )
        };
        let all: Vec<&FrameTime> = rest.iter().collect();
        let mut out = format!("frames {}: {}", all.len(), line(&all));
        let mut kinds: Vec<&str> = rest.iter().map(|t| t.kind).collect();
        kinds.dedup();
        kinds.sort_unstable();
        kinds.dedup();
        for k in kinds {
            let ts: Vec<&FrameTime> = rest.iter().filter(|t| t.kind == k).collect();
            out += &format!("\n  {k} ({} frames): {}", ts.len(), line(&ts));
        }
        Some(out)
    }
}
