//! End to end in a real headless browser: real `coordinator` and `agent` processes (the
//! runtime harness) and the real `web` process; Chromium opens the dashboard, starts a mission
//! from the form, sees telemetry move on the page, reforms, presses the red E-STOP (every
//! agent's failsafe mode shows landing), stops the mission and runs a small campaign from the
//! campaign panel (its CDF drawn on the page). The screenshots are saved to
//! `target/artifacts/dashboard.png` and `dashboard-campaign.png`. Needs Debian's `chromium` (`.ci/deps-web.sh`).

#[path = "../src/web.rs"]
mod web_harness;

use std::time::Duration;

use integration_tests::Swarm;
use web_harness::{chromium, root, Browser, WebProcess};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_starts_a_mission_and_shows_it_flying() {
    let Some(exe) = chromium() else {
        integration_tests::skip("chromium is not installed (.ci/deps-web.sh, or apt-get install chromium)");
        return;
    };
    let swarm = Swarm::start("web-browser", 4);
    let web = WebProcess::start(&swarm.endpoint, &swarm.prefix, &[]).await;
    web.wait_present(4, Duration::from_secs(30)).await;
    let mut b = Browser::launch(&exe, 1400, 1050).await;
    b.goto(&format!("http://{}/", web.addr)).await;
    assert!(
        b.wait_for("document.body && document.body.dataset.ready === '1'", Duration::from_secs(20)).await,
        "the page did not load its catalog"
    );
    assert!(
        b.wait_for("document.getElementById('link').textContent.includes('live')", Duration::from_secs(20))
            .await,
        "the telemetry socket did not open"
    );

    // Fill the form as a person would and press Start.
    b.eval(
        "(() => { const f = (id, v) => { const e = document.getElementById(id); e.value = v; \
        e.dispatchEvent(new Event('change')); }; f('scenario', 'path2'); f('followers', '3'); \
        f('shape', 'v'); f('spacing', '2'); f('circumstance', 'disturbed'); f('duration', \
        '40'); document.getElementById('start').click(); return true; })()",
    )
    .await;
    let started = b
        .wait_for(
            "/^[0-9]+$/.test(document.getElementById('mission-id').textContent)",
            Duration::from_secs(20),
        )
        .await;
    assert!(
        started,
        "no mission id on the page: {}",
        b.eval("document.getElementById('form-error').textContent").await
    );
    assert!(
        b.wait_for("Number(document.getElementById('sim-time').textContent) > 3", Duration::from_secs(30))
            .await,
        "mission time does not advance on the page"
    );
    // Someone who joins late: the reloaded page follows the running mission, and its plots start
    // at the mission's start (from the recorded history), then continue live without a gap or a
    // duplicate.
    let id = b.eval("Number(document.getElementById('mission-id').textContent)").await;
    let history = web.call("GET", &format!("/api/missions/{id}/history?max_points=2"), "").await;
    assert_eq!(history.status, 200, "{}", history.body);
    let start_s = history.json()["agents"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|a| a["samples"][0]["t_s"].as_f64())
        .fold(f64::INFINITY, f64::min);
    assert!(start_s < 1.0, "the history starts at the mission's start, not at {start_s} s");
    b.goto(&format!("http://{}/", web.addr)).await;
    assert!(
        b.wait_for(
            &format!("typeof ui !== 'undefined' && ui.historyLoaded === {id}"),
            Duration::from_secs(20)
        )
        .await,
        "the reloaded page did not load mission {id}'s history"
    );
    let joined_s = b.eval("Number(document.getElementById('sim-time').textContent)").await;
    assert!(joined_s.as_f64().unwrap_or(0.0) > 3.0, "joined at {joined_s} s: not late");
    assert_eq!(
        b.eval("plotStartS()").await.as_f64(),
        Some(start_s),
        "the plots start at the mission's start"
    );
    let seamless =
        "(() => { let n = 0; for (const m of [ui.trails, ui.dist, ui.err]) for (const a of m.values()) \
        for (let i = 1; i < a.length; i++, n++) { const d = a[i][0] - a[i - 1][0]; if (!(d > 0) || d > 0.5) \
        return `gap or duplicate of ${d} s at ${a[i][0]} s`; } return n; })()";
    assert!(
        b.wait_for(&format!("typeof {seamless} === 'number' && {seamless} > 300"), Duration::from_secs(20))
            .await,
        "the plots are not one seamless series: {}",
        b.eval(seamless).await
    );
    assert!(
        b.wait_for("document.getElementById('agent-count').textContent === '4'", Duration::from_secs(10))
            .await,
        "not every agent shows"
    );
    assert!(
        b.wait_for("document.querySelectorAll('#roster tbody tr').length === 4", Duration::from_secs(10))
            .await,
        "roster incomplete"
    );
    // Telemetry moves: the distances in the roster change over 1.5 s.
    let moved = b
        .eval(
            "new Promise(r => { const p = () => \
        JSON.stringify([...document.querySelectorAll('#roster tbody tr \
        td:nth-child(6)')].map(td => td.textContent)); const a = p(); setTimeout(() => r(a !== \
        p()), 1500); })",
        )
        .await;
    assert_eq!(moved, serde_json::json!(true), "the leader distances on the page do not change");
    let frames: f64 =
        b.eval("Number(document.getElementById('frame-count').textContent)").await.as_f64().unwrap_or(0.0);
    assert!(frames > 20.0, "only {frames} frames reached the page");
    // The formation control reaches the coordinator: a new shape and a new leader.
    assert!(
        b.wait_for(
            "document.querySelectorAll('#reform-leader option').length === 5",
            Duration::from_secs(10)
        )
        .await,
        "the leader choice does not list the members"
    );
    b.eval(
        "(() => { const f = (id, v) => { const e = document.getElementById(id); e.value = v; \
        e.dispatchEvent(new Event('change')); }; f('reform-shape', 'line'); f('reform-spacing', \
        '1.5'); f('reform-leader', '2'); document.getElementById('reform').click(); return \
        true; })()",
    )
    .await;
    let applied = b
        .wait_for(
            "document.getElementById('control-msg').textContent.includes('formation applied') && \
        document.getElementById('leader').textContent === '2'",
            Duration::from_secs(10),
        )
        .await;
    assert!(
        applied,
        "reform did not confirm: {}",
        b.eval("document.getElementById('control-msg').textContent").await
    );
    assert!(
        b.wait_for(
            "document.getElementById('events').textContent.includes('formation changed: leader 2')",
            Duration::from_secs(10)
        )
        .await,
        "no formation-changed event on the page"
    );
    // Let the trails grow (and the new formation settle) for a readable screenshot.
    tokio::time::sleep(Duration::from_secs(8)).await;
    let shot = root().join("target/artifacts/dashboard.png");
    b.screenshot(&shot).await;
    assert!(
        std::fs::metadata(&shot).map(|m| m.len() > 10_000).unwrap_or(false),
        "screenshot missing or empty"
    );

    // The red E-STOP button reaches the agents directly: every roster row shows its failsafe
    // mode going to landing (or already landed).
    b.eval("document.getElementById('estop').click(), true").await;
    assert!(
        b.wait_for(
            "document.getElementById('control-msg').textContent.includes('e-stop sent (land) to every agent: \
            acknowledged by all')",
            Duration::from_secs(10)
        )
        .await,
        "e-stop did not confirm: {}",
        b.eval("document.getElementById('control-msg').textContent").await
    );
    let landing = "[...document.querySelectorAll('#roster tbody tr .badge')].filter(e => \
        /mode-(landing|landed)/.test(e.className)).length === 4";
    assert!(
        b.wait_for(landing, Duration::from_secs(10)).await,
        "not every agent shows landing: {}",
        b.eval("[...document.querySelectorAll('#roster tbody tr .badge')].map(e => e.textContent).join(',')")
            .await
    );

    // The Stop button reaches the coordinator.
    b.eval("document.getElementById('stop').click(), true").await;
    assert!(
        b.wait_for(
            "document.getElementById('control-msg').textContent.includes('stopped')",
            Duration::from_secs(10)
        )
        .await,
        "stop did not confirm: {}",
        b.eval("document.getElementById('control-msg').textContent").await
    );
    assert!(
        b.wait_for(
            "document.getElementById('mission-state').textContent === 'aborted'",
            Duration::from_secs(10)
        )
        .await,
        "the page did not see the abort"
    );

    // The campaign panel: its default small campaign runs, and the served CDF is drawn inline
    // with one table row per controller.
    b.eval("document.getElementById('campaign-start').click(), true").await;
    assert!(
        b.wait_for(
            "document.body.dataset.campaignShown && document.querySelector('#campaign-cdf svg') !== null \
            && document.querySelectorAll('#campaign-table tbody tr').length === 2",
            Duration::from_secs(60)
        )
        .await,
        "the campaign's CDF is not on the page: {} / {}",
        b.eval("document.getElementById('campaign-state').textContent").await,
        b.eval("document.getElementById('campaign-msg').textContent").await
    );
    b.eval("document.getElementById('campaign-card').scrollIntoView(), true").await;
    b.screenshot(&root().join("target/artifacts/dashboard-campaign.png")).await;
    b.close().await;
}
