//! The API's one error shape (`{"kind": …, "message": …}`) and the one table from error kind to
//! HTTP status. Internal failures are logged with their detail and reach the client only as
//! "internal error".

use axum::Json;
use axum::extract::rejection::{BytesRejection, PathRejection, QueryRejection};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

/// What went wrong, for machines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// The body is not JSON, or not the JSON the endpoint takes.
    MalformedJson,
    /// A field has a value outside what the endpoint accepts (named in the message).
    InvalidField,
    /// More agents, points or polylines than the documented limits.
    TooLarge,
    /// The body is over the configured body limit.
    PayloadTooLarge,
    /// The body did not arrive in full within the body timeout.
    IncompleteBody,
    /// No such dataset, scene, model or job.
    NotFound,
    /// The stream was asked for without a WebSocket upgrade.
    UpgradeRequired,
    /// The model is still loading.
    NotReady,
    /// Every inference slot is taken: retry after the `Retry-After` seconds.
    Busy,
    /// The work took longer than the server-side timeout.
    Timeout,
    /// A failure inside the server (logged there).
    Internal,
}

impl ErrorKind {
    /// The one table from kind to status code.
    pub fn status(self) -> StatusCode {
        match self {
            ErrorKind::MalformedJson => StatusCode::BAD_REQUEST,
            ErrorKind::InvalidField => StatusCode::UNPROCESSABLE_ENTITY,
            ErrorKind::TooLarge => StatusCode::UNPROCESSABLE_ENTITY,
            ErrorKind::PayloadTooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            ErrorKind::IncompleteBody => StatusCode::REQUEST_TIMEOUT,
            ErrorKind::NotFound => StatusCode::NOT_FOUND,
            ErrorKind::UpgradeRequired => StatusCode::UPGRADE_REQUIRED,
            ErrorKind::NotReady => StatusCode::SERVICE_UNAVAILABLE,
            ErrorKind::Busy => StatusCode::TOO_MANY_REQUESTS,
            ErrorKind::Timeout => StatusCode::GATEWAY_TIMEOUT,
            ErrorKind::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

/// The body of every error response.
#[derive(Debug, Serialize, ToSchema)]
#[schema(example = json!({"kind": "invalid_field", "message": "agents[0].history[3].x: not a finite number"}))]
pub struct ApiError {
    pub kind: ErrorKind,
    pub message: String,
    /// The request's id (its `x-request-id`), in HTTP error bodies.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub request_id: Option<String>,
}

/// Seconds a client should wait after `busy`.
pub const RETRY_AFTER_S: u64 = 1;

impl ApiError {
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> ApiError {
        ApiError { kind, message: message.into(), request_id: None }
    }

    pub fn invalid(message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorKind::InvalidField, message)
    }

    pub fn not_found(message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorKind::NotFound, message)
    }

    /// Logs `detail` and answers "internal error".
    pub fn internal(detail: impl std::fmt::Display) -> ApiError {
        tracing::error!("internal error: {detail}");
        ApiError::new(ErrorKind::Internal, "internal error")
    }
}

impl IntoResponse for ApiError {
    fn into_response(mut self) -> Response {
        self.request_id = super::request_id::current();
        let status = self.kind.status();
        let busy = self.kind == ErrorKind::Busy;
        let mut response = (status, Json(self)).into_response();
        if busy {
            response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(RETRY_AFTER_S));
        }
        response
    }
}

impl From<BytesRejection> for ApiError {
    fn from(r: BytesRejection) -> ApiError {
        match r.status() {
            StatusCode::PAYLOAD_TOO_LARGE => ApiError::new(ErrorKind::PayloadTooLarge, "the body is over the body limit"),
            _ => ApiError::new(ErrorKind::IncompleteBody, "the body did not arrive in full in time"),
        }
    }
}

impl From<PathRejection> for ApiError {
    fn from(r: PathRejection) -> ApiError {
        use axum::extract::path::ErrorKind as Path;
        let PathRejection::FailedToDeserializePathParams(e) = &r else {
            return ApiError::invalid(format!("path: {}", r.body_text()));
        };
        let words = match e.kind() {
            Path::ParseErrorAtKey { value, expected_type, .. }
            | Path::ParseErrorAtIndex { value, expected_type, .. }
            | Path::ParseError { value, expected_type } => {
                format!("\"{value}\" is not {}", crate::plain_json::wanted(expected_type))
            }
            Path::DeserializeError { message, .. } | Path::Message(message) => crate::plain_json::rephrase(message),
            _ => e.body_text(),
        };
        ApiError::invalid(format!("path: {words}"))
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> ApiError {
        let text = r.body_text();
        let message = text.strip_prefix("Failed to deserialize query string: ").unwrap_or(&text);
        ApiError::invalid(format!("query: {}", crate::plain_json::rephrase(message)))
    }
}

/// Responses documented on every endpoint that takes input.
pub type ApiResult<T> = Result<T, ApiError>;
