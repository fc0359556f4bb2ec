//! `ndfi bake` under `mpirun` (feature `mpi`): both splits at 2 and 3
//! processes write the one-process file byte for byte, on data whose
//! shares interleave in depth and tie exactly; an interrupt, a rank that
//! dies and a read failure end the job with a message and leave no file
//! that reads as complete.
#![cfg(feature = "mpi")]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use ndfi::math::SplitMix64;
use ndfi::particles::{mmpld, ParticleSet};

const NDFI: &str = env!("CARGO_BIN_EXE_ndfi");

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ndfi-mpi-cli-tests");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    let _ = std::fs::remove_file(partial(&p));
    p
}

fn partial(p: &Path) -> PathBuf {
    ndfi::ndf::partial_path(p)
}

/// `mpirun -n ranks ndfi args…` (as root in CI, more ranks than cores),
/// every rank carrying `tag` in its environment.
fn mpirun(ranks: u32, tag: &str, args: &[&str]) -> Command {
    let mut c = Command::new("mpirun");
    c.args([
        "--oversubscribe",
        "--allow-run-as-root",
        "-n",
        &ranks.to_string(),
    ])
    .args(["-x", &format!("NDFI_TEST_TAG={tag}")])
    .arg(NDFI)
    .args(args);
    c
}

fn run(c: &mut Command) -> Output {
    c.output()
        .expect("run (is mpirun installed? .ci/run installs openmpi-bin)")
}

fn ok(o: Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn ndfi(args: &[&str]) -> Output {
    Command::new(NDFI).args(args).output().unwrap()
}

/// A coloured cloud whose second half repeats the first (same centres and
/// radii, other colours): shares split the twins, so every sample of a
/// twin is a depth tie across processes, decided by the lower id.
fn write_twins(path: &Path, n: usize) {
    let mut rng = SplitMix64::new(7);
    let pos: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| rng.next_f32() * 6.0 - 3.0))
        .collect();
    let all: Vec<[f32; 3]> = pos.iter().chain(&pos).copied().collect();
    let mut set = ParticleSet::from_positions(&all, 0.3);
    set.color = Some(
        (0..2 * n)
            .map(|i| {
                if i < n {
                    [0.9, 0.2, 0.1, 1.0]
                } else {
                    [0.1, 0.3, 0.9, 1.0]
                }
            })
            .collect(),
    );
    mmpld::write(path, &set, &Default::default()).unwrap();
}

/// A LAMMPS dump with two atom types (its shares are cut after parsing).
fn write_dump(path: &Path, n: usize) {
    let mut rng = SplitMix64::new(9);
    let mut d = format!(
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n0 20\n0 20\n0 20\nITEM: ATOMS id type x y z\n"
    );
    for i in 0..n {
        let [x, y, z] = [0; 3].map(|_| rng.next_f32() * 20.0);
        d.push_str(&format!("{} {} {x} {y} {z}\n", i + 1, 1 + i % 2));
    }
    std::fs::write(path, d).unwrap();
}

#[test]
fn both_splits_write_the_one_process_file() {
    let gas = scratch("gas.mmpld");
    ok(
        ndfi(&["gen", "gas", "--n", "30000", "-o", gas.to_str().unwrap()]),
        "gen gas",
    );
    let slab = scratch("slab.mmpld");
    ok(
        ndfi(&["gen", "slab", "--n", "30000", "-o", slab.to_str().unwrap()]),
        "gen slab",
    );
    let twins = scratch("twins.mmpld");
    write_twins(&twins, 4000);
    let dump = scratch("atoms.dump");
    write_dump(&dump, 5000);
    let small = ["--res", "48", "--views", "3", "--spp", "3"];
    let cases: Vec<(&Path, Vec<&str>)> = vec![
        (&gas, small.to_vec()),
        (
            &gas,
            vec![
                "--res",
                "37",
                "--views",
                "2",
                "--repr",
                "dense",
                "--hemisphere",
            ],
        ),
        (&slab, small.to_vec()),
        (&twins, small.to_vec()),
        (&dump, [&small[..], &["--radius", "0.6"]].concat()),
    ];
    for (i, (data, opts)) in cases.iter().enumerate() {
        let one = scratch(&format!("one_{i}.ndf"));
        let mut args = vec!["bake", data.to_str().unwrap(), "-o", one.to_str().unwrap()];
        args.extend(opts);
        ok(ndfi(&args), "one-process bake");
        let want = std::fs::read(&one).unwrap();
        for ranks in [2, 3] {
            for split in ["views", "data"] {
                let out = scratch(&format!("mpi_{i}_{split}_{ranks}.ndf"));
                let args = bake_args(data, &out, split, opts);
                let o = run(&mut mpirun(ranks, "same", &args));
                let e = String::from_utf8_lossy(&o.stderr).into_owned();
                assert!(
                    o.status.success(),
                    "{}, {split}, {ranks} ranks: {e}",
                    data.display()
                );
                assert!(
                    e.contains(&format!("as {ranks} MPI processes, split by {split}")),
                    "{e}"
                );
                assert!(
                    std::fs::read(&out).unwrap() == want,
                    "{} {opts:?}, --split {split}, {ranks} ranks: not the one-process bytes",
                    data.display()
                );
            }
        }
    }
}

/// `bake DATA -o OUT --split SPLIT` and `extra`.
fn bake_args<'a>(data: &'a Path, out: &'a Path, split: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "bake",
        data.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--split",
        split,
    ];
    a.extend(extra);
    a
}

/// A bake long enough to interrupt (seconds on any machine), started with
/// `tag` on every rank.
fn long_bake(tag: &str, split: &str, out: &Path) -> (Child, PathBuf) {
    let data = scratch(&format!("long_{tag}.mmpld"));
    ok(
        ndfi(&["gen", "slab", "--n", "200000", "-o", data.to_str().unwrap()]),
        "gen",
    );
    let child = mpirun(
        2,
        tag,
        &bake_args(&data, out, split, &["--res", "384", "--views", "24"]),
    )
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    // Mid-bake: rank 0 has created the partial file.
    let start = Instant::now();
    while !partial(out).exists() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the bake never started"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    (child, data)
}

/// Waits for `child` at most `limit`; its exit status and stderr.
fn finish(mut child: Child, limit: Duration) -> (std::process::ExitStatus, String) {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut e = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut e).unwrap();
            return (status, e);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("the job hung for {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Sends signal `sig` (`-TERM`, `-KILL`) to process `pid`.
fn signal(sig: &str, pid: u32) {
    ok(
        Command::new("kill")
            .args([sig, &pid.to_string()])
            .output()
            .unwrap(),
        "kill",
    );
}

/// The pids of this test's ranks whose `OMPI_COMM_WORLD_RANK` is `rank`.
fn rank_pids(tag: &str, rank: u32) -> Vec<u32> {
    let want = [
        format!("NDFI_TEST_TAG={tag}"),
        format!("OMPI_COMM_WORLD_RANK={rank}"),
    ];
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            let Ok(env) = std::fs::read(format!("/proc/{pid}/environ")) else {
                return false;
            };
            let vars: Vec<&[u8]> = env.split(|&b| b == 0).collect();
            want.iter().all(|w| vars.contains(&w.as_bytes()))
        })
        .collect()
}

#[test]
fn sigterm_stops_every_rank_and_leaves_no_file() {
    for split in ["views", "data"] {
        let out = scratch(&format!("term_{split}.ndf"));
        let tag = format!("term-{split}-{}", std::process::id());
        let (child, data) = long_bake(&tag, split, &out);
        // What a scheduler (or Ctrl-C through mpirun) sends.
        signal("-TERM", child.id());
        let (status, e) = finish(child, Duration::from_secs(60));
        assert!(
            !status.success(),
            "{split}: an interrupted job succeeded: {e}"
        );
        assert!(e.contains("interrupted"), "{split}: {e}");
        assert!(!e.contains("panicked"), "{split}: {e}");
        assert!(
            !out.exists(),
            "{split}: an interrupted bake left {}",
            out.display()
        );
        assert!(
            !partial(&out).exists(),
            "{split}: the partial file was left"
        );
        assert!(
            rank_pids(&tag, 1).is_empty(),
            "{split}: a rank outlived the job"
        );
        std::fs::remove_file(data).ok();
    }
}

#[test]
fn a_rank_that_dies_fails_the_job() {
    for split in ["views", "data"] {
        let out = scratch(&format!("die_{split}.ndf"));
        let tag = format!("die-{split}-{}", std::process::id());
        let (child, data) = long_bake(&tag, split, &out);
        let victims = rank_pids(&tag, 1);
        assert_eq!(victims.len(), 1, "{split}: rank 1's process: {victims:?}");
        signal("-KILL", victims[0]);
        let (status, e) = finish(child, Duration::from_secs(60));
        assert!(!status.success(), "{split}: {e}");
        assert!(
            e.contains("rank 1"),
            "{split}: the message names no rank: {e}"
        );
        // Rank 0 is stopped too; at most its partial file, which reads as
        // incomplete, may be left.
        assert!(
            !out.exists(),
            "{split}: a job with a dead rank wrote {}",
            out.display()
        );
        if partial(&out).exists() {
            let r = ndfi(&["info", partial(&out).to_str().unwrap()]);
            assert!(!r.status.success(), "a partial file read as complete");
        }
        std::fs::remove_file(data).ok();
    }
}

/// Runs a 3-rank job that must fail before any file exists, and checks that
/// exactly one rank said why (`expect` in its message).
fn told_once(split: &str, data: &Path, out: &Path, extra: &[&str], expect: &[&str]) {
    let o = run(&mut mpirun(3, "told", &bake_args(data, out, split, extra)));
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "{split}: {e}");
    assert_eq!(e.matches("error:").count(), 1, "{split}: told once: {e}");
    for x in expect {
        assert!(e.contains(x), "{split}: no {x:?} in {e}");
    }
    assert!(!out.exists() && !partial(out).exists());
}

#[test]
fn a_read_failure_is_told_once_and_writes_nothing() {
    let missing = scratch("missing.mmpld");
    let out = scratch("never.ndf");
    // Twice each: the race this guards against (a quiet rank exiting before
    // the teller spoke) showed once in a full CI run.
    for split in ["views", "data", "views", "data"] {
        told_once(
            split,
            &missing,
            &out,
            &[],
            &["rank 0 of 3", "missing.mmpld"],
        );
    }
}

#[test]
fn refused_options_are_told_once() {
    let data = scratch("refused.mmpld");
    write_twins(&data, 40);
    let out = scratch("refused.ndf");
    // Parameters every rank rejects alike, and a colouring the data split
    // cannot do.
    for split in ["views", "data"] {
        told_once(
            split,
            &data,
            &out,
            &["--repr", "sparse", "--dtype", "f16"],
            &["dtype f16 applies to dense files only"],
        );
    }
    told_once(
        "data",
        &data,
        &out,
        &["--color-by", "type"],
        &["--split data takes the file's colours only"],
    );
    std::fs::remove_file(data).ok();
}
