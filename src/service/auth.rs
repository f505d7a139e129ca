//! API keys (`trirad serve --api-keys-file FILE`): without them, the service is open and every
//! client sees everything; with them, every route but `/healthz` wants `Authorization: Bearer
//! KEY` (or `X-Api-Key: KEY`) and answers `401` without a valid one, and each key sees only
//! what it uploaded and submitted, beside the shared sample scenes.
//!
//! # Browsers
//! A page cannot put a header on an `<img>`, a download link or an `EventSource`, so the `401`
//! also offers HTTP Basic: a browser that opens the viewer asks for a user name and password
//! once and then sends them with every request to the service. The key goes in the password
//! (the user name is ignored), or in the user name when the password is empty.
//!
//! # The keys file
//! One key a line; blank lines and lines starting with `#` are ignored, and a line
//! `sha256:<64 hex digits>` is the SHA-256 of a key rather than the key, so the file need not
//! hold the secret itself. Keys are held only as their SHA-256; a presented key is hashed and
//! compared against every held digest in constant time.
//!
//! # Owners
//! What a key uploads or submits is marked with an [`Owner`]: a fingerprint derived from the
//! key's digest (not the digest itself), kept in the records of `--data-dir`, so a key sees its
//! own scenes and renders again after a restart. Another key's id answers exactly as an unknown
//! id does.

use std::path::Path;

use axum::extract::{FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::http::{header, HeaderMap};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use base64::engine::general_purpose::STANDARD as BASE64;
use base64::Engine;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

use super::{ApiError, AppState};

/// The one route open without a key.
const OPEN: &str = "/healthz";

/// Who owns a scene or a render: a fingerprint of its key (32 hex digits).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Owner(String);

/// The configured keys, as SHA-256 digests.
#[derive(Clone)]
pub struct ApiKeys {
    digests: Vec<[u8; 32]>,
}

impl std::fmt::Debug for ApiKeys {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ApiKeys({} keys)", self.digests.len())
    }
}

impl ApiKeys {
    /// Read a keys file (see the module's doc); the error names the file and the line.
    pub fn load(path: &Path) -> Result<ApiKeys, String> {
        let text =
            std::fs::read_to_string(path).map_err(|e| format!("API keys file {}: {e}", path.display()))?;
        ApiKeys::parse(&text).map_err(|e| format!("API keys file {}: {e}", path.display()))
    }

    /// Parse the text of a keys file; at least one key is required.
    pub fn parse(text: &str) -> Result<ApiKeys, String> {
        let mut digests = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let digest = match line.strip_prefix("sha256:") {
                Some(hex) => parse_hex(hex.trim())
                    .ok_or_else(|| format!("line {}: sha256: wants 64 hex digits", n + 1))?,
                None => Sha256::digest(line.as_bytes()).into(),
            };
            digests.push(digest);
        }
        if digests.is_empty() {
            return Err("no key in it (one a line; # starts a comment)".into());
        }
        Ok(ApiKeys { digests })
    }

    /// How many keys.
    pub fn len(&self) -> usize {
        self.digests.len()
    }

    /// True without keys (never, once parsed).
    pub fn is_empty(&self) -> bool {
        self.digests.is_empty()
    }

    /// The owner of `key`, when it is one of the keys. Every held digest is compared, each in
    /// constant time.
    pub fn owner(&self, key: &str) -> Option<Owner> {
        let presented: [u8; 32] = Sha256::digest(key.as_bytes()).into();
        let mut found = None;
        for digest in &self.digests {
            if bool::from(digest.ct_eq(&presented)) {
                found = Some(owner_of(digest));
            }
        }
        found
    }
}

fn parse_hex(hex: &str) -> Option<[u8; 32]> {
    let bytes = hex.as_bytes();
    if bytes.len() != 64 {
        return None;
    }
    let mut out = [0u8; 32];
    for (o, pair) in out.iter_mut().zip(bytes.chunks_exact(2)) {
        let digit = |c: u8| (c as char).to_digit(16);
        *o = (digit(pair[0])? * 16 + digit(pair[1])?) as u8;
    }
    Some(out)
}

/// The fingerprint of a key's digest: what records keep, of no use as a credential.
impl Owner {
    /// A short id of the key for logs: the fingerprint's first 8 digits.
    pub fn id(&self) -> &str {
        self.0.get(..8).unwrap_or(&self.0)
    }
}

fn owner_of(digest: &[u8; 32]) -> Owner {
    let mut h = Sha256::new();
    h.update(b"trirad owner\0");
    h.update(digest);
    let fingerprint = h.finalize();
    Owner(fingerprint[..16].iter().map(|b| format!("{b:02x}")).collect())
}

/// The caller of a request: `Caller(None)` when the service has no keys.
#[derive(Clone, Debug)]
pub struct Caller(pub Option<Owner>);

impl Caller {
    /// Whether the caller may see a scene or render owned by `owner`: everything without keys;
    /// with keys, one's own and what no key owns (the sample scenes).
    pub fn sees(&self, owner: Option<&Owner>) -> bool {
        match (&self.0, owner) {
            (Some(me), Some(theirs)) => me == theirs,
            _ => true,
        }
    }

    /// The owner of what this caller makes.
    pub fn owner(&self) -> Option<Owner> {
        self.0.clone()
    }

    /// True when the service has keys.
    pub fn keyed(&self) -> bool {
        self.0.is_some()
    }
}

impl<S: Send + Sync> FromRequestParts<S> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Caller, ApiError> {
        // Only [`authenticate`] puts a caller there: a route without it refuses, never opens.
        parts
            .extensions
            .get::<Caller>()
            .cloned()
            .ok_or_else(|| ApiError::Internal("no caller: the route is not behind authentication".into()))
    }
}

/// The key a request presents: `Authorization: Bearer KEY` or `Basic` with the key as the
/// password (or as the user name, with no password), else `X-Api-Key: KEY`.
fn presented(headers: &HeaderMap) -> Option<String> {
    if let Some(v) = headers.get(header::AUTHORIZATION) {
        let v = v.to_str().ok()?.trim();
        let (scheme, credentials) = v.split_once(' ')?;
        if scheme.eq_ignore_ascii_case("bearer") {
            return Some(credentials.trim().to_owned());
        }
        if scheme.eq_ignore_ascii_case("basic") {
            let decoded = BASE64.decode(credentials.trim()).ok()?;
            let text = String::from_utf8(decoded).ok()?;
            let (user, password) = text.split_once(':').unwrap_or((&text, ""));
            return Some(if password.is_empty() { user } else { password }.to_owned());
        }
        return None;
    }
    headers.get("x-api-key")?.to_str().ok().map(|k| k.trim().to_owned())
}

/// The middleware in front of every route: names the caller, or answers `401`.
pub async fn authenticate(State(state): State<AppState>, mut req: Request, next: Next) -> Response {
    let caller = match &state.config.api_keys {
        None => Caller(None),
        Some(_) if req.uri().path() == OPEN => Caller(None),
        Some(keys) => {
            let headers = req.headers();
            let has_credentials =
                headers.contains_key(header::AUTHORIZATION) || headers.contains_key("x-api-key");
            match presented(headers).filter(|k| !k.is_empty()).and_then(|k| keys.owner(&k)) {
                Some(owner) => Caller(Some(owner)),
                None => return ApiError::Unauthorized { presented: has_credentials }.into_response(),
            }
        }
    };
    req.extensions_mut().insert(caller.clone());
    let mut response = next.run(req).await;
    // For the request log, which runs outside this middleware.
    response.extensions_mut().insert(caller);
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_keys_file_takes_keys_and_hashes_and_skips_comments_and_blank_lines() {
        let hashed: String = Sha256::digest(b"second").iter().map(|b| format!("{b:02x}")).collect();
        let keys = ApiKeys::parse(&format!("# team keys\n\n  first  \nsha256:{hashed}\n")).unwrap();
        assert_eq!(keys.len(), 2);
        let (a, b) = (keys.owner("first").unwrap(), keys.owner("second").unwrap());
        assert_ne!(a, b);
        assert_eq!(keys.owner("first"), Some(a), "the same key, the same owner");
        for wrong in ["", "firs", "first ", "# team keys", &hashed] {
            assert_eq!(keys.owner(wrong), None, "{wrong:?}");
        }
        assert!(ApiKeys::parse("# only a comment\n\n").unwrap_err().contains("no key"));
        assert!(ApiKeys::parse("sha256:abc\n").unwrap_err().contains("line 1"));
    }

    #[test]
    fn a_key_is_presented_as_bearer_basic_password_basic_user_or_x_api_key() {
        let with = |name: &str, value: &str| {
            let mut h = HeaderMap::new();
            h.insert(axum::http::HeaderName::from_bytes(name.as_bytes()).unwrap(), value.parse().unwrap());
            presented(&h)
        };
        let basic = |text: &str| format!("Basic {}", BASE64.encode(text));
        assert_eq!(with("authorization", "Bearer k1 ").as_deref(), Some("k1"));
        assert_eq!(with("authorization", &basic("anyone:k2")).as_deref(), Some("k2"));
        assert_eq!(with("authorization", &basic("k3:")).as_deref(), Some("k3"));
        assert_eq!(with("authorization", &basic("k4")).as_deref(), Some("k4"));
        assert_eq!(with("x-api-key", "k5").as_deref(), Some("k5"));
        // A colon in the password stays part of it; a scheme we do not take, or a body that is
        // not base64 of UTF-8, presents nothing.
        assert_eq!(with("authorization", &basic("u:a:b")).as_deref(), Some("a:b"));
        assert_eq!(with("authorization", "Digest k6"), None);
        assert_eq!(with("authorization", "Basic %%%"), None);
    }
}
