// Colours and wording shared by the map, the tables and the legend. The colours are the scheme
// `warehouse render` uses too (palette.js, generated from warehouse/palette.py).

import { PALETTE } from "./palette.js";

export const STATUS_COLOURS = PALETTE.statuses;
export const CELL_COLOURS = PALETTE.cells;

/** Publish the palette as CSS custom properties (--floor, --shelf-edge, --picking, ...) on `root`. */
export function applyPalette(root = document.documentElement) {
  for (const [name, colour] of [...Object.entries(PALETTE.cells), ...Object.entries(PALETTE.statuses)]) {
    root.style.setProperty(`--${name.replaceAll("_", "-")}`, colour);
  }
}

export const ROBOT_STATUSES = ["idle", "assigned", "picking", "delivering", "returning"];
export const ACTIVE = ["queued", "assigned", "picking", "delivering", "returning"];
export const TERMINAL = ["completed", "cancelled", "failed"];

export const STATUS_HELP = {
  idle: "no task",
  queued: "waiting for a robot",
  assigned: "robot chosen",
  picking: "going to the desk",
  delivering: "carrying the object to the goal",
  returning: "delivered, going back to its desk",
  completed: "back at its desk",
  cancelled: "cancelled by request",
  failed: "given up",
};

/** "12 s", "3 min 05 s", "2 h 10 min". */
export function duration(seconds) {
  if (!Number.isFinite(seconds) || seconds < 0) return "–";
  if (seconds < 60) return `${seconds < 10 ? seconds.toFixed(1) : Math.round(seconds)} s`;
  const minutes = Math.floor(seconds / 60);
  if (minutes < 60) return `${minutes} min ${String(Math.round(seconds % 60)).padStart(2, "0")} s`;
  return `${Math.floor(minutes / 60)} h ${String(minutes % 60).padStart(2, "0")} min`;
}

export function clock(iso) {
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? "–" : d.toLocaleTimeString([], { hour12: false });
}

export function badge(status) {
  const span = document.createElement("span");
  span.className = `badge status-${status}`;
  span.textContent = status;
  span.title = STATUS_HELP[status] || status;
  return span;
}

export function h(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "dataset") Object.assign(node.dataset, v);
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? "" : String(v));
  }
  for (const child of children.flat()) {
    if (child === null || child === undefined || child === false) continue;
    node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return node;
}
