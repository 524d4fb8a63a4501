// The warehouse floor in SVG: shelves, desks and goals with their numbers, humans, and robots
// numbered and coloured by the status of their task, each with its planned route (the cells the
// fleet's planner will take it through) as a dashed line, and a ring on where it is going.
//
// What is drawn is also readable by a test or a script: every robot is a <g class="robot">
// with data-index, data-row, data-col and data-status; each route a <polyline class="route">
// with data-robot and data-cells (JSON [[row, col], ...]); the <svg> carries data-tick.

import { CELL_COLOURS, STATUS_COLOURS } from "./view.js";

const SVG = "http://www.w3.org/2000/svg";
const C = 32; // one cell in SVG units

function el(name, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  if (parent) parent.appendChild(node);
  return node;
}

/** The cells of a layout text: rows of characters, desks and goals in reading order. */
export function parseLayout(text) {
  const rows = text.split("\n").filter((line) => line.length > 0);
  const height = rows.length;
  const width = Math.max(...rows.map((r) => r.length));
  const desks = [];
  const goals = [];
  const shelves = [];
  rows.forEach((row, r) => {
    [...row].forEach((ch, c) => {
      if (ch === "D") desks.push([r, c]);
      else if (ch === "G") goals.push([r, c]);
      else if (ch === "#") shelves.push([r, c]);
    });
  });
  return { rows, height, width, desks, goals, shelves };
}

const centre = ([r, c]) => [c * C + C / 2, r * C + C / 2];

/**
 * The cells of `route` (a robot's planned route, [[row, col], ...] from the fleet's stream) that
 * can be drawn from `cell`: each a 4-connected step onto the floor of `layout`. Waits and the
 * robot's own cell are skipped; the route is cut at the first entry that is malformed, off the
 * floor, on a shelf or not next to the cell before it, so a line never cuts across the floor.
 * A missing or empty route gives [] (nothing is drawn).
 */
export function routeCells(cell, route, layout) {
  if (!Array.isArray(route) || !Array.isArray(cell)) return [];
  const out = [];
  let [pr, pc] = cell;
  for (const step of route) {
    if (!Array.isArray(step) || step.length !== 2) break;
    const [r, c] = step;
    if (!Number.isInteger(r) || !Number.isInteger(c) || r < 0 || c < 0 || r >= layout.height || c >= layout.width) break;
    if (r === pr && c === pc) continue;
    if (Math.abs(r - pr) + Math.abs(c - pc) !== 1 || layout.rows[r][c] === "#") break;
    out.push([r, c]);
    [pr, pc] = [r, c];
  }
  return out;
}

export class FloorMap {
  constructor(svg) {
    this.svg = svg;
    this.layout = null;
    this.robotNodes = new Map();
    this.humanNodes = [];
  }

  /** Draw the static floor of `layout` (from parseLayout) and forget the robots and humans drawn before. */
  setLayout(layout) {
    this.layout = layout;
    const svg = this.svg;
    svg.replaceChildren();
    svg.setAttribute("viewBox", `0 0 ${layout.width * C} ${layout.height * C}`);
    svg.dataset.width = layout.width;
    svg.dataset.height = layout.height;

    const defs = el("defs", {}, svg);
    const grid = el("pattern", { id: "floor-grid", width: C, height: C, patternUnits: "userSpaceOnUse" }, defs);
    el("rect", { width: C, height: C, fill: CELL_COLOURS.floor }, grid);
    el("path", { d: `M ${C} 0 L 0 0 0 ${C}`, fill: "none", stroke: CELL_COLOURS.grid, "stroke-width": 1 }, grid);
    el("rect", { x: 0, y: 0, width: layout.width * C, height: layout.height * C, fill: "url(#floor-grid)", class: "floor" }, svg);

    const statics = el("g", { class: "statics" }, svg);
    // Shelves: each horizontal run of '#' as one block, as racks look from above.
    layout.rows.forEach((row, r) => {
      let c = 0;
      while (c < row.length) {
        if (row[c] !== "#") {
          c += 1;
          continue;
        }
        const start = c;
        while (c < row.length && row[c] === "#") c += 1;
        el("rect", {
          class: "shelf", x: start * C + 2, y: r * C + 3, width: (c - start) * C - 4, height: C - 6, rx: 3,
        }, statics);
        for (let k = start + 1; k < c; k += 1) {
          el("line", { class: "shelf-slot", x1: k * C, y1: r * C + 6, x2: k * C, y2: r * C + C - 6 }, statics);
        }
      }
    });
    const station = (cells, kind, letter) => {
      cells.forEach((cell, i) => {
        const [x, y] = centre(cell);
        const g = el("g", { class: kind, "data-number": i }, statics);
        el("rect", { x: x - C / 2 + 2, y: y - C / 2 + 2, width: C - 4, height: C - 4, rx: 5 }, g);
        const t = el("text", { x, y: y + 1 }, g);
        t.textContent = `${letter}${i}`;
      });
    };
    station(layout.desks, "desk", "D");
    station(layout.goals, "goal", "G");

    this.routes = el("g", { class: "routes" }, svg);
    this.humansLayer = el("g", { class: "humans" }, svg);
    this.robotsLayer = el("g", { class: "robots" }, svg);
    this.robotNodes.clear();
    this.humanNodes = [];
  }

  /**
   * Move the robots and humans.
   * robots: [{index, cell: [r, c], status, target: [r, c] | null, route: [[r, c], ...] | undefined, carrying,
   *   nearHuman}] (nearHuman: a human closer than MinDist, drawn with the class "near-human").
   */
  update(tick, robots, humans) {
    if (!this.layout) return;
    this.svg.dataset.tick = tick;
    this._humans(humans);
    this._robots(robots);
  }

  _humans(humans) {
    while (this.humanNodes.length < humans.length) {
      const g = el("g", { class: "human" }, this.humansLayer);
      el("circle", { r: C * 0.3, class: "body" }, g);
      el("circle", { r: C * 0.11, cy: -C * 0.04, class: "head" }, g);
      this.humanNodes.push(g);
    }
    this.humanNodes.forEach((g, i) => {
      if (i >= humans.length) {
        g.style.display = "none";
        return;
      }
      g.style.display = "";
      const [x, y] = centre(humans[i]);
      g.style.transform = `translate(${x}px, ${y}px)`;
      g.dataset.row = humans[i][0];
      g.dataset.col = humans[i][1];
    });
  }

  _robots(robots) {
    this.routes.replaceChildren();
    const seen = new Set();
    for (const robot of robots) {
      seen.add(robot.index);
      let node = this.robotNodes.get(robot.index);
      if (!node) {
        node = el("g", { class: "robot", "data-index": robot.index }, this.robotsLayer);
        el("circle", { r: C * 0.42, class: "disc" }, node);
        el("rect", { class: "cargo", x: C * 0.16, y: -C * 0.5, width: C * 0.3, height: C * 0.3, rx: 2 }, node);
        const label = el("text", { y: 1 }, node);
        label.textContent = String(robot.index);
        el("title", {}, node);
        this.robotNodes.set(robot.index, node);
      }
      const colour = STATUS_COLOURS[robot.status] || STATUS_COLOURS.idle;
      const [x, y] = centre(robot.cell);
      node.style.transform = `translate(${x}px, ${y}px)`;
      node.querySelector(".disc").setAttribute("fill", colour);
      node.classList.toggle("carrying", Boolean(robot.carrying));
      node.classList.toggle("near-human", Boolean(robot.nearHuman));
      node.dataset.nearHuman = robot.nearHuman ? "true" : "false";
      node.dataset.row = robot.cell[0];
      node.dataset.col = robot.cell[1];
      node.dataset.status = robot.status;
      node.querySelector("title").textContent =
        `robot ${robot.index}: ${robot.status}${robot.taskId != null ? `, task ${robot.taskId}` : ""}` +
        (robot.nearHuman ? ", near a human" : "");
      const cells = routeCells(robot.cell, robot.route, this.layout);
      if (cells.length) {
        const points = [robot.cell, ...cells].map((c) => centre(c).join(",")).join(" ");
        el("polyline", {
          points, stroke: colour, class: "route", "data-robot": robot.index, "data-cells": JSON.stringify(cells),
        }, this.routes);
      }
      if (robot.target) {
        const [tx, ty] = centre(robot.target);
        el("circle", { cx: tx, cy: ty, r: C * 0.47, stroke: colour, class: "target", "data-robot": robot.index }, this.routes);
      }
    }
    for (const [index, node] of this.robotNodes) {
      if (!seen.has(index)) {
        node.remove();
        this.robotNodes.delete(index);
      }
    }
  }
}
