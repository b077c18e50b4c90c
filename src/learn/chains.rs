//! Independent chains of steps on the learner's threads.
//!
//! A PPO update is, per network, a chain of mini-batch steps that must run in order (each step
//! reads the weights the last one wrote), while the networks themselves are independent: actor
//! `i` never reads actor `j` or a critic. dfdx's CPU matmul splits one product over the rayon
//! pool, which on the trainer's 2 × 128 networks and 2,500-row mini-batches gains nothing (an
//! update took the same time on one thread as on two, and every elementwise op runs on one
//! anyway). So the chains run side by side instead, each step on a worker whose rayon pool has
//! one thread (gemm then takes its serial path, with the same blocking: the same bits).
//!
//! A worker takes the idle chain with the most steps left, so that three equal chains on two
//! workers finish in 1.5 chain-lengths, not 2: the third chain's steps are shared out as the
//! others free a worker. Every chain's steps run in their own order on their own data, so the
//! result does not depend on which worker ran what, nor on how many there are.

use std::sync::Mutex;

use crate::error::{Error, Result};

/// A sequence of steps that must run in order; distinct chains share nothing mutable.
pub(crate) trait StepChain: Send {
    /// Steps in the chain.
    fn len(&self) -> usize;
    /// Runs step `k` (called with `k = 0, 1, …, len − 1`, in that order).
    fn step(&mut self, k: usize) -> Result<()>;
}

/// Threads the learner runs chains on: single-thread rayon pools, one per worker.
pub(crate) struct ChainWorkers {
    pools: Vec<rayon::ThreadPool>,
}

impl ChainWorkers {
    /// As many workers as the current rayon pool has threads: the global pool's
    /// (`RAYON_NUM_THREADS` included), or that of a pool the trainer is built inside.
    pub(crate) fn new() -> Result<Self> {
        Self::with_workers(rayon::current_num_threads())
    }

    /// `n` workers (at least one).
    pub(crate) fn with_workers(n: usize) -> Result<Self> {
        let pools = (0..n.max(1))
            .map(|i| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .thread_name(move |_| format!("learner-{i}"))
                    .build()
                    .map_err(|e| Error::Config(format!("the learner's threads: {e}")))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { pools })
    }

    /// Runs every chain to its end (or to its first error). Returns the error of the earliest
    /// failing step, ties going to the chain listed first: the one a serial loop over steps,
    /// then chains, would have met first.
    pub(crate) fn run(&self, chains: Vec<&mut dyn StepChain>) -> Result<()> {
        let n = chains.len();
        let schedule = Mutex::new(Schedule {
            lens: chains.iter().map(|c| c.len()).collect(),
            next: vec![0; n],
            busy: vec![false; n],
            failed: (0..n).map(|_| None).collect(),
        });
        let chains: Vec<Mutex<&mut dyn StepChain>> = chains.into_iter().map(Mutex::new).collect();
        let work = || worker(&schedule, &chains);
        let (first, rest) = self.pools.split_first().expect("at least one worker");
        std::thread::scope(|s| {
            for pool in rest.iter().take(n.saturating_sub(1)) {
                s.spawn(|| pool.install(work));
            }
            first.install(work);
        });
        let failed = schedule.into_inner().expect("a worker panicked").failed;
        match failed.into_iter().flatten().min_by_key(|(k, _)| *k) {
            None => Ok(()),
            Some((_, e)) => Err(e),
        }
    }
}

/// Which step each chain is at, which chains a worker holds, and where chains failed.
struct Schedule {
    lens: Vec<usize>,
    next: Vec<usize>,
    busy: Vec<bool>,
    /// The step at which a chain failed, and its error (the chain stops there).
    failed: Vec<Option<(usize, Error)>>,
}

impl Schedule {
    /// The idle, unfinished chain with the most steps left (the first such on ties).
    fn claim(&mut self) -> Option<(usize, usize)> {
        let c = (0..self.next.len())
            .filter(|&c| !self.busy[c] && self.failed[c].is_none() && self.next[c] < self.lens[c])
            .max_by_key(|&c| (self.lens[c] - self.next[c], std::cmp::Reverse(c)))?;
        self.busy[c] = true;
        Some((c, self.next[c]))
    }
}

fn worker(schedule: &Mutex<Schedule>, chains: &[Mutex<&mut dyn StepChain>]) {
    loop {
        let Some((c, k)) = schedule.lock().expect("a worker panicked").claim() else {
            return;
        };
        let outcome = chains[c].lock().expect("a worker panicked").step(k);
        let mut s = schedule.lock().expect("a worker panicked");
        s.busy[c] = false;
        match outcome {
            Ok(()) => s.next[c] = k + 1,
            Err(e) => s.failed[c] = Some((k, e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records which steps ran, in order; fails at `fail_at`.
    struct Probe {
        len: usize,
        ran: Vec<usize>,
        fail_at: Option<usize>,
        name: &'static str,
    }

    impl StepChain for Probe {
        fn len(&self) -> usize {
            self.len
        }
        fn step(&mut self, k: usize) -> Result<()> {
            self.ran.push(k);
            // Long enough that the workers interleave.
            std::thread::sleep(std::time::Duration::from_micros(200));
            match self.fail_at {
                Some(f) if f == k => Err(Error::Diverged(format!("{} at {k}", self.name))),
                _ => Ok(()),
            }
        }
    }

    fn probe(len: usize, fail_at: Option<usize>, name: &'static str) -> Probe {
        Probe {
            len,
            ran: Vec::new(),
            fail_at,
            name,
        }
    }

    #[test]
    fn every_chain_runs_its_steps_in_order() {
        for workers in [1, 2, 3] {
            let pool = ChainWorkers::with_workers(workers).unwrap();
            let mut chains = [
                probe(7, None, "a"),
                probe(3, None, "b"),
                probe(0, None, "c"),
            ];
            pool.run(chains.iter_mut().map(|c| c as &mut dyn StepChain).collect())
                .unwrap();
            for c in &chains {
                assert_eq!(c.ran, (0..c.len).collect::<Vec<_>>(), "{workers} workers");
            }
        }
    }

    #[test]
    fn the_earliest_failing_step_is_reported_and_its_chain_stops() {
        let pool = ChainWorkers::with_workers(2).unwrap();
        let mut chains = [
            probe(6, Some(4), "a"),
            probe(6, Some(2), "b"),
            probe(6, None, "c"),
        ];
        let err = pool
            .run(chains.iter_mut().map(|c| c as &mut dyn StepChain).collect())
            .unwrap_err();
        assert!(err.to_string().contains("b at 2"), "{err}");
        assert_eq!(chains[1].ran, vec![0, 1, 2]);
        assert_eq!(chains[0].ran, vec![0, 1, 2, 3, 4]);
        assert_eq!(chains[2].ran.len(), 6);
    }

    #[test]
    fn a_worker_runs_with_a_one_thread_pool() {
        struct Threads(Vec<usize>);
        impl StepChain for Threads {
            fn len(&self) -> usize {
                3
            }
            fn step(&mut self, _: usize) -> Result<()> {
                self.0.push(rayon::current_num_threads());
                Ok(())
            }
        }
        let pool = ChainWorkers::with_workers(2).unwrap();
        let (mut a, mut b) = (Threads(Vec::new()), Threads(Vec::new()));
        pool.run(vec![&mut a, &mut b]).unwrap();
        assert!(a.0.iter().chain(&b.0).all(|&n| n == 1));
    }
}
