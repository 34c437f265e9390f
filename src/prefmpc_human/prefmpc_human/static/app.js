// The labelling page: renders the node's state (Server-Sent Events), posts answers and
// withdrawals, and shows what the answers bought.
"use strict";

let current = null;
let lastAnswer = null;
let lastShown = null;  // the query drawn last: it stays, greyed, until the next one
let shownProgress = "";
// the page's token (served beyond loopback), sent back with every request
const TOKEN = new URLSearchParams(location.search).get("token");
const TOKEN_QUERY = TOKEN ? `?token=${encodeURIComponent(TOKEN)}` : "";
const PALETTE = JSON.parse(document.getElementById("palette").textContent);
// click -> next query shown, for the benchmark (bench/bench_human.py reads it)
window.prefmpcTimings = { clicked: null, shown: [] };

function traces(series, kind, labels) {
  // labels: [name, unit] of each output or input, from the plant
  return series.map((values, i) => ({
    x: values.map((_, k) => k),
    y: values,
    name: labels && labels[i] ? labels[i][0] + (labels[i][1] ? ` [${labels[i][1]}]` : "")
                              : `${kind}${i + 1}`,
    mode: "lines",
    line: {
      color: PALETTE.series[i % PALETTE.series.length],
      dash: PALETTE.dashes[i % PALETTE.dashes.length],
      width: 2,
      ...(kind === "u" ? { shape: "hv" } : {}),
    },
  }));
}

function leftRegion(step) {
  // where a nonlinear plant left its recoverable region (its state held from there on)
  return step === null || step === undefined ? [] : [{
    type: "line", xref: "x", yref: "paper", x0: step, x1: step, y0: 0, y1: 1,
    line: { width: 2, color: PALETTE.limits } }];
}

function shade(lo, hi) {
  return { type: "rect", xref: "paper", x0: 0, x1: 1, y0: lo, y1: hi,
           fillcolor: PALETTE.band_fill, line: { width: 0 }, layer: "below" };
}

function limit(value) {
  return { type: "line", xref: "paper", x0: 0, x1: 1, y0: value, y1: value,
           line: { width: 1.5, dash: "dash", color: PALETTE.limits } };
}

function outputs(traj, band, labels) {
  // the outputs, and with a band on ||y||_2 that norm too: the band bounds the norm only
  const data = traces(traj.y, "y", labels);
  if (band && band.kind === "norm") {
    data.push({ x: traj.norm.map((_, k) => k), y: traj.norm, name: "‖y‖₂", mode: "lines",
                line: { color: PALETTE.norm, width: 3 } });
  }
  return data;
}

function bandShapes(band) {
  if (!band) return [];
  return band.kind === "norm" ? [shade(0, band.eps)] : [shade(-band.eps, band.eps)];
}

function range(trajs, key, bounds) {
  // one y range for both sides, so that the eye compares like with like
  const all = [...bounds, ...trajs.flatMap((t) => t[key].flat())];
  const pad = 0.05 * (Math.max(...all) - Math.min(...all) || 1);
  return [Math.min(...all) - pad, Math.max(...all) + pad];
}

function plot(div, data, title, shapes, yrange, xtitle = "step") {
  return Plotly.react(div, data, {
    title: { text: title, font: { size: 13 } }, margin: { l: 45, r: 10, t: 30, b: 35 },
    xaxis: { title: { text: xtitle } }, yaxis: { range: yrange }, shapes: shapes,
    showlegend: true, legend: { font: { size: 11 } },
    paper_bgcolor: PALETTE.background, plot_bgcolor: PALETTE.background,
  }, { displayModeBar: false, responsive: true });
}

function bandNote(band) {
  return band ? `Shaded: ${band.caption}. ` : "No settling band: this labeller describes none. ";
}

function outputBounds(band) {
  if (!band) return [];
  return band.kind === "norm" ? [0, band.eps] : [-band.eps, band.eps];
}

function showPair(state) {
  const band = state.labeller ? state.labeller.band : null;
  const pair = [current.first, current.second];
  const lo = Math.min(...state.u_min), hi = Math.max(...state.u_max);
  const yrange = range(pair.map((t) => ({ y: [...t.y, ...(band && band.kind === "norm" ?
                                                             [t.norm] : [])] })),
                       "y", outputBounds(band));
  const urange = range(pair, "u", [lo, hi]);
  const drawn = [];
  for (const side of ["first", "second"]) {
    const traj = current[side];
    const fell = traj.left_region_step;
    document.getElementById(`${side}-name`).textContent =
      `${traj.controller} (theta v${traj.theta_version})` +
      (fell === null || fell === undefined ? "" : `: left the recoverable region at step ${fell}`);
    drawn.push(plot(`${side}-y`, outputs(traj, band, state.outputs), "outputs y = C x",
                    [...bandShapes(band), ...leftRegion(fell)], yrange));
    drawn.push(plot(`${side}-u`, traces(traj.u, "u", state.inputs), "inputs u",
                    [limit(lo), limit(hi), ...leftRegion(fell)], urange));
  }
  return Promise.all(drawn);
}

function fixed(value, digits) {
  return value === null ? "-" : value.toFixed(digits);  // null: the learner sent no number
}

function statusText(s) {
  if (!s) return "Learner: no status yet.";
  const head = `Learner: ${s.state}, iteration ${s.iteration}/${s.iterations}, ` +
               `${s.n_labels} labels, theta v${s.theta_version}. `;
  if (s.eval_mean === null) return head + "Evaluation: no evaluation yet.";
  return head + `Evaluation on ${s.eval_states} held-out states (the paper's rule, ` +
         `‖y‖₂ ≤ eps): settling time mean ${fixed(s.eval_mean, 2)}, ` +
         `max ${fixed(s.eval_max, 0)} steps.`;
}

function diag(values) {
  return `diag(${values.map((v) => Number(v).toPrecision(3)).join(", ")})`;
}

function showProgress(state) {
  const p = state.progress;
  const key = JSON.stringify([p, state.labeller, state.recording]);
  if (key === shownProgress) return;  // the panel is drawn again only when it changed
  shownProgress = key;
  const band = state.labeller ? state.labeller.band : null;
  const loops = document.getElementById("bought-loops");
  if (!p || !p.theta) {
    document.getElementById("bought-text").textContent =
      "No controller learned yet: the learner fits its first one after the initial answers.";
    loops.hidden = true;
  } else {
    const t = p.theta;
    document.getElementById("bought-text").textContent =
      `The learner now publishes ${t.controller} (iteration ${t.iteration}, theta v${t.version}). ` +
      `Both closed loops start from the same state ${p.showcase_state}. ${bandNote(band)}` +
      `${p.reference_rule}`;
    loops.hidden = !(p.published && p.reference);
    if (p.published && p.reference) {
      const both = [p.published, p.reference].map((r) => ({
        y: [...r.y, ...(band && band.kind === "norm" ? [r.norm] : [])] }));
      const yrange = range(both, "y", outputBounds(band));
      document.getElementById("published-name").textContent = p.published.controller;
      document.getElementById("reference-name").textContent = p.reference.controller;
      plot("published-y", outputs(p.published, band, state.outputs), "outputs y",
           bandShapes(band), yrange);
      plot("reference-y", outputs(p.reference, band, state.outputs), "outputs y",
           bandShapes(band), yrange);
    }
  }
  const m = p ? p.measure : null;
  const measure = document.getElementById("measure");
  measure.hidden = !(m && m.values.length);
  document.getElementById("measure-caption").textContent = !m ? "" :
    m.values.length ? `The learner's progress: ${m.caption}` :
    `The learner's progress (${m.caption}): no point yet.`;
  if (m && m.values.length) {
    plot("measure", [{ x: m.iterations, y: m.values, name: m.name, mode: "lines+markers",
                       line: { color: PALETTE.measure, width: 2 },
                       text: m.counts.map((n) => `${n} answers`) }],
         m.name, [], [0, 1.02], "iteration");
  }
  const done = !!(p && p.done);
  document.getElementById("final").hidden = !done;
  if (done) {
    const t = p.theta;
    document.getElementById("final-controller").textContent = t ?
      `Your controller: ${t.controller} (theta v${t.version}), Q = ${diag(t.Q)}, ` +
      `R = ${diag(t.R)}, P = ${diag(t.P)}.` : "No controller was learned.";
    document.getElementById("final-summary").textContent = p.summary_path || "(none written)";
    document.getElementById("final-recording").textContent =
      state.recording || "(this run was not recorded)";
    document.getElementById("final-replay-line").hidden = !state.recording;
    document.getElementById("final-replay").textContent =
      `prefmpc replay ${state.recording}   (figures: prefmpc report ${state.recording})`;
  }
}

function historyRow(a, index, over) {
  const row = document.createElement("tr");
  row.className = a.withdrawn ? "answer withdrawn" : "answer";
  for (const text of [a.query_id, a.choice, a.answered_by, a.comment]) {
    const cell = row.insertCell();
    cell.className = text === a.comment ? "text comment" : "text";
    cell.textContent = text;  // text, never HTML: comments are free text
  }
  const action = row.insertCell();
  if (a.withdrawn) {
    action.textContent = `withdrawn; asked again as ${a.requery_id || "a new query"}`;
  } else {
    const button = document.createElement("button");
    button.id = `withdraw-${index}`;
    button.textContent = "Withdraw";
    button.disabled = over;
    button.setAttribute("aria-label", `withdraw the answer to ${a.query_id}`);
    button.addEventListener("click", () => withdraw(a.query_id));
    action.appendChild(button);
  }
  return row;
}

function render(state) {
  const c = state.counts;
  const goal = c.budget > 0 ? c.budget : Math.max(c.answered + c.pending, 1);
  document.getElementById("progress").max = goal;
  document.getElementById("progress").value = c.answered;
  document.getElementById("progress-text").textContent =
    `${c.answered} answered` + (c.budget > 0 ? ` of a budget of ${c.budget}` : "") +
    `, ${c.pending} pending, ${c.skips} skipped, ${c.withdrawn} withdrawn`;
  document.getElementById("learner").textContent = statusText(state.status);
  const previous = current ? current.query_id : null;
  current = state.current;
  // the last pair stays drawn (greyed) until the next comes: no layout from nothing each time
  document.getElementById("query").hidden = !current && !lastShown;
  if (current) lastShown = current.query_id;
  document.getElementById("query").classList.toggle("waiting", !current);
  document.querySelectorAll("button[data-choice]").forEach((b) => { b.disabled = !current; });
  document.getElementById("idle").hidden = !!current;
  const band = state.labeller ? state.labeller.band : null;
  if (current) {
    document.getElementById("query-id").textContent = current.query_id;
    document.getElementById("queue").textContent = `${c.pending} pending`;
    document.getElementById("band-caption").textContent = bandNote(band) +
      "Dashed: input limits.";
    const id = current.query_id;
    const arrived = performance.now();
    showPair(state).then(() => {
      const t = window.prefmpcTimings;
      if (id !== previous && t.clicked !== null) {  // the state's arrival, then its drawing
        const now = performance.now();
        t.shown.push({ query_id: id, ms: now - t.clicked, state_ms: arrived - t.clicked,
                       draw_ms: now - arrived });
        t.clicked = null;
      }
    });
  }
  const over = !!(state.progress && state.progress.done);
  lastAnswer = over ? null : state.last_answer;
  const undo = document.getElementById("undo");
  undo.disabled = !lastAnswer;
  undo.title = lastAnswer ? `withdraw the answer to ${lastAnswer}` : "no answer to withdraw";
  const body = document.getElementById("answered");
  body.replaceChildren(...state.answered.map((a, i) => historyRow(a, i, over)));
  showProgress(state);
}

function post(path, data) {
  return fetch(path, {
    method: "POST",
    headers: { "Content-Type": "application/json", ...(TOKEN ? { "X-Prefmpc-Token": TOKEN } : {}) },
    body: JSON.stringify(data),
  }).then((r) => r.json());
}

async function answer(choice) {
  if (!current) return;
  const comment = document.getElementById("comment");
  window.prefmpcTimings.clicked = performance.now();
  const reply = await post("/api/answer",
                           { query_id: current.query_id, choice: choice, comment: comment.value });
  document.getElementById("reason").textContent = reply.accepted ? "" : reply.reason;
  if (reply.accepted) comment.value = "";
  else window.prefmpcTimings.clicked = null;
}

async function withdraw(queryId) {
  if (!queryId) return;
  const reply = await post("/api/withdraw", { query_id: queryId, comment: "" });
  document.getElementById("reason").textContent = reply.accepted ? "" : reply.reason;
  document.getElementById("notice").textContent = reply.accepted ?
    `Withdrawn: ${queryId}; the learner asks that pair again as ${reply.requery_id}.` : "";
}

document.querySelectorAll("button[data-choice]").forEach((button) =>
  button.addEventListener("click", () => answer(button.dataset.choice)));
document.getElementById("undo").addEventListener("click", () => withdraw(lastAnswer));

const KEYS = { ArrowLeft: "first", ArrowRight: "second", t: "tie", s: "skip" };
document.addEventListener("keydown", (event) => {
  if (event.target.tagName === "INPUT" || event.ctrlKey || event.altKey || event.metaKey) return;
  if (event.key === "u") {
    event.preventDefault();
    withdraw(lastAnswer);
  } else if (event.key in KEYS) {
    event.preventDefault();
    answer(KEYS[event.key]);
  }
});

new EventSource(`/api/events${TOKEN_QUERY}`).onmessage = (event) => render(JSON.parse(event.data));
