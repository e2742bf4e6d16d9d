//! Bearer-token auth with two scopes. Tokens are stored (and cached) as SHA-256 hashes; a
//! client token cannot call worker routes and vice versa.

use axum::extract::FromRequestParts;
use axum::http::StatusCode;
use axum::http::request::Parts;

use super::AppState;
use crate::error::ApiError;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    Client,
    Worker,
}

impl Scope {
    pub fn as_str(self) -> &'static str {
        match self {
            Scope::Client => "client",
            Scope::Worker => "worker",
        }
    }

    pub fn parse(s: &str) -> Option<Scope> {
        match s {
            "client" => Some(Scope::Client),
            "worker" => Some(Scope::Worker),
            _ => None,
        }
    }
}

pub fn hash_token(token: &str) -> String {
    comvs_core::checksum::sha256_hex(token.as_bytes())
}

/// A new random token: `comvs_` + 32 random bytes in hex.
pub fn new_token() -> String {
    super::random_id("comvs_", 32)
}

async fn scope_of(state: &AppState, parts: &Parts) -> Result<(Scope, String), ApiError> {
    let unauthorized = |m: &str| ApiError::new(StatusCode::UNAUTHORIZED, "unauthorized", m);
    let header = parts
        .headers
        .get(axum::http::header::AUTHORIZATION)
        .ok_or_else(|| unauthorized("missing Authorization: Bearer token"))?;
    let token = header
        .to_str()
        .ok()
        .and_then(|h| h.strip_prefix("Bearer "))
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .ok_or_else(|| unauthorized("Authorization header is not 'Bearer TOKEN'"))?;
    let hash = hash_token(token);
    if let Some(s) = state.tokens.read().await.get(&hash) {
        return Ok((*s, hash));
    }
    // Tokens created with `comvs-server token create` while the server runs.
    let scope = crate::store::token_scope(&state.pool, &hash)
        .await?
        .and_then(|s| Scope::parse(&s))
        .ok_or_else(|| unauthorized("unknown token"))?;
    state.tokens.write().await.insert(hash.clone(), scope);
    Ok((scope, hash))
}

/// The caller's token hash, when its scope is `want`.
async fn require(state: &AppState, parts: &Parts, want: Scope) -> Result<String, ApiError> {
    let (got, hash) = scope_of(state, parts).await?;
    if got != want {
        return Err(ApiError::new(
            StatusCode::FORBIDDEN,
            "forbidden",
            format!(
                "a {} token cannot call {} routes",
                got.as_str(),
                want.as_str()
            ),
        ));
    }
    Ok(hash)
}

/// Extractor: the request carries a client-scope token.
pub struct ClientAuth;
/// Extractor: the request carries a worker-scope token; holds the token's SHA-256 hash, which
/// binds the workers it registers (and so their leases) to it.
pub struct WorkerAuth(pub String);

impl FromRequestParts<AppState> for ClientAuth {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        require(state, parts, Scope::Client)
            .await
            .map(|_| ClientAuth)
    }
}

impl FromRequestParts<AppState> for WorkerAuth {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        require(state, parts, Scope::Worker).await.map(WorkerAuth)
    }
}
