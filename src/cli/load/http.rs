//! The load test's HTTP side, on hyper's client: keep-alive connections posting a body in a
//! closed loop (each client waits for its answer), an open loop at a fixed rate (latency from
//! the time each request was due, so that a stalled server cannot hide its tail: no coordinated
//! omission), and slow clients that dribble a request.

use axum::body::Bytes;
use hdrhistogram::Histogram;
use http_body_util::{BodyExt, Full};
use hyper::client::conn::http1::SendRequest;
use hyper_util::rt::TokioIo;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

/// Latencies in microseconds, up to a minute.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000, 3).expect("valid histogram bounds")
}

pub fn record(h: &mut Histogram<u64>, since: Instant) {
    let _ = h.record(since.elapsed().as_micros().max(1) as u64);
}

/// A keep-alive connection to `addr`.
pub async fn connect(addr: &str) -> std::io::Result<SendRequest<Full<Bytes>>> {
    let stream = TcpStream::connect(addr).await?;
    let (send, connection) = hyper::client::conn::http1::handshake(TokioIo::new(stream)).await.map_err(std::io::Error::other)?;
    tokio::spawn(connection);
    Ok(send)
}

/// Sends one request and reads the whole answer; whether it was 200.
pub async fn exchange(
    send: &mut SendRequest<Full<Bytes>>,
    addr: &str,
    path: &str,
    body: Option<&Bytes>,
) -> std::io::Result<bool> {
    send.ready().await.map_err(std::io::Error::other)?;
    let request = hyper::Request::builder()
        .method(if body.is_some() { "POST" } else { "GET" })
        .uri(path)
        .header("host", addr)
        .header("content-type", "application/json")
        .body(Full::new(body.cloned().unwrap_or_default()))
        .map_err(std::io::Error::other)?;
    let response = send.send_request(request).await.map_err(std::io::Error::other)?;
    let ok = response.status() == hyper::StatusCode::OK;
    response.into_body().collect().await.map_err(std::io::Error::other)?;
    Ok(ok)
}

/// What one level measured.
pub struct Measured {
    pub latency: Histogram<u64>,
    pub errors: usize,
    /// What the first failed exchange said, if one failed.
    pub first_error: Option<String>,
}

impl Measured {
    pub fn new() -> Measured {
        Measured { latency: histogram(), errors: 0, first_error: None }
    }

    pub fn add(&mut self, other: &Measured) {
        let _ = self.latency.add(&other.latency);
        self.errors += other.errors;
        if self.first_error.is_none() {
            self.first_error.clone_from(&other.first_error);
        }
    }
}

/// `clients` connections, each posting `body` to `path` and waiting for its answer, until `until`.
pub async fn closed_loop(addr: &str, path: &str, body: Arc<Bytes>, clients: usize, until: Instant) -> std::io::Result<Measured> {
    let tasks: Vec<_> = (0..clients)
        .map(|_| {
            let (addr, path, body) = (addr.to_string(), path.to_string(), body.clone());
            tokio::spawn(async move {
                let mut send = connect(&addr).await?;
                let mut m = Measured::new();
                while Instant::now() < until {
                    let t = Instant::now();
                    match exchange(&mut send, &addr, &path, Some(&body)).await {
                        Ok(ok) => {
                            record(&mut m.latency, t);
                            m.errors += !ok as usize;
                        }
                        // A connection the server closed counts as an error; the client dials again.
                        Err(e) => {
                            m.errors += 1;
                            m.first_error.get_or_insert(e.to_string());
                            send = connect(&addr).await?;
                        }
                    }
                }
                Ok::<_, std::io::Error>(m)
            })
        })
        .collect();
    let mut total = Measured::new();
    for t in tasks {
        total.add(&t.await.map_err(std::io::Error::other)??);
    }
    Ok(total)
}

/// `rate` requests a second for `seconds`, each due at its time whatever the answers before it,
/// over a pool of `connections`; latency from when the request was due.
pub async fn open_loop(
    addr: &str,
    path: &str,
    body: Arc<Bytes>,
    rate: f64,
    seconds: f64,
    connections: usize,
) -> std::io::Result<Measured> {
    let (free, mut take) = tokio::sync::mpsc::channel(connections);
    for _ in 0..connections {
        free.send(connect(addr).await?).await.map_err(std::io::Error::other)?;
    }
    let start = Instant::now();
    let n = (rate * seconds).round() as usize;
    let mut tasks = Vec::with_capacity(n);
    for i in 0..n {
        let due = start + Duration::from_secs_f64(i as f64 / rate);
        tokio::time::sleep_until(due.into()).await;
        // A request waits for a free connection; that wait counts, as the server's backlog would.
        let Some(mut send) = take.recv().await else { break };
        let (addr, path, body, free) = (addr.to_string(), path.to_string(), body.clone(), free.clone());
        tasks.push(tokio::spawn(async move {
            let ok = exchange(&mut send, &addr, &path, Some(&body)).await;
            let latency = due.elapsed();
            let _ = free.send(send).await;
            (ok, latency)
        }));
    }
    let mut m = Measured::new();
    for t in tasks {
        let (ok, latency) = t.await.map_err(std::io::Error::other)?;
        let _ = m.latency.record(latency.as_micros().max(1) as u64);
        m.errors += !matches!(ok, Ok(true)) as usize;
        if let Err(e) = ok {
            m.first_error.get_or_insert(e.to_string());
        }
    }
    Ok(m)
}

/// A client that sends a request's headers one byte every `pause` and never finishes (the
/// server's header timeout should close it); runs until `until` or until closed.
pub async fn slow_client(addr: String, pause: Duration, until: Instant) {
    let Ok(mut stream) = TcpStream::connect(&addr).await else { return };
    let request = format!("POST /api/v1/predict HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\n");
    for b in request.bytes().cycle() {
        if Instant::now() > until || stream.write_all(&[b]).await.is_err() {
            return;
        }
        tokio::time::sleep(pause).await;
    }
}

/// Probes `GET /api/v1/health` every `every` until `until`.
pub async fn health_probe(addr: String, every: Duration, until: Instant) -> std::io::Result<Measured> {
    let mut send = connect(&addr).await?;
    let mut m = Measured::new();
    while Instant::now() < until {
        let t = Instant::now();
        let ok = exchange(&mut send, &addr, "/api/v1/health", None).await?;
        record(&mut m.latency, t);
        m.errors += !ok as usize;
        tokio::time::sleep(every).await;
    }
    Ok(m)
}
