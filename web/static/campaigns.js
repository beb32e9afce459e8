// Campaigns panel: starts a small robustness campaign (POST /api/campaigns), follows its
// progress over the WebSocket /api/campaigns/{id}/progress and, once done, draws the served
// per-controller CDF (cdf.svg, inline) and the headline numbers. Uses app.js's $, api,
// headers and problemText.
"use strict";

const campaign = { id: null, ws: null };

function campaignBody() {
  const controllers = [...document.querySelectorAll("#campaign-form input[name=ctl]:checked")].map((c) => c.value);
  const duration = Number($("campaign-duration").value);
  let params;
  try { params = JSON.parse($("campaign-params").value || "{}"); }
  catch (e) { throw new Error("params: not JSON (" + e.message + ")"); }
  return {
    samples: Number($("campaign-samples").value),
    seed: Number($("campaign-seed").value),
    controllers,
    mission: { scenario: "path1", followers: 1, duration_s: duration },
    params,
  };
}

function campaignStatus(text, bad) {
  const box = $("campaign-msg");
  box.hidden = !text;
  box.textContent = text || "";
  box.className = bad ? "error" : "msg";
}

function onCampaignProgress(p) {
  $("campaign-bar").max = p.total;
  $("campaign-bar").value = p.done;
  const eta = p.eta_s === null || p.eta_s === undefined ? "" : `, ETA ${p.eta_s.toFixed(0)} s`;
  $("campaign-state").textContent = `campaign ${p.id}: ${p.state}, ${p.done}/${p.total} samples, ${p.elapsed_s.toFixed(1)} s${eta}`;
  document.body.dataset.campaignState = p.state;
  if (p.state === "done") showCampaign(p.id);
  if (p.state === "failed") campaignStatus(p.error || "failed", true);
}

function followCampaign(id) {
  if (campaign.ws) campaign.ws.close();
  campaign.id = id;
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const token = $("token").value.trim();
  const protocols = token ? ["swarm-telemetry", "bearer." + token] : [];
  const ws = new WebSocket(`${proto}//${location.host}/api/campaigns/${id}/progress`, protocols);
  campaign.ws = ws;
  ws.onmessage = (m) => { try { onCampaignProgress(JSON.parse(m.data)); } catch (e) { console.error(e); } };
}

const mm = (x) => (x === null || x === undefined ? "–" : (x * 1000).toFixed(2));
const pct = (x) => (x === null || x === undefined ? "–" : (100 * x).toFixed(1) + " %");

async function showCampaign(id) {
  const r = await api("GET", `/api/campaigns/${id}`);
  if (!r.ok || !r.data.summary) { campaignStatus(problemText(r), true); return; }
  const s = r.data.summary;
  const rows = s.controllers.map((c) =>
    `<tr><td>${c.name}</td><td>${pct(c.success.rate)}</td><td>${mm(c.rmse_after_m.p50)}</td><td>${mm(c.rmse_after_m.p99)}</td><td>${mm(c.rmse_after_m.max)}</td></tr>`);
  $("campaign-table").querySelector("tbody").innerHTML = rows.join("");
  const res = await fetch(`/api/campaigns/${id}/figures/cdf.svg`, { headers: headers(false) });
  // The service's own figure (sim::campaign::report, as swarm campaign writes it), drawn inline.
  if (res.ok) $("campaign-cdf").innerHTML = await res.text();
  $("campaign-csv").href = `/api/campaigns/${id}/samples.csv`;
  $("campaign-md").href = `/api/campaigns/${id}/CAMPAIGN.md`;
  $("campaign-card").hidden = false;
  document.body.dataset.campaignShown = String(id);
}

async function startCampaign(ev) {
  ev.preventDefault();
  campaignStatus("");
  let r;
  $("campaign-start").disabled = true;
  try {
    r = await api("POST", "/api/campaigns", campaignBody());
  } catch (e) {
    r = { ok: false, status: 0, data: { detail: String(e.message || e) } };
  } finally {
    $("campaign-start").disabled = false;
  }
  if (!r.ok) { campaignStatus(problemText(r), true); return; }
  followCampaign(r.data.id);
}

// With a token the files must carry it: a plain link cannot set Authorization.
async function downloadWithToken(ev) {
  if (!$("token").value.trim()) return;
  ev.preventDefault();
  const link = ev.currentTarget;
  const res = await fetch(link.getAttribute("href"), { headers: headers(false) });
  if (!res.ok) { campaignStatus(`${res.status} ${await res.text()}`, true); return; }
  const url = URL.createObjectURL(await res.blob());
  const name = link.getAttribute("href").split("/").pop();
  Object.assign(document.createElement("a"), { href: url, download: `campaign-${campaign.id}-${name}` }).click();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

$("campaign-form").addEventListener("submit", startCampaign);
$("campaign-csv").addEventListener("click", downloadWithToken);
$("campaign-md").addEventListener("click", downloadWithToken);
