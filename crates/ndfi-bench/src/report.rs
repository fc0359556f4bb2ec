//! Figures, their targets, and printing them as aligned text or Markdown;
//! the machine facts; timing and peak-memory probes.

use std::time::Instant;

/// The target for a figure.
#[derive(Clone, Copy, Debug)]
pub enum Target {
    AtLeast(f64),
    AtMost(f64),
}

impl Target {
    /// Above 1 the target is met, whichever way it points.
    fn ratio(self, median: f64) -> f64 {
        match self {
            Target::AtLeast(t) => median / t,
            Target::AtMost(t) => t / median,
        }
    }

    fn describe(self, unit: &str) -> String {
        match self {
            Target::AtLeast(t) => format!("≥ {} {unit}", num(t)),
            Target::AtMost(t) => format!("≤ {} {unit}", num(t)),
        }
    }
}

/// One measured quantity: every run's value, in `unit`.
pub struct Figure {
    pub name: String,
    pub unit: &'static str,
    pub values: Vec<f64>,
    pub target: Option<Target>,
}

impl Figure {
    pub fn new(name: impl Into<String>, unit: &'static str, values: Vec<f64>) -> Figure {
        Figure {
            name: name.into(),
            unit,
            values,
            target: None,
        }
    }

    /// A single measurement (a size, a one-off peak).
    pub fn once(name: impl Into<String>, unit: &'static str, value: f64) -> Figure {
        Figure::new(name, unit, vec![value])
    }

    pub fn at_least(mut self, t: f64) -> Figure {
        self.target = Some(Target::AtLeast(t));
        self
    }

    /// The target only where the figure is measured at the target's size.
    pub fn target_if(mut self, applies: bool, t: Target) -> Figure {
        if applies {
            self.target = Some(t);
        }
        self
    }

    pub fn median(&self) -> f64 {
        median(&self.values)
    }

    fn min_max(&self) -> (f64, f64) {
        let lo = self.values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self
            .values
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    }

    fn cells(&self) -> [String; 6] {
        let (lo, hi) = self.min_max();
        let spread = if self.values.len() > 1 {
            format!("{}–{}", num(lo), num(hi))
        } else {
            "—".into()
        };
        let (target, ratio) = match self.target {
            Some(t) => {
                let r = t.ratio(self.median());
                let verdict = if r >= 1.0 { "met" } else { "MISSED" };
                (t.describe(self.unit), format!("{r:.2}× {verdict}"))
            }
            None => ("—".into(), "—".into()),
        };
        [
            num(self.median()),
            spread,
            self.unit.to_string(),
            self.values.len().to_string(),
            target,
            ratio,
        ]
    }
}

/// One WHICH's figures and the notes that say what they mean.
pub struct Section {
    pub title: String,
    pub figures: Vec<Figure>,
    pub notes: Vec<String>,
}

impl Section {
    pub fn new(title: impl Into<String>) -> Section {
        Section {
            title: title.into(),
            figures: Vec::new(),
            notes: Vec::new(),
        }
    }

    pub fn push(&mut self, f: Figure) {
        self.figures.push(f);
    }

    pub fn note(&mut self, n: impl Into<String>) {
        self.notes.push(n.into());
    }

    pub fn print(&self, markdown: bool) {
        if markdown {
            self.print_markdown();
        } else {
            self.print_text();
        }
    }

    fn print_text(&self) {
        println!("\n== {} ==", self.title);
        let w = self.figures.iter().map(|f| f.name.chars().count()).max();
        for f in &self.figures {
            let [med, spread, unit, runs, target, ratio] = f.cells();
            let pad = w.unwrap_or(0) - f.name.chars().count();
            let mut line = format!(
                "  {}{}  {med:>9} {unit:<9} (min–max {spread}, runs {runs})",
                f.name,
                " ".repeat(pad)
            );
            if f.target.is_some() {
                line += &format!("  (target {target}: {ratio})");
            }
            println!("{line}");
        }
        for n in &self.notes {
            println!("  note: {n}");
        }
    }

    fn print_markdown(&self) {
        println!("\n### {}\n", self.title);
        println!("| figure | median | min–max | unit | runs | target | ratio |");
        println!("|---|--:|--:|---|--:|---|---|");
        for f in &self.figures {
            let [med, spread, unit, runs, target, ratio] = f.cells();
            println!(
                "| {} | {med} | {spread} | {unit} | {runs} | {target} | {ratio} |",
                f.name.replace('|', "\\|")
            );
        }
        if !self.notes.is_empty() {
            println!();
            for n in &self.notes {
                println!("- {}", n.replace('|', "\\|"));
            }
        }
    }
}

/// Three significant digits, without exponents for the ranges we print.
pub fn num(v: f64) -> String {
    let a = v.abs();
    if !v.is_finite() {
        format!("{v}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// Wall seconds of each of `runs` calls of `f`, and the last call's result.
pub fn time_runs<T>(runs: usize, mut f: impl FnMut() -> T) -> (Vec<f64>, T) {
    let mut secs = Vec::with_capacity(runs);
    let mut last = None;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let v = std::hint::black_box(f());
        secs.push(t.elapsed().as_secs_f64());
        last = Some(v);
    }
    (secs, last.expect("at least one run"))
}

/// `amount / s` for each time `s`, scaled by `scale` (1e-6 for "M …/s").
pub fn rates(amount: f64, secs: &[f64], scale: f64) -> Vec<f64> {
    secs.iter().map(|s| amount / s * scale).collect()
}

/// A field of /proc/self/status in bytes (`VmHWM`, `VmRSS`), on Linux.
pub fn status_bytes(key: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.split(':').next() == Some(key))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Restarts the peak-RSS counter (VmHWM) at the current RSS, so a figure's
/// peak is its own and not an earlier figure's (Linux ≥ 4.0). False where
/// that is impossible: then VmHWM is the process's peak so far.
pub fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

pub const MIB: f64 = (1u64 << 20) as f64;

/// One whole run of `cmd`: its wall seconds and its own peak RSS in bytes
/// (from `wait4`; 0 where the platform does not say). Fails with the
/// command's stderr if it exits non-zero.
pub fn run_process(mut cmd: std::process::Command) -> anyhow::Result<(f64, u64)> {
    use anyhow::{bail, Context};
    use std::process::Stdio;
    cmd.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let t = Instant::now();
    let mut child = cmd.spawn().with_context(|| format!("starting {cmd:?}"))?;
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut stderr);
    }
    let (ok, peak) = wait_with_peak(&mut child)?;
    let secs = t.elapsed().as_secs_f64();
    if !ok {
        bail!("{cmd:?} failed: {}", stderr.trim());
    }
    Ok((secs, peak))
}

/// Waits for `child`: whether it succeeded, and its peak RSS in bytes.
#[cfg(unix)]
fn wait_with_peak(child: &mut std::process::Child) -> anyhow::Result<(bool, u64)> {
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: `rusage` is plain old data, valid all zeros.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: the pointers are to live locals; the pid is our own child,
    // reaped here once (std's `Child` is not waited on again).
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if r != pid {
        anyhow::bail!("wait4: {}", std::io::Error::last_os_error());
    }
    let ok = libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0;
    // Linux reports ru_maxrss in KiB.
    Ok((ok, usage.ru_maxrss as u64 * 1024))
}

#[cfg(not(unix))]
fn wait_with_peak(child: &mut std::process::Child) -> anyhow::Result<(bool, u64)> {
    Ok((child.wait()?.success(), 0))
}

fn command_line(cmd: &str, args: &[&str]) -> Option<String> {
    let out = std::process::Command::new(cmd).args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Machine facts printed once above the figures.
pub fn machine_facts() -> Vec<(&'static str, String)> {
    let nproc = std::thread::available_parallelism().map_or(0, |n| n.get());
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let mem = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            let l = s.lines().find(|l| l.starts_with("MemTotal:"))?;
            let kib: f64 = l.split_whitespace().nth(1)?.parse().ok()?;
            Some(format!("{:.1} GiB", kib / MIB))
        })
        .unwrap_or_else(|| "unknown".into());
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "unknown".into());
    let profile = if cfg!(debug_assertions) {
        "debug (figures are not meaningful: build with --release)"
    } else {
        "release"
    };
    vec![
        ("command", std::env::args().collect::<Vec<_>>().join(" ")),
        (
            "date",
            command_line("date", &["-u", "+%Y-%m-%d %H:%M UTC"]).unwrap_or_default(),
        ),
        // The commit this binary was built from (build.rs), not the
        // current directory's checkout.
        ("git", env!("NDFI_GIT_COMMIT").to_string()),
        ("ndfi", env!("CARGO_PKG_VERSION").to_string()),
        ("build", profile.to_string()),
        ("cpu", cpu),
        ("nproc", nproc.to_string()),
        ("rayon threads", rayon::current_num_threads().to_string()),
        ("memory", mem),
        ("load average at start", load),
    ]
}

pub fn print_machine(markdown: bool) {
    let facts = machine_facts();
    if markdown {
        println!("## ndfi bench\n");
        for (k, v) in facts {
            println!("- {k}: `{v}`");
        }
        println!("\nMedians of the runs; ratios are to the target (> 1: met).");
    } else {
        println!("ndfi bench — medians of the runs; ratios to the target (> 1: met)");
        for (k, v) in facts {
            println!("  {k:<22} {v}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn ratios_point_the_same_way_for_both_targets() {
        assert_eq!(Target::AtLeast(2.0).ratio(3.0), 1.5);
        assert_eq!(Target::AtMost(30.0).ratio(20.0), 1.5);
        let f = Figure::new("x", "s", vec![20.0, 10.0, 40.0]).target_if(true, Target::AtMost(30.0));
        let cells = f.cells();
        assert_eq!(cells[0], "20.0");
        assert_eq!(cells[1], "10.0–40.0");
        assert_eq!(cells[5], "1.50× met");
    }

    #[test]
    fn status_reads_this_process() {
        if std::path::Path::new("/proc/self/status").exists() {
            assert!(status_bytes("VmRSS").is_some_and(|b| b > 0));
            assert!(status_bytes("NoSuchField").is_none());
        }
    }
}
