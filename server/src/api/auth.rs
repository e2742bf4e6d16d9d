//! Bearer-token auth with two scopes. Tokens are stored (and cached) as SHA-256 hashes; a
//! client token cannot call worker routes and vice versa.

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::time::{Duration, Instant};

use axum::extract::{ConnectInfo, FromRequestParts};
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

/// Failed authentications (unknown tokens) per client address in fixed one-minute windows:
/// past the limit, every request from the address is refused until its window ends, so
/// tokens cannot be guessed at speed (a right guess is refused too).
pub struct AuthFailures {
    limit: u32,
    windows: std::sync::Mutex<HashMap<IpAddr, (Instant, u32)>>,
}

const WINDOW: Duration = Duration::from_secs(60);
/// Addresses tracked at most; beyond, windows that ended are dropped first.
const MAX_TRACKED: usize = 100_000;

impl AuthFailures {
    pub fn new(limit: u32) -> Self {
        Self {
            limit,
            windows: Default::default(),
        }
    }

    /// `Err(seconds left)` while `ip` is locked out.
    fn check(&self, ip: IpAddr) -> Result<(), u64> {
        let windows = self.windows.lock().expect("auth windows");
        match windows.get(&ip) {
            Some(&(start, n)) if self.limit > 0 && n >= self.limit => {
                let left = WINDOW.saturating_sub(start.elapsed());
                if left.is_zero() {
                    Ok(())
                } else {
                    Err(left.as_secs().max(1))
                }
            }
            _ => Ok(()),
        }
    }

    fn record(&self, ip: IpAddr) {
        if self.limit == 0 {
            return;
        }
        let mut windows = self.windows.lock().expect("auth windows");
        if windows.len() >= MAX_TRACKED {
            windows.retain(|_, (start, _)| start.elapsed() < WINDOW);
            if windows.len() >= MAX_TRACKED {
                windows.clear();
            }
        }
        let now = Instant::now();
        let w = windows.entry(ip).or_insert((now, 0));
        if now.duration_since(w.0) >= WINDOW {
            *w = (now, 0);
        }
        w.1 += 1;
        if w.1 == self.limit {
            tracing::warn!(%ip, limit = self.limit, "too many unknown tokens: address locked out for a minute");
        }
    }
}

async fn scope_of(state: &AppState, parts: &Parts) -> Result<(Scope, String), ApiError> {
    let unauthorized = |m: &str| ApiError::new(StatusCode::UNAUTHORIZED, "unauthorized", m);
    // The peer address (absent when the router is driven without a socket, as in unit tests).
    let ip = parts
        .extensions
        .get::<ConnectInfo<SocketAddr>>()
        .map(|c| c.0.ip());
    if let Some(ip) = ip
        && let Err(seconds) = state.auth_failures.check(ip)
    {
        let mut e = ApiError::new(
            StatusCode::TOO_MANY_REQUESTS,
            "too_many_auth_failures",
            format!(
                "more than {} unknown tokens from {ip} in a minute; retry in {seconds} s",
                state.config.auth_failures_per_minute
            ),
        );
        e.retry_after = Some(seconds);
        return Err(e);
    }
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
    let Some(scope) = crate::store::token_scope(&state.pool, &hash)
        .await?
        .and_then(|s| Scope::parse(&s))
    else {
        if let Some(ip) = ip {
            state.auth_failures.record(ip);
        }
        return Err(unauthorized("unknown token"));
    };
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
