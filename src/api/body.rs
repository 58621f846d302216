//! Request bodies: JSON only, decoded with errors in the words of JSON (`crate::plain_json`),
//! `malformed_json` (400) when a body is not JSON, `invalid_field` (422, naming the field's
//! path) when it is JSON of another shape.

use super::error::{ApiError, ApiResult, ErrorKind};
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, Request};
use axum::http::{HeaderMap, header};

/// The body of a request that must be JSON, not yet decoded (large bodies are decoded off the
/// async threads).
pub fn json_body(headers: &HeaderMap, body: Result<Bytes, BytesRejection>) -> ApiResult<Bytes> {
    let bytes = body?;
    let json = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).is_some_and(|v| v.starts_with("application/json"));
    if !json {
        return Err(ApiError::new(ErrorKind::MalformedJson, "expected a body with Content-Type: application/json"));
    }
    Ok(bytes)
}

/// A JSON body decoded as `T`.
pub fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> ApiResult<T> {
    crate::plain_json::decode(bytes).map_err(|f| match (f.shape, f.field.as_str()) {
        (true, ".") => ApiError::invalid(f.describe()),
        (true, field) => ApiError::invalid(format!("{field}: {}", f.describe())),
        (false, _) => ApiError::new(ErrorKind::MalformedJson, format!("the body is not JSON: {}", f.describe())),
    })
}

/// An extractor for small JSON bodies, decoded on the spot.
pub struct JsonBody<T>(pub T);

impl<T: serde::de::DeserializeOwned, S: Send + Sync> FromRequest<S> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        let headers = req.headers().clone();
        let bytes = json_body(&headers, Bytes::from_request(req, state).await)?;
        decode(&bytes).map(JsonBody)
    }
}
