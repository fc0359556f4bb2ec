//! Times one synthetic generator and reports peak memory.
//!
//! `cargo run --release -p ndfi-particles --example synth_bench -- slab 48000000 [seed]`
//!
//! Peak RSS (VmHWM) is per process, so run one size per invocation.

use std::time::Instant;

use ndfi_particles::synth::{self, SynthKind};

fn vm_hwm_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("slab", String::as_str);
    let n: usize = args.get(1).map_or(Ok(1_000_000), |s| s.parse())?;
    let seed: u64 = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let kind = SynthKind::parse(name, n)?;
    let before = vm_hwm_kib().unwrap_or(0);
    let t = Instant::now();
    let set = synth::generate(&kind, seed);
    let secs = t.elapsed().as_secs_f64();
    let peak = vm_hwm_kib().unwrap_or(0);
    let data = set.len() * (12 + if set.kind.is_some() { 4 } else { 0 });
    println!(
        "{name} n={n} got={} threads={} time={secs:.3}s peak_rss={:.1}MiB (start {:.1}MiB) data={:.1}MiB peak/data={:.2} lists={:?} checksum={:016x}",
        set.len(),
        rayon::current_num_threads(),
        peak as f64 / 1024.0,
        before as f64 / 1024.0,
        data as f64 / (1 << 20) as f64,
        peak as f64 * 1024.0 / data.max(1) as f64,
        set.lists.iter().map(|l| l.range.len()).collect::<Vec<_>>(),
        set.checksum(),
    );
    Ok(())
}
