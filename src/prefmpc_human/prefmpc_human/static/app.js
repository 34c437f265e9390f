// The labelling page: renders the node's state (Server-Sent Events) and posts answers.
"use strict";

let current = null;
// the page's token (served beyond loopback), sent back with every request
const TOKEN = new URLSearchParams(location.search).get("token");
const TOKEN_QUERY = TOKEN ? `?token=${encodeURIComponent(TOKEN)}` : "";

function traces(series, t0, kind, labels) {
  // labels: [name, unit] of each output or input, from the plant
  return series.map((values, i) => ({
    x: values.map((_, k) => k + t0),
    y: values,
    name: labels && labels[i] ? labels[i][0] + (labels[i][1] ? ` [${labels[i][1]}]` : "")
                              : `${kind}${i + 1}`,
    mode: "lines",
    line: kind === "u" ? { shape: "hv" } : {},
  }));
}

function leftRegion(step) {
  // where a nonlinear plant left its recoverable region (its state held from there on)
  return step === null || step === undefined ? [] : [{
    type: "line", xref: "x", yref: "paper", x0: step, x1: step, y0: 0, y1: 1,
    line: { width: 2, color: "#c33" } }];
}

function band(lo, hi, dash) {
  return { type: "rect", xref: "paper", x0: 0, x1: 1, y0: lo, y1: hi,
           fillcolor: dash ? "rgba(0,0,0,0)" : "rgba(40,160,70,0.15)",
           line: { width: dash ? 1.5 : 0, dash: "dash", color: "#c33" } };
}

function range(pair, key, lo, hi) {
  // one y range for both sides, so that the eye compares like with like
  const all = [lo, hi, ...[pair.first, pair.second].flatMap((t) => t[key].flat())];
  const pad = 0.05 * (Math.max(...all) - Math.min(...all) || 1);
  return [Math.min(...all) - pad, Math.max(...all) + pad];
}

function plot(div, data, title, shapes, yrange) {
  Plotly.react(div, data, {
    title: { text: title, font: { size: 13 } }, margin: { l: 45, r: 10, t: 30, b: 35 },
    xaxis: { title: { text: "step" } }, yaxis: { range: yrange }, shapes: shapes,
    showlegend: true,
  }, { displayModeBar: false, staticPlot: false });
}

function showTrajectory(side, traj, state) {
  const fell = traj.left_region_step;
  document.getElementById(`${side}-name`).textContent =
    `${traj.controller} (theta v${traj.theta_version})` +
    (fell === null || fell === undefined ? "" : `: left the recoverable region at step ${fell}`);
  const eps = state.eps, lo = Math.min(...state.u_min), hi = Math.max(...state.u_max);
  plot(`${side}-y`, traces(traj.y, 0, "y", state.outputs), "outputs y = C x",
       [band(-eps, eps), ...leftRegion(fell)], range(state.current, "y", -eps, eps));
  plot(`${side}-u`, traces(traj.u, 0, "u", state.inputs), "inputs u",
       [band(lo, hi, true), ...leftRegion(fell)], range(state.current, "u", lo, hi));
}

function fixed(value, digits) {
  return value === null ? "-" : value.toFixed(digits);  // null: the learner sent no number
}

function render(state) {
  const c = state.counts;
  const goal = c.budget > 0 ? c.budget : Math.max(c.answered + c.pending, 1);
  document.getElementById("progress").max = goal;
  document.getElementById("progress").value = c.answered;
  document.getElementById("progress-text").textContent =
    `${c.answered} answered` + (c.budget > 0 ? ` of a budget of ${c.budget}` : "") +
    `, ${c.pending} pending, ${c.skips} skipped`;
  const s = state.status;
  document.getElementById("learner").textContent = s ?
    `Learner: ${s.state}, iteration ${s.iteration}/${s.iterations}, ${s.n_labels} labels, ` +
    `theta v${s.theta_version}, evaluation settling time mean ${fixed(s.eval_mean, 2)} ` +
    `max ${fixed(s.eval_max, 0)} steps` : "Learner: no status yet";
  current = state.current;
  document.getElementById("query").hidden = !current;
  document.getElementById("idle").hidden = !!current;
  if (current) {
    document.getElementById("query-id").textContent = current.query_id;
    document.getElementById("queue").textContent = `${c.pending} pending`;
    document.getElementById("eps").textContent = state.eps;
    showTrajectory("first", current.first, state);
    showTrajectory("second", current.second, state);
  }
  const body = document.getElementById("answered");
  body.replaceChildren(...state.answered.map((a) => {
    const row = document.createElement("tr");
    row.className = "answer";
    for (const text of [a.query_id, a.choice, a.answered_by, a.comment]) {
      row.insertCell().textContent = text;  // text, never HTML: comments are free text
    }
    return row;
  }));
}

async function answer(choice) {
  if (!current) return;
  const comment = document.getElementById("comment");
  const reply = await fetch("/api/answer", {
    method: "POST",
    headers: { "Content-Type": "application/json", ...(TOKEN ? { "X-Prefmpc-Token": TOKEN } : {}) },
    body: JSON.stringify({ query_id: current.query_id, choice: choice, comment: comment.value }),
  }).then((r) => r.json());
  document.getElementById("reason").textContent = reply.accepted ? "" : reply.reason;
  if (reply.accepted) comment.value = "";
}

document.querySelectorAll("button[data-choice]").forEach((button) =>
  button.addEventListener("click", () => answer(button.dataset.choice)));

const KEYS = { ArrowLeft: "first", ArrowRight: "second", t: "tie", s: "skip" };
document.addEventListener("keydown", (event) => {
  if (event.target.tagName === "INPUT" || !(event.key in KEYS)) return;
  event.preventDefault();
  answer(KEYS[event.key]);
});

new EventSource(`/api/events${TOKEN_QUERY}`).onmessage = (event) => render(JSON.parse(event.data));
