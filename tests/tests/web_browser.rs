//! End to end in a real headless browser: the `web` binary as a process, connected over
//! zenoh to a stand-in swarm; Chromium opens the dashboard, starts a mission from the form,
//! and sees telemetry move on the page. The screenshot is saved to
//! `target/artifacts/dashboard.png`. Needs Debian's `chromium` (`.ci/deps-web.sh`).

#[path = "../src/web.rs"]
mod web_harness;

use std::time::Duration;

use web_harness::{chromium, root, router, unique_prefix, Browser, FakeSwarm, WebProcess};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_starts_a_mission_and_shows_it_flying() {
    let Some(exe) = chromium() else {
        assert!(std::env::var_os("CI").is_none(), "chromium is missing on CI: source .ci/deps-web.sh");
        eprintln!("skipped: chromium is not installed (apt-get install -y chromium chromium-driver)");
        return;
    };
    let (hub, endpoint) = router().await;
    let prefix = unique_prefix("web-browser");
    let swarm = FakeSwarm::start(hub.clone(), prefix.clone()).await;
    let web = WebProcess::start(&endpoint, &prefix, &[]).await;
    let mut b = Browser::launch(&exe, 1400, 1050).await;
    b.goto(&format!("http://{}/", web.addr)).await;
    assert!(b.wait_for("document.body && document.body.dataset.ready === '1'", Duration::from_secs(20)).await, "the page did not load its catalog");
    assert!(b.wait_for("document.getElementById('link').textContent.includes('live')", Duration::from_secs(20)).await, "the telemetry socket did not open");

    // Fill the form as a person would and press Start.
    b.eval("(() => { const f = (id, v) => { const e = document.getElementById(id); e.value = v; e.dispatchEvent(new Event('change')); }; f('scenario', 'path2'); f('followers', '3'); f('shape', 'v'); f('spacing', '2'); f('circumstance', 'disturbed'); document.getElementById('start').click(); return true; })()").await;
    assert!(b.wait_for("document.getElementById('mission-id').textContent === '1'", Duration::from_secs(20)).await, "no mission id on the page: {}", b.eval("document.getElementById('form-error').textContent").await);
    let t0: f64 = b.eval("Number(document.getElementById('sim-time').textContent)").await.as_f64().unwrap_or(0.0);
    assert!(b.wait_for(&format!("Number(document.getElementById('sim-time').textContent) > {t0} + 3"), Duration::from_secs(20)).await, "mission time does not advance on the page");
    assert!(b.wait_for("document.getElementById('agent-count').textContent === '4'", Duration::from_secs(10)).await, "not every agent shows");
    assert!(b.wait_for("document.querySelectorAll('#roster tbody tr').length === 4", Duration::from_secs(10)).await, "roster incomplete");
    // Telemetry moves: the leader's position in the table of frames changes over time.
    let moved = b.eval("new Promise(r => { const p = () => JSON.stringify([...document.querySelectorAll('#roster tbody tr td:nth-child(5)')].map(td => td.textContent)); const a = p(); setTimeout(() => r(a !== p()), 1500); })").await;
    assert_eq!(moved, serde_json::json!(true), "the formation errors on the page do not change");
    let frames: f64 = b.eval("Number(document.getElementById('frame-count').textContent)").await.as_f64().unwrap_or(0.0);
    assert!(frames > 20.0, "only {frames} frames reached the page");
    // Let the trails grow a little for a readable screenshot.
    tokio::time::sleep(Duration::from_secs(4)).await;
    let shot = root().join("target/artifacts/dashboard.png");
    b.screenshot(&shot).await;
    assert!(std::fs::metadata(&shot).map(|m| m.len() > 10_000).unwrap_or(false), "screenshot missing or empty");

    // The Stop button reaches the swarm.
    b.eval("document.getElementById('stop').click(), true").await;
    assert!(b.wait_for("document.getElementById('control-msg').textContent.includes('stopped')", Duration::from_secs(10)).await, "stop did not confirm");
    let requests = swarm.requests.lock().expect("lock").clone();
    assert!(requests.iter().any(|r| matches!(r, wire::MissionRequest::Start(s) if s.scenario == "path2" && s.followers == 3 && s.circumstance == "disturbed")), "{requests:?}");
    assert!(requests.iter().any(|r| matches!(r, wire::MissionRequest::Stop { mission: 1 })), "{requests:?}");
    b.close().await;
}
