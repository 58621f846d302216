//! Model compute off the async runtime: each inference runs on tokio's blocking pool, bounded by a
//! budget counted in agents. A request that cannot get its agents within the queue wait is
//! answered `busy` (429 with `Retry-After`); one that runs past the timeout is answered `timeout`
//! (its computation finishes in the background and only then frees its agents).

use super::error::{ApiError, ApiResult, ErrorKind};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::Semaphore;

pub struct Worker {
    slots: Arc<Semaphore>,
    capacity: u32,
    queue_wait: Duration,
    timeout: Duration,
}

/// What a finished job measured.
pub struct Timed<T> {
    pub value: T,
    pub queue_s: f64,
    pub compute_s: f64,
}

impl Worker {
    pub fn new(capacity_agents: u32, queue_wait: Duration, timeout: Duration) -> Worker {
        let capacity = capacity_agents.max(1);
        Worker { slots: Arc::new(Semaphore::new(capacity as usize)), capacity, queue_wait, timeout }
    }

    /// Agents in inference now.
    pub fn in_use(&self) -> u32 {
        self.capacity - self.slots.available_permits() as u32
    }

    /// Runs `work` (decoding and checking a request) off the async threads, within the timeout
    /// but outside the agent budget.
    pub async fn prepare<T: Send + 'static>(&self, work: impl FnOnce() -> T + Send + 'static) -> ApiResult<T> {
        match tokio::time::timeout(self.timeout, tokio::task::spawn_blocking(work)).await {
            Ok(Ok(value)) => Ok(value),
            Ok(Err(join)) => Err(ApiError::internal(format!("request task: {join}"))),
            Err(_) => Err(ApiError::new(ErrorKind::Timeout, format!("reading the request took longer than {:?}", self.timeout))),
        }
    }

    /// Runs `work` for a request of `agents` agents.
    pub async fn run<T: Send + 'static>(&self, agents: usize, work: impl FnOnce() -> T + Send + 'static) -> ApiResult<Timed<T>> {
        // A request larger than the whole budget takes all of it rather than waiting forever.
        let want = (agents.max(1) as u32).min(self.capacity);
        let queued = Instant::now();
        let permit = tokio::time::timeout(self.queue_wait, self.slots.clone().acquire_many_owned(want))
            .await
            .map_err(|_| ApiError::new(ErrorKind::Busy, "every inference slot is taken; retry shortly"))?
            .map_err(ApiError::internal)?;
        let queue_s = queued.elapsed().as_secs_f64();
        let task = tokio::task::spawn_blocking(move || {
            let started = Instant::now();
            let value = work();
            drop(permit);
            (value, started.elapsed().as_secs_f64())
        });
        match tokio::time::timeout(self.timeout, task).await {
            Ok(Ok((value, compute_s))) => Ok(Timed { value, queue_s, compute_s }),
            Ok(Err(join)) => Err(ApiError::internal(format!("inference task: {join}"))),
            Err(_) => Err(ApiError::new(ErrorKind::Timeout, format!("the prediction took longer than {:?}", self.timeout))),
        }
    }
}
