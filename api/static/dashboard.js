// The live dashboard: pick a fleet, watch it on the map, follow and create its tasks.
//
// It reads the same API as any client: GET /fleets, /fleets/{id}, /layouts/{id}, /tasks,
// the WebSocket /fleets/{id}/stream for every tick, POST /tasks and /tasks/{id}/cancel,
// and POST /fleets/{id}/stop|start. `window.dashboard.state` holds what is shown.
//
// The stream is read as deltas (`?deltas=true`): a full tick message, then per tick only the robot
// fields that changed, applied by `applyDelta`; a delta whose `seq` does not follow the last one is
// ignored until the next full message (the service sends one after dropping messages for a slow page).
// `state.frameMs` keeps how long the last renders took (performance.now()), for the tests.

import { allTasks, ApiError, forgetKey, apiKey, get, newIdempotencyKey, openStream, post } from "./api.js";
import { FloorMap, NEAR_HUMAN, parseLayout } from "./map.js";
import { ACTIVE, ROBOT_STATUSES, STATUS_COLOURS, STATUS_HELP, TERMINAL, applyPalette, badge, clock, duration, h } from "./view.js";

const POLL_MS = 2000;
const FLEETS_POLL_MS = 5000;
const RATE_WINDOW_TICKS = 500;
const TASK_PAGE = 100;
const ROBOT_PAGE = 50;
const FRAME_SAMPLES = 300;
const RANK = { queued: 0, assigned: 1, picking: 2, delivering: 3, returning: 4, completed: 5, cancelled: 5, failed: 5 };

const $ = (id) => document.getElementById(id);

const state = {
  fleets: [],
  fleetId: null,
  fleet: null,
  layout: null,
  tick: 0,
  collisions: 0,
  robots: [],
  humans: [],
  tasks: new Map(),
  history: [],
  selectedTask: null,
  connection: "connecting",
  stream: null,
  generation: 0,
  seq: null,
  homeDesk: new Map(),
  selectedRobot: null,
  taskPage: 0,
  robotPage: 0,
  frameMs: [],
};

const floor = new FloorMap($("map"), { onSelect: selectRobot });
let renderQueued = false;
let tasksDirty = true;

// ------------------------------------------------------------------ notices
let noticeTimer = null;
function notice(text, kind = "info", sticky = false) {
  const box = $("notice");
  box.textContent = text;
  box.dataset.kind = kind;
  box.hidden = false;
  clearTimeout(noticeTimer);
  if (!sticky) noticeTimer = setTimeout(() => { box.hidden = true; }, 6000);
}

function reportError(what, err) {
  const detail = err instanceof ApiError ? err.detail : String(err);
  notice(`${what}: ${detail}`, "error");
}

// ------------------------------------------------------------------ tasks
function upsertTask(task) {
  const known = state.tasks.get(task.id);
  if (!known) {
    state.tasks.set(task.id, { ...task });
    tasksDirty = true;
    return;
  }
  // A poll may answer with an older view than the stream already gave: never go back in the
  // lifecycle, except a re-queue (which counts one more attempt) or the end of a task.
  const forward = RANK[task.status] >= RANK[known.status] || (task.attempts ?? 0) > (known.attempts ?? 0);
  if (TERMINAL.includes(known.status) && !TERMINAL.includes(task.status)) return;
  if (forward || TERMINAL.includes(task.status)) {
    Object.assign(known, task);
    tasksDirty = true;
  }
}

function applyChange(change) {
  const task = state.tasks.get(change.task_id);
  if (!task) {
    fetchTask(change.task_id);
    return;
  }
  if (TERMINAL.includes(task.status)) return;
  task.status = change.status;
  if (change.status === "queued") task.robot_index = null;
  else if (change.robot_index !== null && change.robot_index !== undefined) task.robot_index = change.robot_index;
  if (TERMINAL.includes(change.status)) task.finished_at = new Date().toISOString();
  tasksDirty = true;
  if (state.selectedTask === change.task_id) scheduleTimeline();
}

const fetching = new Set();
async function fetchTask(id) {
  if (fetching.has(id)) return;
  fetching.add(id);
  try {
    const task = await get(`tasks/${id}`);
    if (task.fleet_id === state.fleetId) {
      upsertTask(task);
      scheduleRender();
    }
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 404)) console.warn("task", id, err);
  } finally {
    fetching.delete(id);
  }
}

async function loadTasks(generation) {
  const since = new Date(Date.now() - 15 * 60 * 1000).toISOString();
  const [active, recent] = await Promise.all([
    allTasks({ fleet_id: state.fleetId, status: ACTIVE.join(","), limit: 500 }),
    allTasks({ fleet_id: state.fleetId, created_after: since, limit: 500 }),
  ]);
  if (generation !== state.generation) return;
  for (const task of [...recent, ...active]) upsertTask(task);
  scheduleRender();
}

/** Tasks created by other clients, and active tasks that ended without a tick saying so (cancelled elsewhere). */
async function pollTasks(generation) {
  let newest = null;
  for (const task of state.tasks.values()) if (!newest || task.created_at > newest) newest = task.created_at;
  const since = newest ?? new Date(Date.now() - 15 * 60 * 1000).toISOString();
  const [fresh, active] = await Promise.all([
    allTasks({ fleet_id: state.fleetId, created_after: since, limit: 500 }, 2),
    allTasks({ fleet_id: state.fleetId, status: ACTIVE.join(","), limit: 500 }),
  ]);
  if (generation !== state.generation) return;
  for (const task of [...fresh, ...active]) upsertTask(task);
  const stillActive = new Set(active.map((t) => t.id));
  for (const task of state.tasks.values()) {
    if (ACTIVE.includes(task.status) && !stillActive.has(task.id)) fetchTask(task.id);
  }
}

// ------------------------------------------------------------------ robots
function robotView(robot) {
  const task = robot.task_id != null ? state.tasks.get(robot.task_id) : null;
  if (robot.task_id != null && !task) fetchTask(robot.task_id);
  let status = robot.status;
  if (!status) status = task && ROBOT_STATUSES.includes(task.status) ? task.status : "idle";
  const lay = state.layout;
  let target = null;
  if (lay && task) {
    if (status === "assigned" || status === "picking") target = lay.desks[task.desk];
    else if (status === "delivering") target = lay.goals[task.goal];
  }
  if (lay && status === "returning") {
    const home = state.homeDesk.get(robot.index) ?? robot.index % lay.desks.length;
    target = lay.desks[home];
  }
  return {
    index: robot.index, cell: robot.cell, status, taskId: robot.task_id ?? null, target: target ?? null, route: robot.route,
    carrying: status === "delivering", waits: robot.waits ?? 0, deliveries: robot.deliveries ?? 0,
    collisions: robot.collisions ?? 0, nearHuman: robot.near_human === true,
  };
}

/**
 * Apply a delta's robot changes to `robots` (the entries of the last full message), in place: each
 * change names its robot's `index` and carries the fields that changed; `route_drop: k` means the
 * route lost its first k cells, `removed` lists fields the entry no longer has.
 */
export function applyDelta(robots, changes) {
  for (const change of changes) {
    const entry = robots[change.index];
    if (!entry) continue;
    for (const [key, value] of Object.entries(change)) {
      if (key === "route_drop") entry.route = (entry.route ?? []).slice(value);
      else if (key === "removed") for (const gone of value) delete entry[gone];
      else entry[key] = value;
    }
  }
}

// ------------------------------------------------------------------ the stream
function onMessage(msg) {
  if (msg.type === "snapshot") {
    applyFleetDetail(msg.fleet);
  } else if (msg.type === "tick") {
    if (msg.full === false) {
      if (state.seq === null || msg.seq !== state.seq + 1) return; // a gap: wait for the next full message
      applyDelta(state.robots, msg.robots);
      if (msg.humans) state.humans = msg.humans;
    } else {
      // A full message of the live fleet always counts (deltas build on it); one read from the database only if newer.
      if (msg.seq === undefined && msg.tick < state.tick) return;
      state.robots = msg.robots;
      state.humans = msg.humans;
    }
    state.seq = msg.seq ?? null;
    state.tick = msg.tick;
    state.collisions = msg.collisions;
    for (const change of msg.tasks) applyChange(change);
  } else if (msg.type === "error") {
    notice(`stream: ${msg.detail}`, "error", true);
    return;
  }
  const deliveries = state.robots.reduce((sum, r) => sum + (r.deliveries ?? 0), 0);
  const last = state.history[state.history.length - 1];
  if (!last || last.tick !== state.tick) state.history.push({ tick: state.tick, deliveries });
  while (state.history.length > 2 && state.tick - state.history[1].tick >= RATE_WINDOW_TICKS) state.history.shift();
  scheduleRender();
}

function applyFleetDetail(fleet) {
  state.fleet = fleet;
  state.homeDesk = new Map(fleet.robots.map((r) => [r.index, r.home_desk]));
  if (fleet.tick >= state.tick) {
    state.tick = fleet.tick;
    state.robots = fleet.robots.map((r) => ({ ...r, cell: [...r.cell] }));
    state.humans = fleet.humans.map((c) => [...c]);
    state.collisions = fleet.collisions;
  }
  renderFleetHeader();
}

function setConnection(value) {
  state.connection = value;
  const el = $("connection");
  el.dataset.state = value;
  const words = { connecting: "connecting…", live: "live", reconnecting: "reconnecting…", gone: "fleet gone", none: "no fleet" };
  el.textContent = words[value] || value;
}

// ------------------------------------------------------------------ the empty page's hint
// A small layout with two robot and two human start cells (the same example the API documents).
const HINT_LAYOUT = { name: "small", text: "D..D.\nR...R\n.#.#.\n.G.G.\nH...H" };

/** A curl command line for POST `path` with the JSON `body`, copy-pastable into a shell. */
function curlPost(path, body) {
  const url = new URL(path, document.baseURI).href;
  const key = apiKey() ? ` -H "X-API-Key: $WAREHOUSE_API_KEY"` : "";
  const json = JSON.stringify(body).replaceAll("'", "'\\''");
  return `curl -sS -X POST ${url} -H 'Content-Type: application/json'${key} -d '${json}'`;
}

/**
 * The steps of the empty page's hint: store a layout unless one is stored already, then start a
 * baseline fleet on it. Each step is a <li> with the command in <pre><code data-command>.
 */
async function renderHint() {
  let layouts = [];
  try {
    layouts = await get("layouts");
  } catch (err) {
    console.warn("layouts", err);
  }
  const fits = layouts.find((l) => l.n_robot_starts >= 1 && l.n_desks >= 1 && l.n_goals >= 1);
  const steps = [];
  let [layoutId, robots, humans] = [1, 2, 1];
  if (fits) {
    [layoutId, robots, humans] = [fits.id, Math.min(2, fits.n_robot_starts), Math.min(1, fits.n_human_starts)];
  } else {
    steps.push(["Store a layout (on a fresh database it gets id 1; otherwise use the id it answers with):",
      curlPost("layouts", HINT_LAYOUT)]);
  }
  steps.push([fits ? `Start a fleet on the stored layout #${layoutId} (${fits.name}):` : "Start a fleet on it:",
    curlPost("fleets", { planner: "baseline", layout_id: layoutId, robots, humans })]);
  $("hint-steps").replaceChildren(
    ...steps.map(([what, command]) => h("li", {}, what, h("pre", {}, h("code", { "data-command": "" }, command)))),
  );
}

// ------------------------------------------------------------------ choosing a fleet
async function loadFleets() {
  state.fleets = await get("fleets");
  const select = $("fleet-select");
  const chosen = state.fleetId;
  select.replaceChildren(
    ...state.fleets
      .slice()
      .reverse()
      .map((f) => h("option", { value: f.id, selected: f.id === chosen }, `#${f.id} · ${f.planner} · ${f.n_robots} robots · ${f.status}`)),
  );
  const empty = state.fleets.length === 0;
  if (empty && $("no-fleet").hidden) await renderHint();
  $("no-fleet").hidden = !empty;
  $("fleet-area").hidden = empty;
  if (empty) setConnection("none");
  return state.fleets;
}

function preferredFleet() {
  const fromHash = Number(new URLSearchParams(location.hash.slice(1)).get("fleet"));
  if (state.fleets.some((f) => f.id === fromHash)) return fromHash;
  const running = state.fleets.filter((f) => f.status === "running");
  const pool = running.length ? running : state.fleets;
  return pool.length ? pool[pool.length - 1].id : null;
}

async function selectFleet(id) {
  if (state.stream) state.stream.close();
  state.generation += 1;
  const generation = state.generation;
  Object.assign(state, {
    fleetId: id, fleet: null, layout: null, tick: 0, collisions: 0, robots: [], humans: [], history: [], selectedTask: null,
    seq: null, selectedRobot: null, taskPage: 0, robotPage: 0,
  });
  state.tasks = new Map();
  tasksDirty = true;
  $("timeline").hidden = true;
  history.replaceState(null, "", `#fleet=${id}`);
  $("fleet-select").value = String(id);
  const fleet = await get(`fleets/${id}`);
  const layoutRow = await get(`layouts/${fleet.layout_id}`);
  if (generation !== state.generation) return;
  state.layout = parseLayout(layoutRow.text);
  state.layoutName = layoutRow.name;
  floor.setLayout(state.layout);
  fillTaskForm();
  applyFleetDetail(fleet);
  state.stream = openStream(id, { onMessage, onState: setConnection, deltas: true });
  scheduleRender();
  await loadTasks(generation);
}

function fillTaskForm() {
  const lay = state.layout;
  const options = (cells, letter) =>
    cells.map((cell, i) => h("option", { value: i, title: `row ${cell[0]}, column ${cell[1]}` }, `${letter}${i}`));
  $("task-desk").replaceChildren(...options(lay.desks, "D"));
  $("task-goal").replaceChildren(...options(lay.goals, "G"));
}

// ------------------------------------------------------------------ rendering
function scheduleRender() {
  if (renderQueued) return;
  renderQueued = true;
  requestAnimationFrame(() => {
    renderQueued = false;
    render();
  });
}

const TABLES_MS = 500;
let lastTables = -Infinity;
let tablesNow = false;
let tablesTimer = null;
/** Render again once TABLES_MS have passed, so that the tables catch up even when no tick comes. */
function scheduleTables() {
  if (tablesTimer) return;
  tablesTimer = setTimeout(() => { tablesTimer = null; scheduleRender(); }, TABLES_MS);
}

function render() {
  const started = performance.now();
  const robots = state.robots.map(robotView);
  floor.update(state.tick, robots, state.humans);
  $("tick").textContent = state.tick.toLocaleString("en");
  renderCounters(robots);
  renderRobotInfo(robots);
  // The tables are rebuilt at most every TABLES_MS (a page of rows is more work than the rest of a tick's frame).
  if (started - lastTables >= TABLES_MS || tablesNow) {
    lastTables = started;
    tablesNow = false;
    renderRobots(robots);
    if (tasksDirty) renderTasks();
  } else if (tasksDirty || robots.length) {
    scheduleTables();
  }
  state.frameMs.push(performance.now() - started);
  if (state.frameMs.length > FRAME_SAMPLES) state.frameMs.shift();
}

/** A pager: "‹ page i of n ›" buttons into `box`; `onPage(page)` on a click. Hidden when one page holds all. */
function pager(box, page, pages, onPage) {
  box.hidden = pages <= 1;
  if (pages <= 1) return;
  const button = (label, to, title) =>
    h("button", { type: "button", class: "small", disabled: to < 0 || to >= pages, title, "data-page": to, onclick: () => onPage(to) }, label);
  box.replaceChildren(button("‹", page - 1, "previous page"), h("span", { class: "muted tiny" }, ` page ${page + 1} of ${pages} `),
    button("›", page + 1, "next page"));
}

function selectRobot(index) {
  state.selectedRobot = index;
  const robot = index === null ? null : state.robots[index];
  if (robot && robot.task_id != null) selectTask(robot.task_id);
  scheduleRender();
}

function renderRobotInfo(robots) {
  const box = $("robot-info");
  const robot = state.selectedRobot === null ? null : robots[state.selectedRobot];
  box.hidden = !robot;
  if (!robot) return;
  const task = robot.taskId != null ? state.tasks.get(robot.taskId) : null;
  const route = robot.route ?? [];
  box.dataset.robot = robot.index;
  box.replaceChildren(
    h("strong", {}, `R${robot.index}`), " ", badge(robot.status),
    robot.nearHuman ? h("span", { class: "near-human-tag" }, " near a human") : null,
    ` · cell (${robot.cell[0]}, ${robot.cell[1]})`,
    task ? ` · task #${task.id}: D${task.desk} → G${task.goal}` : robot.taskId != null ? ` · task #${robot.taskId}` : " · no task",
    ` · route: ${route.length} cells${route.length ? ` to (${route[route.length - 1][0]}, ${route[route.length - 1][1]})` : ""}`,
  );
}

function renderFleetHeader() {
  const f = state.fleet;
  if (!f) return;
  const status = $("fleet-status");
  status.textContent = f.status;
  status.dataset.status = f.status;
  $("planner").textContent = f.planner === "qtable" ? `planner: Q-table (policy ${f.policy_id})` : `planner: ${f.planner}`;
  $("planner").title = {
    qtable: "PIBT (priority inheritance with backtracking), each robot's preferences from its trained Q-table",
    pibt: "plain PIBT, shortest-distance preferences",
    gpibt: "guided PIBT: distances that grow with head-on traffic and queues",
    wppl: "windowed guided PIBT: plans a few ticks ahead, repaired by large neighbourhood search (LNS)",
    baseline: "prioritised space-time A* with a reservation table, behind the safety layer",
  }[f.planner] ?? f.planner;
  $("rate").textContent = f.tick_rate_hz > 0 ? `${f.tick_rate_hz} ticks/s` : "as fast as possible";
  $("layout-name").textContent = `${state.layoutName ?? "layout"} · ${state.layout ? `${state.layout.width}×${state.layout.height}` : ""}`;
  $("stop-btn").disabled = f.status !== "running";
  $("start-btn").disabled = f.status === "running";
  if (f.error) notice(`fleet ${f.id}: ${f.error}`, "error", true);
  renderRouteFigures(f.route);
}

/** The fleet's route metrics (GET /fleets/{id} `route`; null while no process of the service runs it). */
function renderRouteFigures(route) {
  const fmt = (v, digits = 1) => (v === null || v === undefined ? "–" : Number(v).toFixed(digits));
  const set = (id, text) => { $(id).textContent = text; };
  set("r-since", route ? `${route.ticks.toLocaleString("en")} ticks, ${route.deliveries} deliveries` : "not running here");
  set("r-path", fmt(route?.path_length_mean));
  set("r-turns", fmt(route?.turns_per_delivery));
  set("r-human-mean", fmt(route?.human_distance_mean));
  set("r-human-min", fmt(route?.human_distance_min));
  set("r-near-label", route ? `robot-ticks within ${route.min_dist} of a human` : "robot-ticks near a human");
  set("r-near-ticks", route ? route.ticks_near_humans.toLocaleString("en") : "–");
  set("r-near-now", route ? String(route.robots_near_humans) : "–");
  set("r-shelves", fmt(route?.obstacle_distance_mean));
}

function renderCounters(robots) {
  const first = state.history[0];
  const last = state.history[state.history.length - 1];
  const span = first && last ? last.tick - first.tick : 0;
  const rate = span >= 20 ? ((last.deliveries - first.deliveries) / span) * 100 : null;
  const counts = { queued: 0, inFlight: 0 };
  for (const t of state.tasks.values()) {
    if (t.status === "queued") counts.queued += 1;
    else if (ACTIVE.includes(t.status)) counts.inFlight += 1;
  }
  const totals = {
    deliveries: robots.reduce((s, r) => s + r.deliveries, 0),
    waits: robots.reduce((s, r) => s + r.waits, 0),
  };
  const set = (id, value, title) => {
    const el = $(id);
    el.textContent = value;
    if (title) el.title = title;
  };
  set("c-rate", rate === null ? "–" : rate.toFixed(1), span ? `over the last ${span} ticks` : "");
  $("c-rate-span").textContent = span >= 20 ? `last ${span} ticks` : "measuring…";
  set("c-deliveries", totals.deliveries);
  set("c-waits", totals.waits);
  set("c-collisions", state.collisions);
  $("c-collisions").closest(".counter").classList.toggle("alarm", state.collisions > 0);
  set("c-queue", counts.queued);
  set("c-flight", counts.inFlight);
}

function renderRobots(robots) {
  const pages = Math.max(1, Math.ceil(robots.length / ROBOT_PAGE));
  state.robotPage = Math.min(state.robotPage, pages - 1);
  pager($("robots-pager"), state.robotPage, pages, (page) => { state.robotPage = page; tablesNow = true; scheduleRender(); });
  const shown = robots.slice(state.robotPage * ROBOT_PAGE, (state.robotPage + 1) * ROBOT_PAGE);
  syncRows($("robots-body"), shown, (r) => `${r.index}|${r.status}|${r.taskId}|${r.deliveries}|${r.waits}`, (r) =>
    h("tr", { dataset: { robot: r.index, status: r.status } },
      h("td", {}, h("span", { class: "dot", style: `background:${STATUS_COLOURS[r.status]}` }), `R${r.index}`),
      h("td", {}, badge(r.status)),
      h("td", {}, r.taskId != null ? `#${r.taskId}` : "–"),
      h("td", { class: "num" }, r.deliveries),
      h("td", { class: "num" }, r.waits)));
}

/**
 * Make `tbody`'s rows show `items`, in order, rebuilding (with `build`) only the rows whose item's
 * `keyOf` changed: a page of rows costs a few replaced rows a frame, not a new table.
 */
function syncRows(tbody, items, keyOf, build) {
  const rows = tbody.children;
  items.forEach((item, i) => {
    const key = keyOf(item);
    const row = rows[i];
    if (row && row.dataset.key === key) return;
    const fresh = build(item);
    fresh.dataset.key = key;
    if (row) tbody.replaceChild(fresh, row);
    else tbody.appendChild(fresh);
  });
  while (rows.length > items.length) tbody.lastElementChild.remove();
}

function taskAge(task, now) {
  const created = Date.parse(task.created_at);
  if (TERMINAL.includes(task.status)) {
    const end = task.finished_at ? Date.parse(task.finished_at) : Date.parse(task.updated_at);
    return { text: duration((end - created) / 1000), title: `took ${duration((end - created) / 1000)}` };
  }
  return { text: duration((now - created) / 1000), title: `waiting since ${clock(task.created_at)}` };
}

function renderTasks() {
  tasksDirty = false;
  const hideFinished = $("hide-finished").checked;
  const now = Date.now();
  const all = [...state.tasks.values()].sort((a, b) => b.id - a.id);
  const listed = all.filter((t) => !(hideFinished && TERMINAL.includes(t.status)));
  const pages = Math.max(1, Math.ceil(listed.length / TASK_PAGE));
  state.taskPage = Math.min(state.taskPage, pages - 1);
  pager($("tasks-pager"), state.taskPage, pages, (page) => { state.taskPage = page; tasksDirty = true; tablesNow = true; scheduleRender(); });
  const shown = listed.slice(state.taskPage * TASK_PAGE, (state.taskPage + 1) * TASK_PAGE);
  syncRows($("tasks-body"), shown, (t) => `${t.id}|${t.status}|${t.robot_index}|${t.priority}|${t.id === state.selectedTask}`, (t) => {
    const age = taskAge(t, now);
    const cancel = ACTIVE.includes(t.status)
      ? h("button", { class: "small cancel", type: "button", "data-cancel": t.id, onclick: (e) => { e.stopPropagation(); cancelTask(t.id); } }, "Cancel")
      : null;
    return h("tr", {
      dataset: { taskId: t.id, status: t.status }, class: t.id === state.selectedTask ? "selected" : null,
      onclick: () => selectTask(t.id), title: "show its timeline",
    },
    h("td", { class: "num" }, `#${t.id}`),
    h("td", {}, badge(t.status)),
    h("td", {}, t.robot_index != null ? `R${t.robot_index}` : "–"),
    h("td", {}, `D${t.desk} → G${t.goal}`),
    h("td", { class: "num" }, t.priority),
    h("td", { class: "num age", title: age.title }, age.text),
    h("td", { class: "act" }, cancel));
  });
  $("tasks-empty").hidden = shown.length > 0;
  const more = all.length > shown.length ? `, ${shown.length} shown (${TASK_PAGE} a page)` : "";
  $("tasks-count").textContent = `${all.length} tasks: every active one, and the finished ones of the last 15 min${more}`;
}

function refreshAges() {
  const now = Date.now();
  for (const row of $("tasks-body").children) {
    const task = state.tasks.get(Number(row.dataset.taskId));
    if (!task) continue;
    const cell = row.querySelector(".age");
    const age = taskAge(task, now);
    cell.textContent = age.text;
    cell.title = age.title;
  }
}

// ------------------------------------------------------------------ timeline
let timelineTimer = null;
function scheduleTimeline() {
  clearTimeout(timelineTimer);
  timelineTimer = setTimeout(() => state.selectedTask && showTimeline(state.selectedTask), 150);
}

function selectTask(id) {
  state.selectedTask = id;
  tasksDirty = true;
  tablesNow = true;
  scheduleRender();
  showTimeline(id);
}

async function showTimeline(id) {
  let task;
  try {
    task = await get(`tasks/${id}`);
  } catch (err) {
    reportError(`task ${id}`, err);
    return;
  }
  if (state.selectedTask !== id) return;
  upsertTask(task);
  const panel = $("timeline");
  panel.hidden = false;
  panel.dataset.taskId = id;
  $("timeline-title").replaceChildren(`Task #${task.id} `, badge(task.status));
  $("timeline-sub").textContent =
    `desk D${task.desk} → goal G${task.goal} · priority ${task.priority} · attempts ${task.attempts}/${task.max_attempts}` +
    (task.error ? ` · ${task.error}` : "");
  const first = task.events.length ? Date.parse(task.events[0].at) : 0;
  $("timeline-list").replaceChildren(
    ...task.events.map((e) =>
      h("li", { dataset: { status: e.status } },
        h("span", { class: "mark", style: `background:${STATUS_COLOURS[e.status]}` }),
        h("div", {},
          h("div", { class: "line1" }, badge(e.status), h("span", { class: "muted" }, ` tick ${e.tick}`),
            e.robot_index != null ? h("span", { class: "muted" }, ` · robot R${e.robot_index}`) : null),
          h("div", { class: "line2 muted" }, `${clock(e.at)} (+${duration((Date.parse(e.at) - first) / 1000)})`,
            e.note ? ` · ${e.note}` : ""))),
    ),
  );
}

// ------------------------------------------------------------------ actions
async function createTask(event) {
  event.preventDefault();
  if (state.fleetId === null) return;
  const button = $("task-submit");
  button.disabled = true;
  const body = {
    fleet_id: state.fleetId,
    desk: Number($("task-desk").value),
    goal: Number($("task-goal").value),
    priority: Number($("task-priority").value || 0),
  };
  try {
    const task = await post("tasks", body, { "Idempotency-Key": newIdempotencyKey() });
    upsertTask(task);
    $("form-result").textContent = `Task #${task.id} queued: D${task.desk} → G${task.goal}.`;
    $("form-result").dataset.kind = "ok";
    scheduleRender();
  } catch (err) {
    $("form-result").textContent = err instanceof ApiError ? err.detail : String(err);
    $("form-result").dataset.kind = "error";
  } finally {
    button.disabled = false;
  }
}

async function cancelTask(id) {
  try {
    const task = await post(`tasks/${id}/cancel`);
    upsertTask(task);
    notice(`task #${id} cancelled`);
  } catch (err) {
    reportError(`cancel task #${id}`, err);
    fetchTask(id);
  }
  scheduleRender();
  if (state.selectedTask === id) scheduleTimeline();
}

async function fleetAction(action) {
  const id = state.fleetId;
  if (id === null) return;
  try {
    await post(`fleets/${id}/${action}`);
    notice(`fleet #${id}: ${action === "stop" ? "stopped" : "started"}`);
  } catch (err) {
    // A service without fleet controls answers 404 (no such route) or 405; an unknown fleet's 404 names fleet_id.
    const missingRoute = err instanceof ApiError && (err.status === 405 || (err.status === 404 && !err.field));
    if (missingRoute) notice(`This service cannot ${action} fleets (POST /fleets/${id}/${action} answered ${err.status}).`, "warn");
    else reportError(`${action} fleet #${id}`, err);
  }
  await refreshFleet(state.generation).catch(() => {});
  await loadFleets().catch(() => {});
}

async function refreshFleet(generation) {
  if (state.fleetId === null) return;
  const fleet = await get(`fleets/${state.fleetId}`);
  if (generation !== state.generation) return;
  state.fleet = fleet;
  renderFleetHeader();
}

// ------------------------------------------------------------------ start-up
function legend() {
  const item = (cls, label, colour) =>
    h("span", { class: "item" }, h("span", { class: `swatch ${cls}`, style: colour ? `background:${colour}` : null }), label);
  $("legend").replaceChildren(
    item("shelf", "shelf"), item("desk", "desk Dn"), item("goal", "goal Gn"), item("human", "human"),
    ...ROBOT_STATUSES.map((s) => item("robot", `robot: ${s}`, STATUS_COLOURS[s])),
    h("span", { class: "item" }, h("span", { class: "swatch route" }), "robot's planned route"),
    h("span", { class: "item" }, h("span", { class: "swatch target" }), "its destination"),
    item("robot near-human", "robot near a human", NEAR_HUMAN),
  );
  for (const el of $("legend").querySelectorAll(".item")) {
    const status = el.textContent.replace("robot: ", "");
    if (STATUS_HELP[status]) el.title = STATUS_HELP[status];
  }
}

async function start() {
  applyPalette();
  legend();
  $("task-form").addEventListener("submit", createTask);
  $("stop-btn").addEventListener("click", () => fleetAction("stop"));
  $("start-btn").addEventListener("click", () => fleetAction("start"));
  $("fleet-select").addEventListener("change", (e) => selectFleet(Number(e.target.value)).catch((err) => reportError("fleet", err)));
  $("hide-finished").addEventListener("change", () => { tasksDirty = true; tablesNow = true; scheduleRender(); });
  $("timeline-close").addEventListener("click", () => { state.selectedTask = null; $("timeline").hidden = true; tasksDirty = true; scheduleRender(); });
  $("forget-key").addEventListener("click", () => { forgetKey(); location.reload(); });
  setConnection("connecting");
  try {
    await loadFleets();
  } catch (err) {
    reportError("fleets", err);
    return;
  }
  $("forget-key").hidden = !apiKey();
  const first = preferredFleet();
  if (first !== null) await selectFleet(first).catch((err) => reportError("fleet", err));
  setInterval(() => {
    const generation = state.generation;
    if (state.fleetId === null) return;
    refreshFleet(generation).catch(() => {});
    pollTasks(generation).then(scheduleRender).catch(() => {});
  }, POLL_MS);
  setInterval(async () => {
    await loadFleets().catch(() => {});
    // A first fleet appeared, or the one shown was deleted: show another.
    const shown = state.fleetId !== null && state.fleets.some((f) => f.id === state.fleetId);
    if (!shown && state.fleets.length) await selectFleet(preferredFleet()).catch(() => {});
  }, FLEETS_POLL_MS);
  setInterval(refreshAges, 1000);
}

window.dashboard = { state, selectFleet, render, floor, applyDelta, NEAR_HUMAN };
start();
