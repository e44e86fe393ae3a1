// The tunnel console: draws the rig's snapshot (server-sent events) and sends the operator's commands.
// Every command goes to POST /api/command with the page's token; the node's answer is shown verbatim.
"use strict";
const TOKEN = document.querySelector('meta[name="console-token"]').content;
let nodeAlive = false;

function $(id) { return document.getElementById(id); }
function fmt(x, digits) { return (x === null || x === undefined) ? "-" : Number(x).toFixed(digits); }

function draw(channel, sig) {
  const canvas = $("plot-" + channel), ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  $("label-" + channel).textContent = sig.label + (sig.unit ? " (" + sig.unit + ")" : "");
  const osc = $("osc-" + channel);
  osc.textContent = sig.oscillation;
  osc.className = "osc" + (sig.oscillating ? "" : " none");
  const t = sig.t_s, v = sig.values;
  if (!t || t.length < 2) return;
  let lo = Math.min(...v), hi = Math.max(...v);
  if (hi - lo < 1e-12) { lo -= 1; hi += 1; }
  const pad = 0.08 * (hi - lo); lo -= pad; hi += pad;
  const t0 = t[0], t1 = t[t.length - 1];
  const X = (x) => 50 + (w - 60) * (x - t0) / (t1 - t0), Y = (y) => h - 20 - (h - 30) * (y - lo) / (hi - lo);
  ctx.strokeStyle = "#ccc"; ctx.fillStyle = "#555"; ctx.font = "11px sans-serif";
  ctx.beginPath(); ctx.moveTo(50, Y(0)); ctx.lineTo(w - 10, Y(0)); ctx.stroke();
  ctx.fillText(hi.toPrecision(3), 2, 14); ctx.fillText(lo.toPrecision(3), 2, h - 22);
  ctx.fillText("t = " + t0.toFixed(2) + " s", 50, h - 5); ctx.fillText(t1.toFixed(2) + " s", w - 60, h - 5);
  ctx.strokeStyle = channel === "accelerometer" ? "#1565c0" : "#ef6c00"; ctx.lineWidth = 1.2;
  ctx.beginPath(); ctx.moveTo(X(t[0]), Y(v[0]));
  for (let i = 1; i < t.length; i++) ctx.lineTo(X(t[i]), Y(v[i]));
  ctx.stroke();
}

function render(s) {
  nodeAlive = s.node.alive;
  const node = $("node");
  node.className = "node " + (nodeAlive ? "alive" : "gone");
  node.textContent = nodeAlive ? "node " + s.node.names.join(", ") + " alive"
                               : "NODE GONE: commands are refused";
  for (const b of document.querySelectorAll("button.cmd")) b.disabled = !nodeAlive;
  const st = s.state;
  if (st) {
    $("run_state").textContent = st.run_state;
    $("speed_mps").textContent = fmt(st.speed_mps, 1);
    $("speed_set_mps").textContent = fmt(st.speed_set_mps, 1);
    $("alpha_deg").textContent = fmt(st.alpha_deg, 2);
    $("t_s").textContent = fmt(st.t_s, 2);
    $("estop").textContent = st.estop_latched ? "LATCHED" : "clear";
    const banner = $("estop-banner");
    banner.className = "estop" + (st.estop_latched ? "" : " hidden");
    banner.textContent = st.estop_latched ? "EMERGENCY STOP LATCHED: " + (st.estop_cause || "") + " (reset when the fan has stopped)" : "";
  }
  for (const ch of ["accelerometer", "strain"]) draw(ch, s.signals[ch]);
  const list = $("events");
  list.replaceChildren(...s.events.slice().reverse().map((e) => {
    const li = document.createElement("li");
    li.textContent = "t = " + e.t_s.toFixed(2) + " s " + e.kind + ": " + e.text;
    return li;
  }));
}

async function send(action, params) {
  const reply = $("reply");
  try {
    const r = await fetch("/api/command", {
      method: "POST", headers: {"Content-Type": "application/json", "X-Console-Token": TOKEN},
      body: JSON.stringify({action: action, params: params || {}}),
    });
    const answer = await r.json();
    reply.textContent = answer.ok ? answer.summary : answer.error;
    reply.className = "reply " + (answer.ok ? "accepted" : "refused");
  } catch (err) {
    reply.textContent = "the console did not answer: " + err;
    reply.className = "reply refused";
  }
}

function connect() {
  const stream = new EventSource("/api/stream?token=" + encodeURIComponent(TOKEN));
  stream.onmessage = (ev) => render(JSON.parse(ev.data));
  stream.onerror = () => {
    const node = $("node");
    node.className = "node gone"; node.textContent = "console not reachable";
    for (const b of document.querySelectorAll("button.cmd")) b.disabled = true;
  };
}

document.addEventListener("DOMContentLoaded", () => {
  $("btn-speed").onclick = () => send("set_speed", {speed_mps: Number($("speed").value)});
  $("btn-alpha").onclick = () => send("set_alpha", {alpha_deg: Number($("alpha").value)});
  $("btn-start").onclick = () => send("start");
  $("btn-stop").onclick = () => send("stop");
  $("btn-reset").onclick = () => send("reset");
  $("btn-estop").onclick = () => send("emergency_stop");
  connect();
});
