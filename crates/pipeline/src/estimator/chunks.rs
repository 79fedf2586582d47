//! Replay's batched network runs shared with helper threads: a batch of held frames is cut
//! into chunks of rows, each handed to a helper as soon as it is full, so the network runs
//! on one core while the pipeline builds the next frames on the other; when the batch is
//! released the pipeline's thread runs what no helper has taken and waits for the rest.
//! Every chunk runs the same plan, so who runs it changes no bit of its answer: a plan for
//! the whole chunk, or the one-frame plan run frame by frame over it.

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::thread::JoinHandle;

use mocap_infer::OnnxModel;

/// Rows per chunk when helpers share the runs: small enough that a helper starts soon
/// after a batch begins, large enough that a run is near the per-frame cost of a large
/// batch (`cargo bench -p mocap-infer --bench infer -- batched`). On 2 cores, e2e / hybrid
/// replay: 953× / 926× real time at 4 rows, 1009–1040× / 931–965× at 8, 893× / 889× at 16
/// (`cargo bench -p mocap-pipeline --bench pipeline -- replay/default_13/.*lanes`).
pub(super) const CHUNK_ROWS: usize = 8;

/// One chunk's rows: the windows one after the other, and their baselines (empty when the
/// model reads none).
pub(super) struct Chunk {
    pub features: Vec<f32>,
    pub baseline: Vec<f32>,
}

/// A chunk's answer: the main output and the gate logits (empty without a gate), or `None`
/// when the run failed.
pub(super) type Answer = Option<(Vec<f32>, Vec<f32>)>;

struct Job {
    index: usize,
    chunk: Chunk,
}

/// A helper's answer to chunk `index`, and the chunk back for reuse.
struct Done {
    index: usize,
    answer: Answer,
    chunk: Chunk,
}

#[derive(Default)]
struct Queue {
    jobs: VecDeque<Job>,
    closed: bool,
}

#[derive(Default)]
struct Shared {
    queue: Mutex<Queue>,
    ready: Condvar,
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, Queue> {
        // A helper never panics holding the lock (it only moves jobs), so a poisoned lock
        // still holds a consistent queue.
        self.queue.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Runs the chunks of one batch after another on this thread and on its helpers.
pub(super) struct ChunkRunner {
    model: OnnxModel,
    /// Rows (frames) per chunk.
    rows: usize,
    shared: Arc<Shared>,
    answers: Receiver<Done>,
    helpers: Vec<JoinHandle<()>>,
    /// Chunks handed to helpers this batch (taken or still queued).
    submitted: usize,
    /// Per chunk of this batch, its answer once known.
    results: Vec<Answer>,
    /// Chunks run and handed back, to be filled again ([`ChunkRunner::spare`]).
    spare: Vec<Chunk>,
}

impl ChunkRunner {
    /// A runner of `model` on this thread and of `helper_models` on one helper thread each,
    /// for chunks of `rows` rows: every model is planned for `rows` frames per run, or for
    /// one (then run once per row).
    pub fn new(model: OnnxModel, helper_models: Vec<OnnxModel>, rows: usize) -> Self {
        debug_assert!(
            std::iter::once(&model)
                .chain(&helper_models)
                .all(|m| m.batch() == rows || m.batch() == 1)
        );
        let shared = Arc::new(Shared::default());
        let (send, answers) = channel();
        let helpers = helper_models
            .into_iter()
            .enumerate()
            .map(|(n, model)| {
                let (shared, send) = (Arc::clone(&shared), send.clone());
                std::thread::Builder::new()
                    .name(format!("replay-net-{n}"))
                    .spawn(move || help(model, rows, &shared, &send))
                    .expect("a replay helper thread starts")
            })
            .collect();
        Self {
            model,
            rows,
            shared,
            answers,
            helpers,
            submitted: 0,
            results: Vec::new(),
            spare: Vec::new(),
        }
    }

    /// A chunk already run, to fill again (its rows hold earlier values), if there is one.
    pub fn spare(&mut self) -> Option<Chunk> {
        self.spare.pop()
    }

    /// Hands chunk `index` of this batch to the first free helper (or, without helpers, to
    /// [`ChunkRunner::finish`]).
    pub fn submit(&mut self, index: usize, chunk: Chunk) {
        self.shared.lock().jobs.push_back(Job { index, chunk });
        self.shared.ready.notify_one();
        self.submitted += 1;
    }

    /// Runs every chunk of this batch no helper has taken, waits for the others, and
    /// returns each chunk's answer by index; the next batch starts afresh.
    pub fn finish(&mut self) -> &[Answer] {
        self.results.clear();
        self.results.resize(self.submitted, None);
        let mut awaited = self.submitted;
        loop {
            let job = self.shared.lock().jobs.pop_front();
            let Some(Job { index, chunk }) = job else {
                break;
            };
            self.results[index] = run(&mut self.model, &chunk, self.rows);
            self.spare.push(chunk);
            awaited -= 1;
        }
        for _ in 0..awaited {
            // Helpers hold the senders; a helper that died leaves its chunks unanswered.
            let Ok(Done {
                index,
                answer,
                chunk,
            }) = self.answers.recv()
            else {
                break;
            };
            self.results[index] = answer;
            self.spare.push(chunk);
        }
        self.submitted = 0;
        &self.results
    }
}

impl Drop for ChunkRunner {
    fn drop(&mut self) {
        self.shared.lock().closed = true;
        self.shared.ready.notify_all();
        for helper in self.helpers.drain(..) {
            let _ = helper.join();
        }
    }
}

/// A helper: runs queued chunks until the runner is dropped.
fn help(mut model: OnnxModel, rows: usize, shared: &Shared, answers: &Sender<Done>) {
    loop {
        let job = {
            let mut queue = shared.lock();
            loop {
                if let Some(job) = queue.jobs.pop_front() {
                    break job;
                }
                if queue.closed {
                    return;
                }
                queue = shared
                    .ready
                    .wait(queue)
                    .unwrap_or_else(PoisonError::into_inner);
            }
        };
        let answer = run(&mut model, &job.chunk, rows);
        let done = Done {
            index: job.index,
            answer,
            chunk: job.chunk,
        };
        if answers.send(done).is_err() {
            return;
        }
    }
}

/// `chunk`'s `rows` frames answered by `model`, one run per batch it is planned for: one run
/// for the whole chunk, or one per frame. (A failed run fails the chunk; tract's runs fail
/// by shape, never by value, so a frame-at-a-time run fails every frame or none.)
fn run(model: &mut OnnxModel, chunk: &Chunk, rows: usize) -> Answer {
    let runs = rows / model.batch();
    let (features, baseline) = (chunk.features.len() / runs, chunk.baseline.len() / runs);
    let (mut values, mut gate) = (Vec::new(), Vec::new());
    for run in 0..runs {
        let outputs = model
            .run_with(
                &chunk.features[run * features..(run + 1) * features],
                (baseline > 0).then(|| &chunk.baseline[run * baseline..(run + 1) * baseline]),
            )
            .ok()?;
        values.extend_from_slice(outputs.values);
        gate.extend_from_slice(outputs.gate.unwrap_or_default());
    }
    Some((values, gate))
}
