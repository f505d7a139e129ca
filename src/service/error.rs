//! The service's one error type: every failure a client sees is an RFC 9457
//! `application/problem+json` body whose `detail` names the problem.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

/// The media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Why a request failed.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// Malformed JSON, a parameter out of range, a broken glTF file.
    #[error("{0}")]
    BadRequest(String),
    /// API keys are configured and the request has no valid one.
    #[error("{}", if *presented { "the API key is not valid" } else { "an API key is required: send Authorization: Bearer KEY, X-Api-Key: KEY, or HTTP Basic with the key as the password" })]
    Unauthorized {
        /// Whether the request sent a key at all.
        presented: bool,
    },
    /// Shared and read-only for this caller (a sample scene while API keys are configured).
    #[error("{0}")]
    Forbidden(String),
    /// No such scene or render.
    #[error("{0}")]
    NotFound(String),
    /// The resource is not in a state that allows the request (an image of an unfinished job).
    #[error("{0}")]
    Conflict(String),
    /// The body is larger than the configured limit.
    #[error("{0}")]
    PayloadTooLarge(String),
    /// The body's content type is not one the route accepts.
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// Well-formed, but refers to something that does not exist (an unknown scene id).
    #[error("{0}")]
    Unprocessable(String),
    /// The render queue is full.
    #[error("the render queue is full ({n} {jobs} waiting, the limit set by --max-queue): retry later", n = .0, jobs = if *.0 == 1 { "job" } else { "jobs" })]
    QueueFull(usize),
    /// The service cannot do it now (shutting down, or out of time): retry later.
    #[error("{0}")]
    Unavailable(String),
    /// A bug or an unexpected failure; the cause is logged, never shown.
    #[error("internal error")]
    Internal(String),
}

/// Seconds a client should wait before retrying after a `429` or a `503`.
pub const RETRY_AFTER_S: u32 = 5;

#[derive(Serialize)]
struct Problem<'a> {
    #[serde(rename = "type")]
    kind: &'a str,
    title: &'a str,
    status: u16,
    detail: &'a str,
}

/// A problem response with `status` and `detail`.
pub fn problem(status: StatusCode, detail: &str) -> Response {
    let title = status.canonical_reason().unwrap_or("Error");
    let body = Problem { kind: "about:blank", title, status: status.as_u16(), detail };
    let json = serde_json::to_vec(&body).unwrap_or_else(|_| b"{}".to_vec());
    let mut resp = (status, json).into_response();
    resp.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    resp
}

impl ApiError {
    /// The HTTP status of this error.
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::Unauthorized { .. } => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Unprocessable(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::QueueFull(_) => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(cause) = &self {
            tracing::error!(%cause, "internal error");
        }
        let mut resp = problem(self.status(), &self.to_string());
        if let ApiError::QueueFull(_) | ApiError::Unavailable(_) = self {
            resp.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(RETRY_AFTER_S));
        }
        if let ApiError::Unauthorized { presented } = self {
            let challenge = if presented {
                "Bearer realm=\"trirad\", error=\"invalid_token\""
            } else {
                "Bearer realm=\"trirad\""
            };
            let headers = resp.headers_mut();
            headers.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static(challenge));
            // For browsers, which cannot send a bearer token with an image or an event stream
            // but answer Basic with a login prompt (see `auth`).
            headers.append(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static("Basic realm=\"trirad\", charset=\"UTF-8\""),
            );
        }
        resp
    }
}
