//! Request ids: a client's `x-request-id` is kept (up to 128 visible characters), any other
//! request gets one (a per-process prefix and a counter); the id comes back in the response
//! header, in every error body and in every log line of the request (tower-http sets and returns
//! the header; [`scope`] makes it known to the error type).

use axum::extract::Request;
use axum::http::HeaderValue;
use axum::middleware::Next;
use axum::response::Response;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use tower_http::request_id::{MakeRequestId, RequestId};

pub const HEADER: &str = "x-request-id";
const MAX_LEN: usize = 128;

tokio::task_local! {
    static CURRENT: String;
}

/// Makes ids `PREFIX-N`: the prefix from the start time, so that restarts do not repeat them.
#[derive(Clone)]
pub struct Counter {
    prefix: String,
    next: Arc<AtomicU64>,
}

impl Default for Counter {
    fn default() -> Counter {
        let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_micros());
        Counter { prefix: format!("{:x}", started as u64 & 0xffff_ffff_ffff), next: Arc::new(AtomicU64::new(1)) }
    }
}

impl MakeRequestId for Counter {
    fn make_request_id<B>(&mut self, _: &axum::http::Request<B>) -> Option<RequestId> {
        let n = self.next.fetch_add(1, Ordering::Relaxed);
        HeaderValue::from_str(&format!("{}-{n}", self.prefix)).ok().map(RequestId::new)
    }
}

/// A client's id, when it is one we keep; too long or not visible text, it is replaced.
pub fn acceptable(value: &HeaderValue) -> bool {
    value.len() <= MAX_LEN && value.as_bytes().iter().all(|b| b.is_ascii_graphic())
}

/// Middleware: drops a client id we do not keep (so that one is made), before the id is set.
pub async fn screen(mut request: Request, next: Next) -> Response {
    if request.headers().get(HEADER).is_some_and(|v| !acceptable(v)) {
        request.headers_mut().remove(HEADER);
    }
    next.run(request).await
}

/// Middleware: runs the request with its id known to [`current`].
pub async fn scope(request: Request, next: Next) -> Response {
    let id = request.headers().get(HEADER).and_then(|v| v.to_str().ok()).unwrap_or_default().to_string();
    CURRENT.scope(id, next.run(request)).await
}

/// The id of the request being answered, if any.
pub fn current() -> Option<String> {
    CURRENT.try_with(|id| id.clone()).ok().filter(|id| !id.is_empty())
}
