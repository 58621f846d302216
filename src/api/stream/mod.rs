//! The live stream, `GET /api/v1/stream` upgraded to a WebSocket: a client pushes what its
//! tracker sees every cycle and gets back, for every frame it can predict, K modes with
//! probabilities per agent, tagged with the frame's id. One prediction runs at a time per
//! session; frames that arrive meanwhile enter the track histories, and only the newest waits to
//! be predicted (older ones are dropped and counted), so a slow client or a busy model never
//! queues work without bound. Sessions are capped, and one that stays silent past the idle
//! timeout is closed. `replay` plays a stored recording through the same path at real time.

pub mod messages;
mod replay;
mod session;

use super::dto::Frame;
use super::error::{ApiError, ApiResult, ErrorKind};
use super::predict::{Settings, agent_modes, settings};
use super::{AppState, ServedModel};
use crate::model::predictor::ModelPredictor;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Query, State};
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use messages::{ClientMessage, FramePrediction, ServerMessage, StreamFrame};
use session::Session;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub use session::{MAX_FRAME_AGENTS, MAX_STATES, MAX_TRACKS};

/// Largest message a client may send, bytes.
pub const MAX_MESSAGE: usize = 1 << 20;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(stream))
}

/// Open sessions, and what every session has done, for `/metrics` and the cap.
#[derive(Default)]
pub struct Streams {
    open: AtomicUsize,
    pub frames: AtomicU64,
    pub predicted: AtomicU64,
    pub dropped: AtomicU64,
}

impl Streams {
    pub fn open(&self) -> usize {
        self.open.load(Ordering::Relaxed)
    }
}

/// A seat among the capped sessions, given back when the session ends.
struct Seat(AppState);

impl Seat {
    fn take(state: &AppState) -> ApiResult<Seat> {
        let (streams, cap) = (state.streams(), state.config().max_streams);
        let taken = streams.open.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| (n < cap).then_some(n + 1));
        match taken {
            Ok(_) => Ok(Seat(state.clone())),
            Err(_) => Err(ApiError::new(ErrorKind::Busy, format!("all {cap} stream sessions are open; retry shortly"))),
        }
    }
}

impl Drop for Seat {
    fn drop(&mut self) {
        self.0.streams().open.fetch_sub(1, Ordering::SeqCst);
    }
}

#[derive(serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct StreamQuery {
    /// The model, as `/models` names it (default: the first).
    pub model: Option<String>,
    /// K, 1 to the model's trained K (default: trained K).
    #[param(minimum = 1)]
    pub modes: Option<usize>,
    /// Denoising steps (default: the model's inference steps).
    pub steps: Option<usize>,
}

/// A WebSocket of live prediction. Client messages (JSON text, tagged by `type`): `map`
/// (polylines, once per session or to replace them), `frame` (`id`, `time` in seconds, the
/// agents seen now with their tracker ids), `replay` (a served recording played at real time).
/// Server messages: `prediction` for a frame (its `id`, K modes per agent with enough history in
/// the session's coordinates, the agents still waiting, the frames dropped so far, the latency),
/// `error` for a refused message (the session goes on), `end` after a replay. The schemas are
/// `ClientMessage` and `ServerMessage`; the stream guide in the documentation has the details.
#[utoipa::path(get, path = "/stream", tag = "predict", params(StreamQuery),
    responses(
        (status = 101, description = "Switching to the WebSocket protocol"),
        (status = 404, description = "No such model", body = ApiError),
        (status = 422, description = "A bad parameter (named)", body = ApiError),
        (status = 426, description = "Not a WebSocket upgrade", body = ApiError),
        (status = 429, description = "Every stream session is taken: retry after the Retry-After seconds", body = ApiError),
        (status = 503, description = "Still loading", body = ApiError),
    ))]
async fn stream(
    State(state): State<AppState>,
    query: Result<Query<StreamQuery>, axum::extract::rejection::QueryRejection>,
    upgrade: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> ApiResult<Response> {
    let Query(q) = query?;
    let upgrade =
        upgrade.map_err(|e| ApiError::new(ErrorKind::UpgradeRequired, format!("a stream needs a WebSocket upgrade: {e}")))?;
    let model = state.model(q.model.as_deref())?;
    let options = super::dto::PredictOptions { modes: q.modes, steps: q.steps, ..Default::default() };
    let s = settings(&model, &options, "query")?;
    let seat = Seat::take(&state)?;
    Ok(upgrade.max_message_size(MAX_MESSAGE).on_upgrade(move |socket| run(socket, state, model, s, seat)))
}

/// A frame waiting to be predicted, with when it arrived.
struct Pending {
    frame: StreamFrame,
    arrived: Instant,
    replayed: bool,
}

async fn run(socket: WebSocket, state: AppState, model: Arc<ServedModel>, s: Settings, _seat: Seat) {
    let (mut sink, mut source) = socket.split();
    let mut session = Session::new(model.model.config.sample.clone());
    let idle = state.config().stream_idle;
    let mut pending: Option<Pending> = None;
    let mut inflight: Option<std::pin::Pin<Box<dyn Future<Output = ServerMessage> + Send>>> = None;
    let mut replay: Option<replay::Replay> = None;
    let (mut dropped, mut replayed) = (0u64, 0u64);
    // A replay that has sent its last frame ends once that frame is answered.
    let mut ending = false;
    loop {
        let mut incoming: Vec<ServerMessage> = Vec::new();
        tokio::select! {
            received = tokio::time::timeout(idle, source.next()), if replay.is_none() => {
                let bytes = match received {
                    Err(_) => {
                        let _ = sink.send(Message::Close(Some(close(1000, "idle")))).await;
                        break;
                    }
                    Ok(None | Some(Err(_)) | Some(Ok(Message::Close(_)))) => break,
                    Ok(Some(Ok(Message::Text(text)))) => text.as_bytes().to_vec(),
                    // Control frames; binary ones are refused as not JSON text.
                    Ok(Some(Ok(Message::Binary(_)))) => Vec::new(),
                    Ok(Some(Ok(_))) => continue,
                };
                match super::body::decode::<ClientMessage>(&bytes) {
                    Err(e) => incoming.push(refused(None, e)),
                    Ok(ClientMessage::Map { polylines }) => {
                        if let Err(e) = session.set_map(&polylines) {
                            incoming.push(refused(None, e));
                        }
                    }
                    Ok(ClientMessage::Frame(frame)) => {
                        if let Some(e) = take_frame(&state, &mut session, &mut pending, &mut dropped, frame, false) {
                            incoming.push(e);
                        }
                    }
                    Ok(ClientMessage::Replay(request)) => match replay::Replay::load(&state, &request).await {
                        Ok(r) => {
                            session = Session::new(model.model.config.sample.clone());
                            session.set_trusted_map(r.map());
                            replay = Some(r);
                        }
                        Err(e) => incoming.push(refused(None, e)),
                    },
                }
            }
            frame = async { replay.as_mut().expect("replaying").next().await }, if replay.is_some() => match frame {
                Some(frame) => {
                    replayed += 1;
                    if let Some(e) = take_frame(&state, &mut session, &mut pending, &mut dropped, frame, true) {
                        incoming.push(e);
                    }
                }
                None => {
                    replay = None;
                    ending = true;
                }
            },
            answer = async { inflight.as_mut().expect("in flight").await }, if inflight.is_some() => {
                inflight = None;
                let answer = match answer {
                    ServerMessage::Prediction(mut p) => {
                        p.dropped_frames = dropped;
                        ServerMessage::Prediction(p)
                    }
                    other => other,
                };
                incoming.push(answer);
            }
        }
        if !continue_with(&mut sink, incoming).await {
            break;
        }
        if inflight.is_none()
            && let Some(p) = pending.take()
        {
            inflight = Some(Box::pin(predict(state.clone(), model.clone(), &s, &session, p)));
        }
        if ending && inflight.is_none() {
            ending = false;
            let end = ServerMessage::End { frames: replayed, dropped_frames: dropped };
            if !continue_with(&mut sink, vec![end]).await {
                break;
            }
        }
    }
}

/// Sends `messages`; false once the client is gone.
async fn continue_with(sink: &mut futures_util::stream::SplitSink<WebSocket, Message>, messages: Vec<ServerMessage>) -> bool {
    for m in messages {
        let text = serde_json::to_string(&m).expect("stream messages serialise");
        if sink.send(Message::Text(text.into())).await.is_err() {
            return false;
        }
    }
    true
}

fn close(code: u16, reason: &str) -> axum::extract::ws::CloseFrame {
    axum::extract::ws::CloseFrame { code, reason: reason.to_string().into() }
}

fn refused(frame: Option<u64>, error: ApiError) -> ServerMessage {
    ServerMessage::Error { frame, error }
}

/// Takes `frame` into the session and makes it the one to predict next; an older one still
/// waiting is dropped.
fn take_frame(
    state: &AppState,
    session: &mut Session,
    pending: &mut Option<Pending>,
    dropped: &mut u64,
    frame: StreamFrame,
    replayed: bool,
) -> Option<ServerMessage> {
    state.streams().frames.fetch_add(1, Ordering::Relaxed);
    if let Err(e) = session.observe(&frame) {
        return Some(refused(Some(frame.id), e));
    }
    if pending.replace(Pending { frame, arrived: Instant::now(), replayed }).is_some() {
        *dropped += 1;
        state.streams().dropped.fetch_add(1, Ordering::Relaxed);
    }
    None
}

/// The prediction of a pending frame: its scenes made now (the session moves on), the model run
/// on the worker with every scene in one batch.
fn predict(
    state: AppState,
    model: Arc<ServedModel>,
    s: &Settings,
    session: &Session,
    p: Pending,
) -> impl Future<Output = ServerMessage> + use<> {
    let scenes = session.scenes(&p.frame);
    let (modes, steps) = (s.modes, s.steps);
    async move {
        let id = p.frame.id;
        let scenes = match scenes {
            Ok(scenes) => scenes,
            Err(e) => return refused(Some(id), e),
        };
        let agents = scenes.samples.iter().map(|s| s.agents.len()).sum();
        let (worker_model, worker_state) = (model.clone(), state.clone());
        let (set, samples) = (scenes.set.clone(), scenes.samples.clone());
        let timed = state
            .worker()
            .run(agents, move || {
                let p = ModelPredictor { modes, steps, ..ModelPredictor::new(&worker_model.model, &worker_model.name) };
                // A frame alone in the worker spreads its scenes over every core; beside other
                // work it keeps to one, or the threads would only queue behind each other.
                let alone = worker_state.worker().in_use() as usize <= agents;
                let threads = if alone { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { 1 };
                p.predict_parallel(&set, &samples.iter().collect::<Vec<_>>(), threads)
            })
            .await;
        let timed = match timed {
            Ok(t) => t,
            Err(e) => return refused(Some(id), e),
        };
        state.telemetry().inference(agents, timed.queue_s, timed.compute_s);
        let predictions = match timed.value {
            Ok(v) => v,
            Err(e) => return refused(Some(id), ApiError::internal(e)),
        };
        state.streams().predicted.fetch_add(1, Ordering::Relaxed);
        let agents = scenes
            .predicted
            .iter()
            .map(|(id, s, k)| {
                let sample = &scenes.samples[*s];
                let agent_type = scenes.recording.tracks[sample.agents[*k].track as usize].agent_type;
                agent_modes(id.clone(), agent_type, &predictions[*s][*k], sample.ego, Frame::World)
            })
            .collect();
        ServerMessage::Prediction(FramePrediction {
            frame: id,
            time: p.frame.time,
            model: model.name.clone(),
            checkpoint: model.checkpoint_hash.clone(),
            dt: model.model.config.sample.dt,
            agents,
            waiting: scenes.waiting,
            observed: if p.replayed { p.frame.agents } else { Vec::new() },
            dropped_frames: 0,
            latency_ms: p.arrived.elapsed().as_secs_f64() * 1e3,
            inference_ms: timed.compute_s * 1e3,
        })
    }
}
