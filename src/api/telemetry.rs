//! Prometheus text metrics for `/metrics`: requests by method, route and status class, request
//! latency, queue time, agents per prediction and inference time. Histograms are cumulative, as
//! Prometheus expects. Every label comes from a fixed set (the standard methods, the router's
//! route templates, the five status classes; anything else is `other`), so no request can add
//! series.

use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::Response;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

const SECONDS: [f64; 10] = [0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0, 5.0];
const AGENTS: [f64; 8] = [1.0, 2.0, 5.0, 10.0, 25.0, 50.0, 100.0, 250.0];

#[derive(Clone)]
struct Histogram {
    bounds: &'static [f64],
    counts: Vec<u64>,
    sum: f64,
    count: u64,
}

impl Histogram {
    fn new(bounds: &'static [f64]) -> Histogram {
        Histogram { bounds, counts: vec![0; bounds.len()], sum: 0.0, count: 0 }
    }

    fn observe(&mut self, v: f64) {
        for (c, b) in self.counts.iter_mut().zip(self.bounds) {
            *c += (v <= *b) as u64;
        }
        self.sum += v;
        self.count += 1;
    }

    fn render(&self, out: &mut String, name: &str, labels: &str) {
        let sep = if labels.is_empty() { "" } else { "," };
        for (c, b) in self.counts.iter().zip(self.bounds) {
            let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"{b}\"}} {c}");
        }
        let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {}", self.count);
        let braces = if labels.is_empty() { String::new() } else { format!("{{{labels}}}") };
        let _ = writeln!(out, "{name}_sum{braces} {}\n{name}_count{braces} {}", self.sum, self.count);
    }
}

struct Inner {
    requests: BTreeMap<(&'static str, String, &'static str), u64>,
    latency: BTreeMap<String, Histogram>,
    queue: Histogram,
    agents: Histogram,
    inference: Histogram,
}

pub struct Telemetry(Mutex<Inner>, AtomicU64);

impl Default for Telemetry {
    fn default() -> Telemetry {
        Telemetry(
            Mutex::new(Inner {
                requests: BTreeMap::new(),
                latency: BTreeMap::new(),
                queue: Histogram::new(&SECONDS),
                agents: Histogram::new(&AGENTS),
                inference: Histogram::new(&SECONDS),
            }),
            AtomicU64::new(0),
        )
    }
}

impl Telemetry {
    fn inner(&self) -> std::sync::MutexGuard<'_, Inner> {
        // A panic while holding the lock cannot leave the counters inconsistent enough to matter.
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Counts a request; `route` must be a route template of the router (or `unmatched`).
    pub fn request(&self, method: &str, route: &str, status: u16, seconds: f64) {
        let mut i = self.inner();
        *i.requests.entry((method_label(method), route.to_string(), status_class(status))).or_default() += 1;
        i.latency.entry(route.to_string()).or_insert_with(|| Histogram::new(&SECONDS)).observe(seconds);
    }

    pub fn inference(&self, agents: usize, queue_s: f64, compute_s: f64) {
        let mut i = self.inner();
        i.agents.observe(agents as f64);
        i.queue.observe(queue_s);
        i.inference.observe(compute_s);
    }

    pub fn render(&self) -> String {
        let i = self.inner();
        let mut out = format!(
            "# HELP parkdiffusion_requests_in_flight Requests being answered.\n# TYPE parkdiffusion_requests_in_flight gauge\n\
             parkdiffusion_requests_in_flight {}\n",
            self.1.load(Ordering::Relaxed)
        );
        out += "# HELP parkdiffusion_requests_total HTTP requests by method, route and status.\n";
        out += "# TYPE parkdiffusion_requests_total counter\n";
        for ((method, route, status), n) in &i.requests {
            let _ =
                writeln!(out, "parkdiffusion_requests_total{{method=\"{method}\",route=\"{route}\",status=\"{status}\"}} {n}");
        }
        out += "# HELP parkdiffusion_request_seconds Request latency by route.\n# TYPE parkdiffusion_request_seconds histogram\n";
        for (route, h) in &i.latency {
            h.render(&mut out, "parkdiffusion_request_seconds", &format!("route=\"{route}\""));
        }
        for (name, help, h) in [
            ("parkdiffusion_queue_seconds", "Time predictions waited for an inference slot.", &i.queue),
            ("parkdiffusion_agents_per_prediction", "Agents per prediction.", &i.agents),
            ("parkdiffusion_inference_seconds", "Model compute per prediction.", &i.inference),
        ] {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} histogram");
            h.render(&mut out, name, "");
        }
        out
    }
}

/// The method as a label: one of the standard methods, else `other`.
fn method_label(method: &str) -> &'static str {
    const KNOWN: [&str; 7] = ["GET", "HEAD", "POST", "PUT", "DELETE", "OPTIONS", "PATCH"];
    KNOWN.into_iter().find(|m| *m == method).unwrap_or("other")
}

/// The status as a label: its class.
fn status_class(status: u16) -> &'static str {
    match status / 100 {
        1 => "1xx",
        2 => "2xx",
        3 => "3xx",
        4 => "4xx",
        5 => "5xx",
        _ => "other",
    }
}

/// One request in flight; counted out when answered or dropped (a client gone mid-request).
struct InFlight<'a>(&'a AtomicU64);

impl<'a> InFlight<'a> {
    fn enter(count: &'a AtomicU64) -> InFlight<'a> {
        count.fetch_add(1, Ordering::Relaxed);
        InFlight(count)
    }
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Middleware: counts every request under its route template (not its raw path, so that ids do
/// not explode the label set).
pub async fn track(State(state): State<super::AppState>, request: Request, next: Next) -> Response {
    let route = request.extensions().get::<MatchedPath>().map_or("unmatched".to_string(), |m| m.as_str().to_string());
    let method = request.method().to_string();
    let started = Instant::now();
    let in_flight = InFlight::enter(&state.telemetry().1);
    let response = next.run(request).await;
    drop(in_flight);
    state.telemetry().request(&method, &route, response.status().as_u16(), started.elapsed().as_secs_f64());
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_cannot_add_series() {
        let t = Telemetry::default();
        for k in 0..3000 {
            t.request(&format!("MADE{k}"), "unmatched", 200 + (k % 400) as u16, 0.001);
        }
        t.request("GET", "/api/v1/health", 200, 0.001);
        let series = t.inner().requests.len();
        // other × unmatched × {2xx, 3xx, 4xx, 5xx}, and the one GET.
        assert_eq!(series, 5);
        assert!(t.render().contains("parkdiffusion_requests_total{method=\"other\",route=\"unmatched\",status=\"4xx\"}"));
    }
}
