//! The HTTP surface: [`AppState`], the router with its OpenAPI document, bearer-token auth for
//! mutating endpoints, CORS, and the problem-document fallback.

pub mod body;
pub mod campaign_body;
pub mod campaign_schema;
pub mod campaigns;
pub mod catalog;
pub mod estop;
pub mod history;
pub mod missions;
pub mod recording;
pub mod schema;

use std::any::Any;
use std::sync::Arc;

use axum::extract::{DefaultBodyLimit, FromRequestParts};
use axum::http::request::Parts;
use axum::http::{header, HeaderValue, Method};
use axum::response::{IntoResponse, Response};
use axum::{Json, Router};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use crate::bus::CommandLink;
use crate::error::AppError;
use crate::recorder::RecorderHandle;
use crate::registry::Registry;
use crate::telemetry::TelemetryHandle;
use crate::{dashboard, ws};

/// Largest request body accepted (bytes): a mission with the most waypoints and geometries
/// fits in a tenth of it.
pub const MAX_BODY_BYTES: usize = 1 << 20;

/// What every handler shares.
pub struct Shared {
    /// The coordinator's command queryable (a fake in tests).
    pub link: Arc<dyn CommandLink>,
    pub telemetry: TelemetryHandle,
    pub registry: Registry,
    /// Bearer token required by mutating endpoints; `None` leaves them open (local demo).
    pub token: Option<String>,
    /// Origins allowed by CORS; empty means no CORS headers at all.
    pub cors_origins: Vec<HeaderValue>,
    /// Serialises mission creation, so that two retries with one `Idempotency-Key` cannot both
    /// start a mission. A tokio lock, because it is held across the coordinator round trip.
    pub create_lock: tokio::sync::Mutex<()>,
    /// Robustness campaigns started here, their progress and results.
    pub campaigns: crate::campaigns::Campaigns,
    pub extras: Extras,
}

/// What a launched service has beyond the API: the recorder and the live Foxglove server.
#[derive(Debug, Clone, Default)]
pub struct Extras {
    /// The recorder thread, when this service records missions.
    pub recorder: Option<RecorderHandle>,
    /// Where the Foxglove WebSocket server listens, when it runs.
    pub foxglove_addr: Option<std::net::SocketAddr>,
}

/// Handler state: cheap to clone.
#[derive(Clone)]
pub struct AppState(pub Arc<Shared>);

impl AppState {
    #[must_use]
    pub fn new(
        link: Arc<dyn CommandLink>,
        telemetry: TelemetryHandle,
        token: Option<String>,
        cors_origins: Vec<HeaderValue>,
    ) -> Self {
        Self::with_extras(link, telemetry, token, cors_origins, Extras::default())
    }

    /// [`AppState::new`] with the recorder (which `GET /api/missions/{id}/recording.mcap`
    /// asks) and the Foxglove server's address.
    #[must_use]
    pub fn with_extras(
        link: Arc<dyn CommandLink>,
        telemetry: TelemetryHandle,
        token: Option<String>,
        cors_origins: Vec<HeaderValue>,
        extras: Extras,
    ) -> Self {
        Self(Arc::new(Shared {
            link,
            telemetry,
            registry: Registry::default(),
            token,
            cors_origins,
            create_lock: tokio::sync::Mutex::new(()),
            campaigns: crate::campaigns::Campaigns::default(),
            extras,
        }))
    }
}

impl std::ops::Deref for AppState {
    type Target = Shared;
    fn deref(&self) -> &Shared {
        &self.0
    }
}

/// Proof that the request carried the configured bearer token (or that none is configured).
/// Taken as the first argument of every mutating handler, so auth fails before parsing.
pub struct Authorized;

impl FromRequestParts<AppState> for Authorized {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        crate::auth::check(state.token.as_deref(), crate::auth::bearer(&parts.headers)).map(|()| Self)
    }
}

struct SecurityAddon;

impl Modify for SecurityAddon {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

#[derive(OpenApi)]
#[openapi(
    info(title = "swarm web API", description = "Start and control formation-flight missions, read the roster and reports, stream \
        telemetry, run robustness campaigns. Errors are application/problem+json documents naming the field."),
    modifiers(&SecurityAddon),
    tags((name = "missions"), (name = "agents"), (name = "telemetry"), (name = "campaigns"))
)]
struct ApiDoc;

/// The documented API routes and their OpenAPI document, from the same handler attributes.
pub fn api_routes() -> (Router<AppState>, utoipa::openapi::OpenApi) {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(missions::list, missions::create))
        .routes(routes!(missions::get_one))
        .routes(routes!(missions::stop))
        .routes(routes!(missions::change_formation))
        .routes(routes!(missions::report))
        .routes(routes!(history::history))
        .routes(routes!(recording::recording))
        .routes(routes!(catalog::agents))
        .routes(routes!(estop::estop))
        .routes(routes!(catalog::scenarios))
        .routes(routes!(ws::all_missions))
        .routes(routes!(ws::one_mission))
        .routes(routes!(campaigns::list, campaigns::create))
        .routes(routes!(campaigns::get_one))
        .routes(routes!(campaigns::samples_csv))
        .routes(routes!(campaigns::samples_arrow))
        .routes(routes!(campaigns::markdown))
        .routes(routes!(campaigns::figure))
        .routes(routes!(ws::campaign_progress))
        .split_for_parts()
}

async fn not_found() -> AppError {
    AppError::NotFound("no such endpoint".into())
}

fn cors(origins: &[HeaderValue]) -> CorsLayer {
    CorsLayer::new()
        .allow_origin(AllowOrigin::list(origins.iter().cloned()))
        .allow_methods([Method::GET, Method::POST])
        .allow_headers([
            header::CONTENT_TYPE,
            header::AUTHORIZATION,
            header::HeaderName::from_static("idempotency-key"),
        ])
        .expose_headers([header::LOCATION])
}

/// The served OpenAPI document: utoipa's, with every bound and status written in
/// ([`schema::annotate`]).
#[must_use]
pub fn openapi_json() -> serde_json::Value {
    let (_, doc) = api_routes();
    let mut doc = serde_json::to_value(doc).unwrap_or_default();
    for place in schema::annotate(&mut doc) {
        tracing::error!(place, "OpenAPI bound not written: the schema or route was renamed");
    }
    doc
}

/// Last resort: a panic inside a handler becomes a logged 500 problem document for that
/// request only; the service keeps serving.
fn panic_response(cause: Box<dyn Any + Send + 'static>) -> Response {
    let cause = cause
        .downcast_ref::<&str>()
        .map(ToString::to_string)
        .or_else(|| cause.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into());
    AppError::Internal(format!("handler panicked: {cause}")).into_response()
}

/// The whole service: API, OpenAPI document, WebSocket streams and the dashboard.
pub fn app(state: AppState) -> Router {
    let (api, _) = api_routes();
    let doc = Arc::new(openapi_json());
    let openapi = move || {
        let doc = Arc::clone(&doc);
        async move { Json((*doc).clone()).into_response() }
    };
    let origins = state.cors_origins.clone();
    let router = api
        .route("/api/openapi.json", axum::routing::get(openapi))
        .merge(dashboard::routes())
        .fallback(not_found)
        .with_state(state)
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(CatchPanicLayer::custom(panic_response));
    if origins.is_empty() {
        router
    } else {
        router.layer(cors(&origins))
    }
}
