//! The MPI driver: one bake run by every process of an `mpirun`/`srun` job.
//!
//! Every collective is called by every rank in the same order, view after
//! view, so the job cannot fall out of step. Failures:
//! - a read error on any rank is agreed on before the file is created
//!   ([`Job::first_failure`]), and the first failing rank says why;
//! - an error or an interrupt during the bake ends the job through
//!   `MPI_Abort` once rank 0 has removed its partial file (the CLI does this
//!   on any error), so that no rank waits forever on a message;
//! - a rank that dies is noticed by the MPI runtime, which ends the job.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use mpi::collective::SystemOperation;
use mpi::datatype::{Partition, PartitionMut};
use mpi::environment::Universe;
use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::traits::*;
use mpi::Threading;
use ndfi_math::ViewGrid;
use ndfi_ndf::{
    bake_to_file, scene_views, view_camera, BakeParams, BakeSummary, DatasetInfo, NdfError, Result,
    ViewHits, ViewSource,
};
use ndfi_particles::{Checksum, ParticleSet};
use ndfi_raycast::{Camera, Scene};

use crate::{
    checksum_phase, frame_center, frame_of, peak_rss_bytes, share_box, share_hits, tile_ranges,
    tile_rows, view_owners, Split, TileMerge, CHECKSUM_PHASES,
};

/// Status word leading a message of hits.
const HITS: u64 = 0;
/// The sender was interrupted and sends no more views.
const STOPPED: u64 = 1;

/// An MPI job (the library is initialised while it lives).
pub struct Job {
    _universe: Universe,
    world: SimpleCommunicator,
}

/// What a distributed bake did, on rank 0.
#[derive(Clone, Debug)]
pub struct JobSummary {
    pub bake: BakeSummary,
    pub ranks: u32,
    /// Peak resident memory of each rank, in bytes.
    pub peak_rss: Vec<u64>,
    /// Bytes each rank sent to others (payload only).
    pub sent: Vec<u64>,
}

impl Job {
    /// Initialises MPI. Views are exchanged from whichever thread prepares
    /// the next view, one call at a time, so the library must allow calls
    /// from several threads (`MPI_THREAD_SERIALIZED` at least).
    pub fn init() -> std::result::Result<Job, String> {
        let (universe, threading) = mpi::initialize_with_threading(Threading::Multiple)
            .ok_or("MPI was already initialised")?;
        if threading < Threading::Serialized {
            return Err(format!(
                "this MPI library gives thread level {threading:?}; ndfi needs Serialized or Multiple"
            ));
        }
        let world = universe.world();
        Ok(Job {
            _universe: universe,
            world,
        })
    }

    pub fn rank(&self) -> u32 {
        self.world.rank() as u32
    }

    pub fn size(&self) -> u32 {
        self.world.size() as u32
    }

    /// [`ParticleSet::uniform_color`] of the whole dataset whose shares
    /// (in rank order) the ranks hold (a collective).
    pub fn uniform_color(&self, share: &ParticleSet) -> Option<[f32; 3]> {
        const N: usize = 5;
        let mine = crate::color_facts(share);
        let mut all = vec![0f32; N * self.size() as usize];
        self.world.all_gather_into(&mine[..], &mut all[..]);
        let facts: Vec<[f32; N]> = all
            .chunks_exact(N)
            .map(|c| c.try_into().expect("N a rank"))
            .collect();
        crate::uniform_color(&facts)
    }

    /// Particles of the whole dataset whose shares the ranks hold (a
    /// collective).
    pub fn particles(&self, share: &ParticleSet) -> u64 {
        let mut n = 0u64;
        self.world
            .all_reduce_into(&(share.len() as u64), &mut n, SystemOperation::sum());
        n
    }

    /// The lowest rank for which `failed` holds, if any (a collective).
    pub fn first_failure(&self, failed: bool) -> Option<u32> {
        let mut lowest = 0i32;
        let mine = if failed { self.rank() as i32 } else { i32::MAX };
        self.world
            .all_reduce_into(&mine, &mut lowest, SystemOperation::min());
        (lowest != i32::MAX).then_some(lowest as u32)
    }

    /// Blocks until every rank has called it (a collective).
    pub fn barrier(&self) {
        self.world.barrier();
    }

    /// Blocks until rank 0 ends the job (with [`Self::abort`]): where a rank
    /// that stopped waits, so that rank 0 removes its partial file first.
    pub fn wait_for_root(&self) -> ! {
        let mut never = 0u8;
        self.world.process_at_rank(0).receive_into(&mut never);
        // Rank 0 never sends it; should it, end the job anyway.
        self.abort(1)
    }

    /// Ends every rank of the job with `code`.
    pub fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }

    /// Bakes `set` into `out`: the whole dataset with [`Split::Views`], this
    /// rank's share (particles of [`crate::Share::range`], in order) with
    /// [`Split::Data`]. Rank 0 writes the file and returns the summary;
    /// the others return `None`. `progress` and `stop` as for
    /// [`ndfi_ndf::bake_interruptible`]; progress is called on rank 0 only.
    pub fn bake(
        &self,
        split: Split,
        set: &ParticleSet,
        params: &BakeParams,
        out: &std::path::Path,
        progress: &dyn Fn(usize, usize),
        stop: &AtomicBool,
    ) -> Result<Option<JobSummary>> {
        params.validate()?;
        // Sample indices are u32 words.
        let samples_per_view = (params.res as u64 * params.spp as u64).pow(2);
        if samples_per_view > u32::MAX as u64 {
            return Err(NdfError::Params(format!(
                "{samples_per_view} samples a view are too many for a distributed bake; \
                 lower --res or --spp"
            )));
        }
        let start = Instant::now();
        let sent = AtomicU64::new(0);
        let (dataset, scene, first_id) = match split {
            Split::Views => {
                let d = DatasetInfo::of(set);
                (d, Scene::with_frame(set, d.frame), 0)
            }
            Split::Data => {
                let (d, first) = self.dataset_of_shares(set)?;
                (d, Scene::with_frame_ids(set, d.frame, first), first)
            }
        };
        if dataset.particles == 0 {
            return Err(NdfError::Params("the particle set is empty".into()));
        }
        let albedo = params.color.then(|| set.albedos());
        let directions = ViewGrid::new(params.views, params.hemisphere).directions();
        let camera = |k: usize| view_camera(dataset.frame, directions[k], params.res);
        let total = directions.len();
        let (rank, ranks) = (self.rank(), self.size());
        let owners = view_owners(total, ranks);
        let exchange = Exchange {
            params,
            ranks,
            rank,
            sent: &sent,
            merge: Mutex::new(TileMerge::default()),
        };
        let result = if rank == 0 {
            let own = scene_views(&scene, params);
            let prepare = |k: usize| -> Result<ViewSource<'_>> {
                let cam = camera(k);
                match split {
                    Split::Views if owners[k] == 0 => own(k),
                    Split::Views => exchange.receive_hits(owners[k], cam).map(ViewSource::Hits),
                    Split::Data => exchange
                        .composite(&scene, cam, albedo.as_deref(), first_id, stop)
                        .map(|h| ViewSource::Hits(h.expect("rank 0 gathers"))),
                }
            };
            bake_to_file(
                &dataset,
                params,
                out,
                albedo.as_deref(),
                // Occlusion needs every sphere in one scene (refused before).
                None,
                &prepare,
                progress,
                stop,
            )
            .map(Some)
        } else {
            let run = || -> Result<()> {
                match split {
                    Split::Views => {
                        for k in (0..total).filter(|&k| owners[k] == rank) {
                            if stop.load(Ordering::Relaxed) {
                                exchange.send_stopped();
                                return Err(NdfError::Interrupted);
                            }
                            let sampler = scene.sampler(&camera(k), params.spp);
                            let hits = ViewHits::from_sampler(&sampler, albedo.as_deref());
                            exchange.send_hits(&hits);
                        }
                    }
                    Split::Data => {
                        for k in 0..total {
                            exchange.composite(
                                &scene,
                                camera(k),
                                albedo.as_deref(),
                                first_id,
                                stop,
                            )?;
                        }
                    }
                }
                Ok(())
            };
            run().map(|()| None)
        };
        let file = result?;
        // Every rank's figures, to rank 0 (the last collective of a bake).
        let mine = [peak_rss_bytes(), sent.load(Ordering::Relaxed)];
        let root = self.world.process_at_rank(0);
        if rank != 0 {
            root.gather_into(&mine[..]);
            return Ok(None);
        }
        let mut all = vec![0u64; 2 * ranks as usize];
        root.gather_into_root(&mine[..], &mut all[..]);
        let file = file.expect("rank 0 writes");
        Ok(Some(JobSummary {
            bake: BakeSummary::new(out, params, file, scene.memory_bytes() as u64, start),
            ranks,
            peak_rss: all.iter().step_by(2).copied().collect(),
            sent: all.iter().skip(1).step_by(2).copied().collect(),
        }))
    }

    /// The whole dataset's count, checksum and frame from the shares (every
    /// rank gets them), and where this rank's share starts.
    fn dataset_of_shares(&self, set: &ParticleSet) -> Result<(DatasetInfo, u32)> {
        let (rank, ranks) = (self.rank() as usize, self.size() as usize);
        let mut lens = vec![0u64; ranks];
        self.world
            .all_gather_into(&(set.len() as u64), &mut lens[..]);
        let particles: u64 = lens.iter().sum();
        let first = lens[..rank].iter().sum::<u64>();
        if particles > u32::MAX as u64 {
            return Err(NdfError::Params(format!(
                "{particles} particles: ids must fit in 32 bits"
            )));
        }
        let (lo, hi) = share_box(set);
        let (mut glo, mut ghi) = ([0f64; 3], [0f64; 3]);
        self.world
            .all_reduce_into(&lo[..], &mut glo[..], SystemOperation::min());
        self.world
            .all_reduce_into(&hi[..], &mut ghi[..], SystemOperation::max());
        let mut radius = 0f64;
        let mine = set.radius_about(frame_center(glo, ghi));
        self.world
            .all_reduce_into(&mine, &mut radius, SystemOperation::max());
        // The checksum runs through the shares in order, phase by phase.
        let mut state = Checksum::of_count(particles).0;
        for phase in 0..CHECKSUM_PHASES {
            if rank > 0 {
                self.world
                    .process_at_rank(rank as i32 - 1)
                    .receive_into(&mut state);
            }
            let mut h = Checksum(state);
            checksum_phase(set, phase, &mut h);
            state = h.0;
            if ranks > 1 {
                let next = (rank + 1) % ranks;
                if rank + 1 < ranks {
                    self.world.process_at_rank(next as i32).send(&state);
                } else if phase + 1 < CHECKSUM_PHASES {
                    self.world.process_at_rank(0).send(&state);
                }
                if rank == 0 && phase + 1 < CHECKSUM_PHASES {
                    self.world
                        .process_at_rank(ranks as i32 - 1)
                        .receive_into(&mut state);
                }
            }
        }
        // The last rank holds the result; everyone learns it.
        self.world
            .process_at_rank(ranks as i32 - 1)
            .broadcast_into(&mut state);
        Ok((
            DatasetInfo {
                particles,
                checksum: state,
                frame: frame_of(glo, ghi, radius),
            },
            first as u32,
        ))
    }
}

/// One rank's side of the per-view messages.
struct Exchange<'a> {
    params: &'a BakeParams,
    ranks: u32,
    rank: u32,
    sent: &'a AtomicU64,
    /// This rank's tile, reused view after view (no fresh pages to fault in).
    merge: Mutex<TileMerge>,
}

impl Exchange<'_> {
    /// The world communicator, made where it is used: the handle is not
    /// `Sync`, and views are prepared on whichever thread rayon picks.
    fn world(&self) -> SimpleCommunicator {
        SimpleCommunicator::world()
    }

    fn count(&self, bytes: usize) {
        self.sent.fetch_add(bytes as u64, Ordering::Relaxed);
    }

    /// Sends a view's hits to rank 0: a header, then the three arrays.
    fn send_hits(&self, hits: &ViewHits) {
        let world = self.world();
        let root = world.process_at_rank(0);
        let header = [
            HITS,
            hits.rows().start as u64,
            hits.rows().end as u64,
            hits.normals().len() as u64,
            hits.albedo().len() as u64,
        ];
        root.send(&header[..]);
        root.send(hits.counts());
        root.send(hits.normals().as_flattened());
        root.send(hits.albedo().as_flattened());
        self.count(header.len() * 8 + hits.payload_bytes() as usize);
    }

    /// Tells rank 0 that no more views come from here.
    fn send_stopped(&self) {
        let world = self.world();
        world.process_at_rank(0).send(&[STOPPED, 0, 0, 0, 0][..]);
    }

    /// The next hits `from` sends, for view camera `cam`, checked.
    fn receive_hits(&self, from: u32, cam: Camera) -> Result<ViewHits> {
        let world = self.world();
        let src = world.process_at_rank(from as i32);
        let mut header = [0u64; 5];
        src.receive_into(&mut header[..]);
        if header[0] == STOPPED {
            return Err(NdfError::Interrupted);
        }
        let bad = |m: String| NdfError::Protocol(format!("rank {from} sent {m}"));
        let [_, r0, r1, n, na] = header;
        let (w, h) = (cam.width() as u64, cam.height() as u64);
        let most = w * h * (self.params.spp as u64).pow(2);
        if r0 > r1 || r1 > h || n > most || (na != 0 && na != n) {
            return Err(bad(format!("a malformed view header {header:?}")));
        }
        let mut counts = vec![0u32; ((r1 - r0) * w) as usize];
        src.receive_into(&mut counts[..]);
        let mut normals = vec![[0f32; 2]; n as usize];
        src.receive_into(normals.as_flattened_mut());
        let mut albedo = vec![[0f32; 3]; na as usize];
        src.receive_into(albedo.as_flattened_mut());
        ViewHits::new(
            cam,
            self.params.spp,
            r0 as u32..r1 as u32,
            counts,
            normals,
            albedo,
        )
    }

    /// One view of a data-parallel bake, on every rank: agree on stopping,
    /// sample the share, swap each tile's hits, composite this rank's tile,
    /// gather the tiles on rank 0 (which gets the whole view's hits).
    fn composite(
        &self,
        scene: &Scene,
        cam: Camera,
        albedo: Option<&[[f32; 3]]>,
        first_id: u32,
        stop: &AtomicBool,
    ) -> Result<Option<ViewHits>> {
        let world = self.world();
        let mut any_stop = 0u8;
        world.all_reduce_into(
            &(stop.load(Ordering::Relaxed) as u8),
            &mut any_stop,
            SystemOperation::max(),
        );
        if any_stop != 0 {
            return Err(NdfError::Interrupted);
        }
        let (color, spp, p) = (albedo.is_some(), self.params.spp, self.ranks as usize);
        let mine = share_hits(scene, &cam, spp, albedo, first_id);
        let ranges = tile_ranges(&mine, color, &cam, spp, self.ranks);
        let count = |n: usize| -> Result<i32> {
            i32::try_from(n).map_err(|_| {
                NdfError::Protocol("a tile's hits are too many for one MPI message".into())
            })
        };
        let send_counts = ranges
            .iter()
            .map(|r| count(r.len()))
            .collect::<Result<Vec<_>>>()?;
        let send_displs = ranges
            .iter()
            .map(|r| count(r.start))
            .collect::<Result<Vec<_>>>()?;
        let mut recv_counts = vec![0i32; p];
        world.all_to_all_into(&send_counts[..], &mut recv_counts[..]);
        let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
        let recv_displs = recv_counts
            .iter()
            .scan(0usize, |at, &c| {
                let d = *at;
                *at += c as usize;
                Some(count(d))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut theirs = vec![0u32; total];
        world.all_to_all_varcount_into(
            &Partition::new(&mine[..], &send_counts[..], &send_displs[..]),
            &mut PartitionMut::new(&mut theirs[..], &recv_counts[..], &recv_displs[..]),
        );
        let own = ranges[self.rank as usize].len();
        self.count((mine.len() - own) * 4);
        drop(mine);
        let rows = tile_rows(cam.height(), self.ranks, self.rank);
        let tile = {
            let mut merge = self.merge.lock().expect("one view at a time");
            merge.reset(&cam, spp, rows, color);
            for (&d, &c) in recv_displs.iter().zip(&recv_counts) {
                merge
                    .merge(&theirs[d as usize..d as usize + c as usize])
                    .map_err(|m| NdfError::Protocol(format!("hits from another rank: {m}")))?;
            }
            merge.hits(cam, spp)?
        };
        drop(theirs);
        if self.rank != 0 {
            self.send_hits(&tile);
            return Ok(None);
        }
        let mut all = vec![tile];
        for from in 1..self.ranks {
            all.push(self.receive_hits(from, cam)?);
        }
        ViewHits::concat(all).map(Some)
    }
}
