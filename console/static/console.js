// The skilang console's page: a hash-routed view over the server's JSON API. Everything shown
// is read from the server (which reads the served folder); the page keeps only what it is
// drawing, so a reload or a server restart loses nothing.
"use strict";

const $ = (sel, el = document) => el.querySelector(sel);

// Element builder: text is always inserted as text, never parsed as HTML.
function h(tag, attrs, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith("on")) el.addEventListener(k.slice(2), v);
    else if (k === "class") el.className = v;
    else el.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

// replaceChildren that skips null/false and flattens arrays (views build optional parts).
function fill(el, ...children) {
  el.replaceChildren(...children.flat(Infinity).filter((c) => c !== null && c !== undefined && c !== false));
  return el;
}

async function api(path, body) {
  const opts = body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  };
  const r = await fetch(path, opts);
  const data = await r.json().catch(() => ({ error: `${r.status} ${r.statusText}` }));
  if (!r.ok) {
    const e = new Error(data.error || `${r.status}`);
    e.field = data.field;
    throw e;
  }
  return data;
}

function toast(message, bad) {
  const el = h("div", { class: bad ? "bad" : "" }, message);
  $("#toast").append(el);
  setTimeout(() => el.remove(), bad ? 9000 : 4000);
}

const q = encodeURIComponent;

// ---- units: values are SI inside; shown in the units an operator reads ----------------------
const SHOWN = { m: ["mm", 1000], "m/s": ["mm/s", 1000], rad: ["deg", 180 / Math.PI] };

function fmt(value, unit) {
  if (value === null || value === undefined) return "—";
  if (typeof value === "string") return value;
  const [u, k] = SHOWN[unit] || [unit === "1" ? "" : unit || "", 1];
  return `${Number((value * k).toPrecision(4))}${u ? " " + u : ""}`;
}
const pct = (x) => (x === null || x === undefined ? "—" : `${Math.round(x * 1000) / 10} %`);
const num = (x, d = 4) => (x === null || x === undefined ? "—" : Number(x.toPrecision(d)));

function duration(s) {
  if (s === null || s === undefined) return "—";
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 5400) return `${Math.round(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

// ---- sidebar ---------------------------------------------------------------------------------
let current = { kind: null, path: null };
let stream = null;
let timers = [];

// Runs are grouped by the folder that holds them (a project keeps many `run-0`s apart only by
// their folders); a group opens when it holds the run shown or a live one, and stays as the
// operator left it across the refreshes.
const openGroups = new Map();

function runGroups(list) {
  const groups = new Map();
  for (const x of list) {
    const folder = x.folder ?? x.path.split("/").slice(0, -1).join("/");
    if (!groups.has(folder)) groups.set(folder, []);
    groups.get(folder).push(x);
  }
  return [...groups.entries()];
}

function runItem(x) {
  return h("li", {}, h("a", {
    href: `#/run/${x.path}`, class: current.kind === "run" && current.path === x.path ? "current" : "",
    title: x.error ? `${x.path}: ${x.error}` : x.path, "data-run": x.path,
  }, x.name, " ", h("span", { class: `badge ${x.status.state}` }, x.status.state), " ",
    h("small", {}, x.episodes != null ? `${x.spent ?? 0}/${x.episodes} episodes` : `${x.recorded}/${x.evaluations ?? "?"}`)));
}

async function refreshLists() {
  try {
    const [t, r] = await Promise.all([api("/api/tasks"), api("/api/runs")]);
    const tl = $("#task-list");
    fill(tl, ...t.tasks.map((x) => h("li", {}, h("a", {
      href: `#/task/${x.path}`, class: current.kind === "task" && current.path === x.path ? "current" : "",
      title: x.path,
    }, x.path))));
    const rl = $("#run-list");
    const groups = runGroups(r.runs);
    fill(rl, ...groups.map(([folder, list], k) => {
      const live = list.some((x) => ["running", "starting"].includes(x.status.state));
      const here = current.kind === "run" && list.some((x) => x.path === current.path);
      const open = openGroups.has(folder) ? openGroups.get(folder) : here || live || k === 0;
      const details = h("details", { class: "run-group", "data-folder": folder, open },
        h("summary", { title: folder || "(the served folder)" }, folder || ".", " ", h("small", {}, `(${list.length})`)),
        h("ul", { class: "list" }, list.map(runItem)));
      details.addEventListener("toggle", () => openGroups.set(folder, details.open));
      return h("li", {}, details);
    }));
  } catch (e) {
    toast(`cannot list the folder: ${e.message}`, true);
  }
}

// ---- routing ---------------------------------------------------------------------------------
function clearView() {
  if (stream) { stream.close(); stream = null; }
  timers.forEach(clearInterval);
  timers = [];
}

async function route() {
  clearView();
  const hash = decodeURIComponent(location.hash.slice(1));
  const main = $("#main");
  const m = hash.match(/^\/(task|run)\/(.+?)(?:::(\w+))?$/);
  if (!m) {
    current = { kind: null, path: null };
    fill(main, h("h1", {}, "skilang console"), h("p", { class: "hint" },
      "Pick a task to see its plan, behaviour tree and learning scenario and to start learning, " +
      "or a run to follow its progress, explore its Pareto front, validate, watch and export solutions."));
  } else {
    current = { kind: m[1], path: m[2] };
    if (m[1] === "task") await showTask(m[2]);
    else await showRun(m[2], m[3] || "progress");
  }
  refreshLists();
}

// ---- task view -------------------------------------------------------------------------------
function sourceView(text, diagnostics) {
  const marks = {};
  for (const d of diagnostics) if (!marks[d.line]) marks[d.line] = d.severity;
  return h("pre", { class: "source", id: "source" }, text.split("\n").map((line, i) =>
    h("span", { class: `line ${marks[i + 1] || ""}`, id: `L${i + 1}` },
      h("span", { class: "ln" }, i + 1), line)));
}

function nodeLabel(n) {
  switch (n.kind) {
    case "run_skill": {
      const args = Object.values(n.args || {}).join(", ");
      return `${n.skill}(${args})`;
    }
    case "check_conditions":
      return `${n.role === "pre" ? "pre" : "post"} ${n.step}: ` +
        (n.conditions || []).map((c) => `${c.negated ? "not " : ""}${c.predicate}(${c.args.join(", ")})`).join(", ");
    case "apply_effects": return `effects ${n.step}`;
    case "sequence": return `Sequence${n.memory ? "*" : ""} ${n.name}`;
    case "selector": return `Fallback${n.memory ? "*" : ""} ${n.name}`;
    case "parallel": return `Parallel ${n.name}`;
    default: return n.name;
  }
}

function treeView(node) {
  const kids = node.children || [];
  const params = node.kind === "run_skill" && node.parameters && node.parameters.length
    ? h("div", { class: "muted", style: "font-size:.85em;margin-left:.5em" },
      node.parameters.map((p) => `${p.name}${p.learnable ? " (learnable)" : ""} = ${fmt(p.value, p.unit)}`).join("; "))
    : null;
  return h("li", { "data-node": node.name, "data-step": node.step ?? "" },
    h("span", { class: `node ${node.kind}`, title: node.kind }, nodeLabel(node)), params,
    kids.length ? h("ul", {}, kids.map(treeView)) : null);
}

function priorText(p) {
  const pr = p.prior;
  if (!pr) return "uniform";
  if (pr.kind === "normal") return `normal(${fmt(pr.mean, p.unit)}, σ ${fmt(pr.std, p.unit)})`;
  if (pr.kind === "uniform") return `uniform(${fmt(pr.low, p.unit)}, ${fmt(pr.high, p.unit)})`;
  return `categorical(${Object.entries(pr.weights).map(([k, w]) => `${k}: ${w}`).join(", ")})`;
}

function parametersTable(params) {
  return h("table", { id: "parameters" }, h("tr", {}, ["parameter", "type", "range", "unit", "prior", "default"].map((c) => h("th", {}, c))),
    params.map((p) => h("tr", {},
      h("td", {}, p.name), h("td", {}, p.type),
      h("td", {}, p.type === "choice" ? p.choices.join(" | ") : `${fmt(p.low, p.unit)} … ${fmt(p.high, p.unit)}`),
      h("td", {}, p.unit), h("td", {}, priorText(p)), h("td", {}, fmt(p.default, p.unit)))));
}

function limitsView(limits) {
  return (limits || []).length ? h("p", {}, "Limits (an episode over one fails): ", h("b", {}, limits.join(", "))) : null;
}

function objectivesView(objectives, required, limits) {
  return h("div", {}, required ? h("p", {}, "Requirement: success in at least ", h("b", {}, pct(required)), " of an evaluation's worlds") : null,
    limitsView(limits),
    objectives.map((o) => h("div", {}, h("b", {}, `${o.name} `), h("span", { class: "muted" }, o.direction),
      h("ul", {}, (o.terms || []).map((t) => h("li", {}, `${t.name} × ${t.weight}`,
        Object.keys(t.args || {}).length ? ` { ${Object.entries(t.args).map(([k, v]) => `${k} ${v}`).join(", ")} }` : ""))))));
}

function randomizationView(r) {
  const rows = (r.perturbations || []).map((p) => h("tr", {},
    h("td", {}, `${p.object}.${p.property}${p.component !== null && p.component !== undefined ? `[${p.component}]` : ""}`),
    h("td", {}, p.mode), h("td", {}, `${p.distribution.kind}(${fmt(p.distribution.a, p.unit)}, ${fmt(p.distribution.b, p.unit)})`),
    h("td", {}, p.clip_low !== null || p.clip_high !== null ? `clip ${fmt(p.clip_low, p.unit)} … ${fmt(p.clip_high, p.unit)}` : "")));
  const starts = (r.starts || []).map((s) => h("p", {}, `${s.object}.${s.property}: known `, h("b", {}, s.known.join(", ")),
    s.unknown.length ? ["; unknown (held out) ", h("b", {}, s.unknown.join(", "))] : ""));
  return h("div", {}, rows.length ? h("table", {}, h("tr", {}, ["target", "mode", "distribution", ""].map((c) => h("th", {}, c))), rows)
    : h("p", { class: "muted" }, "no perturbations"), starts);
}

function learnForm(doc) {
  const b = doc.scenario.budget;
  const field = (name, label, value) => h("label", {}, label, h("input", { name, value: value ?? "", size: 8 }));
  const form = h("form", { class: "inline", id: "learn-form" },
    field("evaluations", "evaluations", b.evaluations), field("worlds", "worlds per evaluation", b.worlds),
    field("episode", "episode (s)", b.episode_s), field("seed", "seed", b.seed), field("workers", "workers", ""),
    h("label", {}, "optimiser", h("select", { name: "optimizer" }, h("option", { value: "" }, `task's (${doc.scenario.optimizer.name})`),
      ["optuna", "gp", "hypermapper", "random"].map((o) => h("option", { value: o }, o)))),
    h("label", {}, "executor", h("select", { name: "executor" }, h("option", { value: "" }, "local"), h("option", { value: "ray" }, "ray"))),
    h("button", { type: "submit", id: "learn-start" }, "Start learning"),
    h("span", { class: "error-text", id: "learn-error" }));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const body = { task: doc.path };
    for (const el of form.elements) if (el.name && el.value !== "") body[el.name] = el.value;
    $("#learn-start").disabled = true;
    $("#learn-error").textContent = "";
    try {
      const r = await api("/api/runs", body);
      toast(`started ${r.run}`);
      location.hash = `#/run/${r.run}`;
    } catch (e) {
      $("#learn-error").textContent = e.message;
    } finally {
      const btn = $("#learn-start");
      if (btn) btn.disabled = false;
    }
  });
  return form;
}

async function showTask(path) {
  const main = $("#main");
  fill(main, h("h1", {}, path), h("p", { class: "muted" }, "compiling (the planner runs)…"));
  let doc;
  try {
    doc = await api(`/api/task?path=${q(path)}`);
  } catch (e) {
    fill(main, h("h1", {}, path), h("p", { class: "error-text" }, e.message));
    return;
  }
  const diags = doc.diagnostics.map((d) => h("pre", { class: `diag ${d.severity}`, "data-code": d.code,
    onclick: () => { const l = $(`#L${d.line}`); if (l) l.scrollIntoView({ block: "center" }); } }, d.text));
  const parts = [h("h1", {}, path, " ", h("span", { class: `badge ${doc.ok ? "done" : "failed"}` }, doc.ok ? "compiles" : "errors")),
    h("section", { class: "card", id: "diagnostics" }, h("h3", {}, `Diagnostics (${doc.diagnostics.length})`),
      diags.length ? diags : h("p", { class: "muted" }, "none: the task checks, plans and compiles"))];
  const left = [h("h3", {}, "Source"), sourceView(doc.source, doc.diagnostics)];
  const right = [];
  if (doc.plan) {
    right.push(h("h3", {}, `Plan (${doc.plan.planner}, ${doc.plan.steps.length} steps, ${num(doc.planning_s, 2)} s)`),
      h("ol", { id: "plan" }, doc.plan.steps.map((s) => h("li", {}, s.text))));
  }
  if (doc.tree) {
    right.push(h("h3", {}, "Behaviour tree"), h("div", { class: "tree", id: "tree" }, h("ul", {}, treeView(doc.tree.root))));
    if (doc.btcpp_xml) {
      const blob = URL.createObjectURL(new Blob([doc.btcpp_xml], { type: "application/xml" }));
      right.push(h("p", {}, h("a", { href: blob, download: `${doc.scenario?.task_name || "tree"}.xml` }, "BehaviorTree.CPP XML")));
    }
  }
  parts.push(h("div", { class: "grid2" }, h("section", { class: "card" }, left), h("section", { class: "card" }, right)));
  if (doc.scenario) {
    const s = doc.scenario;
    parts.push(h("section", { class: "card" }, h("h3", {}, "Learnable parameters"),
      s.parameters.length ? parametersTable(s.parameters) : h("p", { class: "muted" }, "none")),
    h("div", { class: "grid2" },
      h("section", { class: "card", id: "objectives" }, h("h3", {}, "Objectives"), objectivesView(s.objectives, s.require_success, s.limits)),
      h("section", { class: "card", id: "randomization" }, h("h3", {}, "Randomisation"), randomizationView(s.randomization))),
    h("section", { class: "card" }, h("h3", {}, "Learn"), learnForm(doc)));
  }
  fill(main, ...parts);
}

// ---- run view --------------------------------------------------------------------------------
let run = null; // the run being shown: its document with every evaluation so far

function mergeRun(doc) {
  if (!run || run.path !== doc.path) {
    run = { ...doc, all: new Map() };
  } else {
    Object.assign(run, doc, { all: run.all });
  }
  for (const e of doc.evaluations_list) run.all.set(e.id, e);
  run.frontSet = new Set(run.front);
}

function runTabs(path, tab) {
  const tabs = [["progress", "Progress"], ["front", "Pareto front"], ["watch", "Watch"], ["export", "Export"]];
  return h("nav", { class: "tabs" }, tabs.map(([k, label]) =>
    h("a", { href: `#/run/${path}::${k}`, class: k === tab ? "current" : "", id: `tab-${k}` }, label)));
}

async function showRun(path, tab) {
  const main = $("#main");
  fill(main, h("h1", {}, path), runTabs(path, tab), h("div", { id: "run-body" }, h("p", { class: "muted" }, "reading the run…")));
  run = null;
  try {
    mergeRun(await api(`/api/run?path=${q(path)}`));
  } catch (e) {
    fill($("#run-body"), h("p", { class: "error-text" }, e.message));
    return;
  }
  const views = { progress: progressView, front: frontView, watch: watchView, export: exportView };
  // a record whose scenario is absent (and cannot be recomputed) shows why, in every tab
  const chosen = Object.keys(run.absent || {}).length ? absentView : views[tab] || progressView;
  // A run the console just started has no settings until its learner has compiled the task.
  let shown = null;
  const view = () => {
    shown = run.settings ? "chosen" : "starting";
    return run.settings ? chosen() : startingView();
  };
  view.update = () => (shown === "chosen" && run.settings && chosen.update ? chosen.update() : view());
  view();
  // Live updates: the stream sends what changed; the browser reconnects by itself and says
  // which evaluation it has last (Last-Event-ID), so a reload or restart misses nothing.
  const last = Math.max(-1, ...run.all.keys());
  stream = new EventSource(`/api/run/events?path=${q(path)}&since=${last}`);
  stream.addEventListener("run", (ev) => {
    mergeRun(JSON.parse(ev.data));
    view.update();
  });
  stream.addEventListener("problem", (ev) => toast(JSON.parse(ev.data), true));
}

function startingView() {
  fill($("#run-body"), h("p", {}, h("span", { class: `badge ${run.status.state}`, id: "run-state" }, run.status.state),
    run.status.state === "failed" ? " the learner ended before it recorded anything:" : " the learner is compiling the task…"),
    run.status.log ? h("pre", { class: "diag" }, run.status.log) : null);
}

function statusLine() {
  const st = run.status.state;
  return [h("p", {}, h("span", { class: `badge ${st}`, id: "run-state" }, st),
    ` ${run.task || run.settings.task_file} · optimiser ${run.settings.optimizer} · ${run.settings.worlds} worlds × ` +
    `${run.settings.episode_s} s · seed ${run.settings.seed} · executor ${run.settings.executor}`),
  // what the record lacked and was recomputed (committed records keep no scenario.json)
  (run.notes || []).map((n) => h("pre", { class: "diag note", "data-note": "recomputed" }, n))];
}

function absentView() {
  fill($("#run-body"), statusLine(), h("section", { class: "card", id: "absent" }, h("h3", {}, "Absent from this record"),
    Object.entries(run.absent).map(([file, why]) => h("pre", { class: "diag warning", "data-absent": file }, why)),
    h("p", { class: "muted" }, `${run.recorded} evaluations are recorded; they cannot be read without the run's parameters and objectives.`)));
}
absentView.update = () => absentView();

function progressView() {
  const body = $("#run-body");
  const s = run.settings;
  const recorded = run.all.size;
  // a run with an episode budget (a raced one) is counted in episodes
  const spent = [...run.all.values()].reduce((sum, e) => sum + (e.worlds || 0), 0);
  const [done, budget, unit] = s.episodes != null ? [spent, s.episodes, "episodes"] : [recorded, s.evaluations, "evaluations"];
  const running = ["running", "starting"].includes(run.status.state);
  // a raced run's `--evaluations E` is E evaluations' worth of its worlds (E x W episodes)
  const raced = s.race != null && s.episodes != null;
  const worth = raced ? Math.floor(s.episodes / s.worlds) : s.evaluations;
  const evaluations = h("input", { name: "evaluations", value: worth, size: 7, id: "resume-evaluations" });
  const controls = h("form", { class: "inline", id: "run-controls" },
    h("label", {}, raced ? "budget (evaluations' worth)" : "budget (evaluations)", evaluations),
    h("button", { type: "button", id: "resume", disabled: running, onclick: async () => {
      try { await api("/api/run/resume", { run: run.path, evaluations: evaluations.value }); toast("resumed"); }
      catch (e) { toast(e.message, true); }
    } }, recorded ? "Resume" : "Start"),
    h("button", { type: "button", class: "secondary", id: "stop", disabled: !running, onclick: async () => {
      try { await api("/api/run/stop", { run: run.path }); toast("stopping: the learner records what is done"); }
      catch (e) { toast(e.message, true); }
    } }, "Stop"));
  const failed = [...run.all.values()].filter((e) => e.failed);
  const latest = [...run.all.values()].slice(-8).reverse();
  fill(body, statusLine(), controls,
    run.status.log ? h("pre", { class: "diag" }, run.status.log) : null,
    h("section", { class: "card" },
      h("div", { class: "progress" }, h("div", { style: `width:${Math.min(100, 100 * done / budget)}%` })),
      h("div", { class: "stats" },
        h("div", {}, h("b", { id: "recorded" }, `${done} / ${budget}`), unit),
        h("div", {}, h("b", {}, run.requirement ? `${run.feasible}` : "—"), run.requirement ? `feasible (success ≥ ${pct(run.requirement)})` : "no requirement"),
        h("div", {}, h("b", { id: "front-size" }, run.front.length), "on the front"),
        h("div", {}, h("b", {}, num(run.hypervolume)), "hypervolume"),
        h("div", {}, h("b", {}, failed.length), "failed"),
        h("div", {}, h("b", { id: "eta" }, running ? duration(run.eta_s) : "—"), "left (estimate)")),
      limitsView(run.limits),
      h("div", { class: "plot small", id: "hv-plot" })),
    h("section", { class: "card" }, h("h3", {}, "Latest evaluations"), evaluationsTable(latest)),
    failed.length ? h("section", { class: "card" }, h("h3", {}, "Failed evaluations"),
      h("ul", {}, failed.map((e) => h("li", {}, `#${e.id}: ${e.error}`)))) : null);
  Plotly.react("hv-plot", [{ y: run.hypervolume_curve, x: run.hypervolume_curve.map((_, i) => i + 1), mode: "lines",
    line: { color: "#1f6feb" }, name: "hypervolume" }], {
    margin: { t: 30, r: 20, b: 40, l: 60 }, title: { text: run.requirement ? "feasible hypervolume" : "hypervolume", font: { size: 13 } },
    xaxis: { title: { text: "evaluations" } }, yaxis: { title: { text: "hypervolume" }, rangemode: "tozero" },
  }, { displaylogo: false, responsive: true });
}

function evaluationsTable(list) {
  const names = run.objectives.map((o) => o.name);
  return h("table", {}, h("tr", {}, ["id", ...names, "success", "feasible", "failed worlds"].map((c, k) => h("th", { class: k && k <= names.length + 1 ? "num" : "" }, c))),
    list.map((e) => h("tr", {}, h("td", {}, e.id), names.map((n) => h("td", { class: "num" }, num(e.objectives[n]))),
      h("td", { class: "num" }, pct(e.success_rate)), h("td", {}, e.feasible ? "yes" : "no"),
      h("td", { title: (e.failures || []).map((f) => `world ${f.world}: ${f.status}${f.message ? ` (${f.message})` : ""}`).join("\n") },
        failureCounts(e.failures || [])))));
}

// "2 limit, 1 guard": how many of an evaluation's worlds failed, by status
function failureCounts(failures) {
  const counts = new Map();
  for (const f of failures) counts.set(f.status, (counts.get(f.status) || 0) + 1);
  return [...counts].map(([status, n]) => `${n} ${status}`).join(", ");
}

// ---- front -------------------------------------------------------------------------------------
let pair = [0, 1];
let selected = null;
const chosenForValidation = new Set(); // front ranks the operator picked to validate

function frontView() {
  const body = $("#run-body");
  const objs = run.objectives;
  const pairSelect = objs.length > 2 ? h("form", { class: "inline" },
    [0, 1].map((k) => h("label", {}, k ? "y" : "x", h("select", { onchange: (ev) => { pair[k] = +ev.target.value; drawFront(); } },
      objs.map((o, i) => h("option", { value: i, selected: pair[k] === i }, o.name)))))) : null;
  fill(body, statusLine(), pairSelect,
    h("div", { class: "grid2" },
      h("section", { class: "card" }, h("div", { class: "plot", id: "front-plot" })),
      h("section", { class: "card", id: "detail" }, h("p", { class: "muted" }, "Click a point to see its parameters, per-start success and objectives."))),
    h("section", { class: "card", id: "validation" }));
  if (objs.length < 2) pair = [0, 0];
  drawFront();
  drawValidation();
  if (selected !== null && run.all.has(selected)) showEvaluation(selected);
}
frontView.update = () => { drawFront(); drawValidation(); };

function drawFront() {
  const [i, j] = pair;
  const xo = run.objectives[i], yo = run.objectives[j];
  const evs = [...run.all.values()].filter((e) => !e.failed && e.objectives[xo.name] !== null && e.objectives[yo.name] !== null);
  const type = evs.length > 3000 ? "scattergl" : "scatter";
  const validated = (run.validations.known || {}).solutions || {};
  const units = Object.fromEntries(run.parameters.map((p) => [p.name, p.unit]));
  const groups = [
    ["not feasible", evs.filter((e) => !e.feasible), { size: 6, opacity: 0.35, color: "#8c959f" }],
    ["feasible", evs.filter((e) => e.feasible && !run.frontSet.has(e.id)), { size: 8, opacity: 0.8 }],
    ["front", evs.filter((e) => run.frontSet.has(e.id)).sort((a, b) => a.objectives[xo.name] - b.objectives[xo.name]),
      { size: 13, line: { width: 1.5, color: "#000" } }],
  ];
  const traces = groups.map(([name, list, marker], g) => ({
    type, name: `${name} (${list.length})`, mode: g === 2 ? "lines+markers" : "markers",
    x: list.map((e) => e.objectives[xo.name]), y: list.map((e) => e.objectives[yo.name]),
    customdata: list.map((e) => e.id),
    text: list.map((e) => `#${e.id} success ${pct(e.success_rate)}` + (validated[e.id] ? ` · validated ${pct(validated[e.id].success_rate)}` : "") +
      "<br>" + Object.entries(e.params).map(([k, v]) => `${k} = ${fmt(v, units[k])}`).join("<br>")),
    hovertemplate: "%{text}<br>%{x:.4g}, %{y:.4g}<extra></extra>",
    line: g === 2 ? { color: "#0d1b2a", width: 1, dash: "dot" } : undefined,
    marker: {
      ...marker,
      ...(g === 0 ? {} : { color: list.map((e) => e.success_rate), cmin: 0, cmax: 1, colorscale: "Viridis",
        showscale: g === 2, colorbar: g === 2 ? { title: { text: "success" }, tickformat: ".0%" } : undefined }),
    },
  }));
  const layout = {
    margin: { t: 30, r: 10, b: 50, l: 60 }, hovermode: "closest", legend: { orientation: "h", y: -0.18 },
    title: { text: `${run.all.size} evaluations · front ${run.front.length}`, font: { size: 13 } },
    xaxis: { title: { text: `${xo.name} (${xo.direction})` } }, yaxis: { title: { text: `${yo.name} (${yo.direction})` } },
  };
  const plot = $("#front-plot");
  if (!plot) return;
  Plotly.react(plot, traces, layout, { displaylogo: false, responsive: true });
  if (!plot.dataset.bound) {
    plot.dataset.bound = "1";
    plot.on("plotly_click", (ev) => { if (ev.points.length) showEvaluation(ev.points[0].customdata); });
  }
  plot.dataset.ready = String(evs.length);
  // when the front became clickable, for benchmarks/console_bench.py
  if (!window.__frontReadyAt) window.__frontReadyAt = performance.now();
}

async function showEvaluation(id) {
  selected = id;
  const box = $("#detail");
  if (!box) return;
  let d;
  try {
    d = await api(`/api/evaluation?run=${q(run.path)}&id=${id}`);
  } catch (e) {
    fill(box, h("p", { class: "error-text" }, e.message));
    return;
  }
  const rank = run.front.indexOf(id);
  const seed = h("input", { name: "seed", value: "1", size: 6, id: "watch-seed" });
  const start = h("select", { name: "start", id: "watch-start" }, h("option", { value: "" }, "drawn"),
    d.start_choices.known.map((s) => h("option", { value: s }, s)),
    d.start_choices.unknown.map((s) => h("option", { value: s }, `${s} (held out)`)));
  const camera = h("select", { name: "camera", id: "watch-camera" }, h("option", { value: "tool" }, "close to the tool"), h("option", { value: "overview" }, "overview"));
  fill(box, 
    h("h3", { id: "detail-title" }, `Evaluation #${d.id}`, rank >= 0 ? ` · front rank ${rank}` : "", d.feasible ? "" : " · not feasible"),
    h("table", { id: "detail-params" }, h("tr", {}, h("th", {}, "parameter"), h("th", {}, "value")),
      Object.entries(d.params).map(([k, v]) => h("tr", {}, h("td", {}, k), h("td", { class: "num" }, fmt(v, d.units[k]))))),
    h("table", {}, h("tr", {}, h("th", {}, "objective"), h("th", {}, "value")),
      Object.entries(d.objectives).map(([k, v]) => h("tr", {}, h("td", {}, k), h("td", { class: "num" }, num(v))))),
    h("p", {}, `success ${pct(d.success_rate)} of ${d.worlds} worlds`),
    h("table", { id: "per-start" }, h("tr", {}, h("th", {}, "start"), h("th", {}, "success")),
      Object.entries(d.per_start).map(([k, v]) => h("tr", {}, h("td", {}, k), h("td", { class: "num" }, `${v.successes} / ${v.worlds}`)))),
    h("h3", {}, "Watch it"),
    h("form", { class: "inline", id: "watch-form" }, h("label", {}, "world seed", seed), h("label", {}, "start", start), h("label", {}, "camera", camera),
      h("button", { type: "button", id: "watch-go", onclick: async () => {
        try {
          await api("/api/watch", { run: run.path, id, seed: seed.value, start: start.value, camera: camera.value });
          location.hash = `#/run/${run.path}::watch`;
        } catch (e) { toast(e.message, true); }
      } }, "Watch")),
    rank >= 0 ? h("p", {},
      h("label", {}, h("input", { type: "checkbox", id: "pick-validate", checked: chosenForValidation.has(rank), onchange: (ev) => {
        if (ev.target.checked) chosenForValidation.add(rank); else chosenForValidation.delete(rank);
        drawValidation();
      } }), " validate this solution"), " ",
      h("button", { type: "button", class: "secondary", id: "export-go", onclick: () => doExport(String(rank)) }, "Export as policy")) : null,
    h("div", { id: "export-result" }));
}

function drawValidation() {
  const box = $("#validation");
  if (!box) return;
  // live updates redraw this box: what the operator typed stays
  const was = (id, fallback) => ($(`#${id}`) ? $(`#${id}`).value : fallback);
  const worlds = h("input", { name: "worlds", value: was("validate-worlds", "50"), size: 5, id: "validate-worlds" });
  const set = was("validate-starts", "known");
  const starts = h("select", { name: "starts", id: "validate-starts" }, ["known", "unknown", "all"].map((s) => h("option", { value: s, selected: s === set }, s)));
  const top = h("input", { name: "top", value: was("validate-top", ""), size: 4, placeholder: "all", id: "validate-top" });
  const picked = [...chosenForValidation].filter((k) => k < run.front.length).sort((a, b) => a - b);
  const tables = Object.entries(run.validations).map(([set, v]) => v.error ? h("p", { class: "error-text" }, v.error) :
    h("div", {}, h("h3", {}, `Validated on ${set} starts (${v.worlds_per_start} fresh worlds per start)`),
      h("table", { class: "validation-table" }, h("tr", {}, ["rank", "evaluation", "success", "95 % interval", "episodes"].map((c) => h("th", {}, c))),
        Object.values(v.solutions).sort((a, b) => a.rank - b.rank).map((s) => h("tr", {},
          h("td", {}, s.rank), h("td", {}, h("a", { href: "javascript:void 0", onclick: () => showEvaluation(s.id) }, `#${s.id}`)),
          h("td", { class: "num" }, pct(s.success_rate)), h("td", { class: "num" }, `${pct(s.interval[0])} – ${pct(s.interval[1])}`),
          h("td", { class: "num" }, s.episodes))))));
  fill(box, h("h3", {}, "Validate the front on fresh worlds"),
    h("form", { class: "inline", id: "validate-form" }, h("label", {}, "worlds per start", worlds), h("label", {}, "starts", starts),
      picked.length ? h("span", { id: "validate-picked" }, `solutions ${picked.join(", ")} (ticked on the front)`) : h("label", {}, "first K solutions", top),
      h("button", { type: "button", id: "validate-go", disabled: run.validating || !run.front.length, onclick: async () => {
        try {
          const which = picked.length ? { ranks: picked.join(",") } : { top: top.value };
          await api("/api/validate", { run: run.path, worlds: worlds.value, starts: starts.value, ...which });
          toast("validation started: the table appears when it is done");
        } catch (e) { toast(e.message, true); }
      } }, run.validating ? "validating…" : "Validate")),
    run.validate_log && !run.validating ? h("pre", { class: "diag note" }, run.validate_log) : null, tables);
}

// ---- watch -------------------------------------------------------------------------------------
async function watchView() {
  const body = $("#run-body");
  fill(body, statusLine(), h("div", { id: "watches" }, h("p", { class: "muted" }, "reading…")));
  const draw = async () => {
    let list;
    try { list = (await api(`/api/watches?run=${q(run.path)}`)).watches; }
    catch (e) { toast(e.message, true); return; }
    const box = $("#watches");
    if (!box) return;
    if (!list.length) {
      fill(box, h("p", { class: "hint" }, "No watch runs yet: click a point of the Pareto front and press Watch."));
      return;
    }
    const keep = new Set([...box.querySelectorAll("[data-watch]")].filter((el) => el.dataset.state === "done").map((el) => el.dataset.watch));
    const cards = [];
    for (const w of list) {
      const old = box.querySelector(`[data-watch="${CSS.escape(w.name)}"]`);
      if (old && keep.has(w.name) && w.state === "done") { cards.push(old); continue; }
      cards.push(await watchCard(w));
    }
    fill(box, ...cards);
  };
  await draw();
  timers.push(setInterval(draw, 2000));
}
watchView.update = () => {};

async function watchCard(w) {
  const card = h("section", { class: "card", "data-watch": w.name, "data-state": w.state }, h("h3", {}, w.name, " ", h("span", { class: `badge ${w.state}` }, w.state)));
  if (w.state === "running") { card.append(h("p", { class: "muted" }, "simulating and filming the episode…")); return card; }
  if (w.state === "failed") { card.append(h("pre", { class: "diag" }, w.log || "it ended without a video")); return card; }
  const video = h("video", { controls: true, src: `/files?path=${q(w.video)}`, preload: "auto", "data-video": w.name });
  const stepText = h("p", { class: "muted" });
  const plots = h("div", { class: "plot", style: "height:560px" });
  const outcome = w.result && w.result.worlds ? w.result.worlds[0] : null;
  card.append(outcome ? h("p", {}, `outcome: ${outcome.status}`) : null,
    h("div", { class: "grid2" }, h("div", {}, video, stepText), plots));
  const series = await (await fetch(`/files?path=${q(w.series)}`)).json();
  drawSeries(plots, series);
  video.addEventListener("timeupdate", () => {
    const t = video.currentTime;
    const step = (series.steps || []).find((s) => t >= s.start_s && t < s.end_s);
    stepText.textContent = step ? `active step: ${step.label || step.skill}` : "";
    Plotly.relayout(plots, { shapes: seriesShapes(series, t) });
  });
  return card;
}

function seriesShapes(series, t) {
  const colors = ["#ddf4ff", "#fbefff", "#dafbe1", "#fff8c5", "#ffebe9", "#eef1f4"];
  const bands = (series.steps || []).map((s, k) => ({
    type: "rect", xref: "x", yref: "paper", x0: s.start_s, x1: s.end_s, y0: 0, y1: 1,
    fillcolor: colors[k % colors.length], opacity: 0.5, line: { width: 0 }, layer: "below",
  }));
  if (t !== undefined) bands.push({ type: "line", xref: "x", yref: "paper", x0: t, x1: t, y0: 0, y1: 1, line: { color: "#cf222e", width: 1.5 } });
  return bands;
}

function drawSeries(el, s) {
  const col = (rows, k) => rows.map((r) => r[k]);
  const traces = [
    { x: s.t, y: s.contact_N, name: "contact force (N)", yaxis: "y", line: { color: "#cf222e" } },
    { x: s.t, y: s.tool_height_m, name: "tool height (m)", yaxis: "y2", line: { color: "#1a7f37" } },
  ];
  ["x", "y", "z"].forEach((axis, k) => {
    traces.push({ x: s.t, y: col(s.tool, k), name: `tool ${axis}`, yaxis: "y3", line: { color: ["#1f6feb", "#8250df", "#bf8700"][k] } });
    traces.push({ x: s.t, y: col(s.reference, k), name: `reference ${axis}`, yaxis: "y3", line: { color: ["#1f6feb", "#8250df", "#bf8700"][k], dash: "dash" } });
  });
  const annotations = (s.steps || []).map((st) => ({ x: (st.start_s + st.end_s) / 2, y: 1.02, xref: "x", yref: "paper", text: st.label || st.skill, showarrow: false, font: { size: 10 } }));
  Plotly.react(el, traces, {
    margin: { t: 30, r: 10, b: 40, l: 60 }, showlegend: true,
    legend: { orientation: "h", y: -0.12, font: { size: 10 } },
    grid: { rows: 3, columns: 1, pattern: "independent" },
    xaxis: { anchor: "y3" }, yaxis: { title: { text: "contact (N)" }, domain: [0.7, 1] },
    yaxis2: { title: { text: "height (m)" }, domain: [0.37, 0.63] }, yaxis3: { title: { text: "position (m)" }, domain: [0, 0.3] },
    shapes: seriesShapes(s), annotations,
  }, { displaylogo: false, responsive: true });
}

// ---- export ------------------------------------------------------------------------------------
async function doExport(rank) {
  try {
    const r = await api("/api/export", { run: run.path, rank });
    const box = $("#export-result");
    const links = h("p", { class: "export-links" }, "Written: ",
      h("a", { href: `/files?path=${q(r.policy)}`, download: "policy.json", id: "policy-link" }, r.policy), " · ",
      h("a", { href: `/files?path=${q(r.xml)}`, download: "tree.xml" }, r.xml),
      h("br"), h("code", {}, `skilang run ${run.task || run.settings.task_file} --policy ${r.policy}`));
    if (box) fill(box, links);
    toast("exported");
    return r;
  } catch (e) {
    toast(e.message, true);
    return null;
  }
}

function exportView() {
  const body = $("#run-body");
  const chosen = run.validations.known && run.validations.known.solutions ? "chosen" : null;
  fill(body, statusLine(), h("section", { class: "card" }, h("h3", {}, "Export a front solution"),
    h("p", { class: "hint" }, "A policy file holds the parameters with units, the task's content hash and the run and evaluation it came from; " +
      "`skilang run TASK --policy FILE` runs it. The BehaviorTree.CPP XML carries the learned values."),
    run.front.length ? h("table", {}, h("tr", {}, ["rank", "evaluation", "success", ""].map((c) => h("th", {}, c))),
      run.front.map((id, rank) => h("tr", {}, h("td", {}, rank), h("td", {}, `#${id}`), h("td", { class: "num" }, pct(run.all.get(id)?.success_rate)),
        h("td", {}, h("button", { type: "button", class: "secondary", onclick: () => doExport(String(rank)) }, "Export"))))) : h("p", { class: "muted" }, "the front is empty"),
    chosen ? h("p", {}, h("button", { type: "button", onclick: () => doExport("chosen") }, "Export the validated choice")) : null,
    h("div", { id: "export-result" })));
}
exportView.update = () => {};

// ---- start -------------------------------------------------------------------------------------
// The token of the printed URL is now in the console's cookie (HttpOnly): off the address bar,
// so that it is neither in the history nor in a copied link.
if (new URLSearchParams(location.search).has("token")) {
  history.replaceState(null, "", location.pathname + location.hash);
}
window.addEventListener("hashchange", route);
route();
setInterval(refreshLists, 5000);
api("/api/tasks").then(() => { $("#served").textContent = location.host; }).catch(() => {});
