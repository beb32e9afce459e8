//! `POST /api/estop` through `oneshot`: 200 when every agent it is for acknowledged, 202 with the
//! ones that did not, nothing published for a refused body.
// A failed unwrap is a failed test; `allow-unwrap-in-tests` does not reach helper functions.
#![allow(clippy::unwrap_used)]

mod common;

use axum::http::StatusCode;
use common::*;
use serde_json::json;
use wire::{AgentId, EStop, EStopAction};

#[tokio::test]
async fn an_acknowledged_estop_is_200_and_one_not_acknowledged_by_all_is_202_naming_them() {
    let t = test_app(None, &[]);
    let (s, _, body) = call(&t.app, post("/api/estop", "{}")).await;
    assert_eq!(s, StatusCode::OK, "{body}");
    assert_eq!(body, json!({"action": "land", "agents": null, "acknowledged": true, "unacknowledged": []}));

    *t.link.estop_deaf.lock().unwrap() = vec![AgentId(3)];
    let (s, _, body) = call(&t.app, post("/api/estop", r#"{"agents": [2, 3], "cut": true}"#)).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{body}");
    assert_eq!(
        body,
        json!({"action": "cut", "agents": [2, 3], "acknowledged": false, "unacknowledged": [3]})
    );
    let (s, _, body) = call(&t.app, post("/api/estop", r#"{"agents": [2]}"#)).await;
    assert_eq!((s, &body["unacknowledged"]), (StatusCode::OK, &json!([])), "3 is not asked: {body}");

    let (s, _, p) = call(&t.app, post("/api/estop", r#"{"agents": [2], "land": true}"#)).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{p}");
    let sent = t.link.estops.lock().unwrap().clone();
    assert_eq!(
        sent,
        [
            EStop { agents: None, action: EStopAction::Land },
            EStop { agents: Some(vec![AgentId(2), AgentId(3)]), action: EStopAction::Cut },
            EStop { agents: Some(vec![AgentId(2)]), action: EStopAction::Land },
        ],
        "one call to the link per accepted request, none for the refused one"
    );
}
