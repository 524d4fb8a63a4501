// The warehouse floor in SVG: shelves, desks and goals with their numbers, humans, and robots
// numbered and coloured by the status of their task, each with its planned route (the cells the
// fleet's planner will take it through) as a dashed line, and a ring on where it is going.
//
// What is drawn is also readable by a test or a script: every robot is a <g class="robot">
// with data-index, data-row, data-col and data-status; each route a <polyline class="route">
// with data-robot and data-cells (JSON [[row, col], ...]); the <svg> carries data-tick.
//
// Above CANVAS_ABOVE robots, the robots are painted on a <canvas> over the SVG floor instead
// (thousands of SVG elements cost more than a frame); the <svg> then carries
// data-renderer="canvas" and data-robots-drawn, and only the selected robot's route is drawn.
// The floor zooms (wheel) and pans (drag) in both modes; a click on a robot selects it.

import { CELL_COLOURS, STATUS_COLOURS } from "./view.js";

const SVG = "http://www.w3.org/2000/svg";
const C = 32; // one cell in SVG units
/** Robots beyond which they are painted on a canvas, not drawn as SVG elements. */
export const CANVAS_ABOVE = 300;
/** A robot whose stream entry says `near_human: true`: this fill, ringed in the humans' colour. */
export const NEAR_HUMAN = CELL_COLOURS.near_human;  // a robot closer than MinDist to a human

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
  constructor(svg, { onSelect = null } = {}) {
    this.svg = svg;
    this.layout = null;
    this.robotNodes = new Map();
    this.humanNodes = [];
    this.mode = "svg";
    this.robots = [];
    this.selected = null;
    this.onSelect = onSelect;
    this.view = null; // the visible part of the floor, in SVG units: {x, y, w, h}
    this.canvas = document.createElement("canvas");
    this.canvas.className = "robots-canvas";
    this.canvas.hidden = true;
    svg.after(this.canvas);
    this._listen();
  }

  /** Wheel zooms about the pointer, a drag pans, a click (without a drag) selects the robot on that cell. */
  _listen() {
    const svg = this.svg;
    let drag = null;
    svg.addEventListener("wheel", (event) => {
      if (!this.view) return;
      event.preventDefault();
      const [px, py] = this._toFloor(event.clientX, event.clientY);
      const factor = event.deltaY > 0 ? 1.25 : 0.8;
      this.zoom(factor, px, py);
    }, { passive: false });
    svg.addEventListener("pointerdown", (event) => {
      if (!this.view) return;
      drag = { x: event.clientX, y: event.clientY, view: { ...this.view }, moved: false };
      svg.setPointerCapture?.(event.pointerId);
    });
    svg.addEventListener("pointermove", (event) => {
      if (!drag) return;
      const dx = event.clientX - drag.x;
      const dy = event.clientY - drag.y;
      if (!drag.moved && Math.abs(dx) + Math.abs(dy) < 4) return;
      drag.moved = true;
      const scale = this._scale();
      this.setView({ ...drag.view, x: drag.view.x - dx / scale, y: drag.view.y - dy / scale });
    });
    svg.addEventListener("pointerup", (event) => {
      const wasDrag = drag && drag.moved;
      drag = null;
      if (wasDrag || !this.layout) return;
      const [px, py] = this._toFloor(event.clientX, event.clientY);
      const cell = [Math.floor(py / C), Math.floor(px / C)];
      const robot = this.robots.find((r) => r.cell[0] === cell[0] && r.cell[1] === cell[1]);
      this.select(robot ? robot.index : null);
    });
    // The SVG's box, kept from the resize observer: reading it in a frame would force a layout of the page.
    this.rect = svg.getBoundingClientRect();
    new ResizeObserver(() => { this.rect = svg.getBoundingClientRect(); this._paint(); }).observe(svg);
  }

  /** Show the floor's rectangle `view` (SVG units), kept on the floor and at least 4 cells wide. */
  setView(view) {
    const W = this.layout.width * C;
    const H = this.layout.height * C;
    const w = Math.min(Math.max(view.w, 4 * C), W);
    const h = Math.min(Math.max(view.h, (4 * C * H) / W), H);
    const x = Math.min(Math.max(view.x, 0), W - w);
    const y = Math.min(Math.max(view.y, 0), H - h);
    this.view = { x, y, w, h };
    this.svg.setAttribute("viewBox", `${x} ${y} ${w} ${h}`);
    this.svg.dataset.zoom = (W / w).toFixed(3);
    this._paint();
  }

  /** Zoom by `factor` (< 1 closer) about the floor point (px, py), in SVG units. */
  zoom(factor, px, py) {
    const v = this.view;
    this.setView({ x: px - (px - v.x) * factor, y: py - (py - v.y) * factor, w: v.w * factor, h: v.h * factor });
  }

  /** Select robot `index` (null: none): its route is drawn, and `onSelect(index)` is told. */
  select(index) {
    this.selected = index;
    this.svg.dataset.selected = index ?? "";
    for (const [i, node] of this.robotNodes) node.classList.toggle("selected", i === index);
    this._paint();
    if (this.onSelect) this.onSelect(index);
  }

  /** SVG units per CSS pixel inverted: CSS pixels per SVG unit, as preserveAspectRatio "meet" scales. */
  _scale() {
    const rect = this.rect;
    return Math.min(rect.width / this.view.w, rect.height / this.view.h);
  }

  /** The floor point (SVG units) under the client point (x, y). */
  _toFloor(x, y) {
    const rect = this.svg.getBoundingClientRect(); // the page may have scrolled: its position now
    const scale = this._scale();
    const ox = (rect.width - this.view.w * scale) / 2;
    const oy = (rect.height - this.view.h * scale) / 2;
    return [this.view.x + (x - rect.left - ox) / scale, this.view.y + (y - rect.top - oy) / scale];
  }

  /** Draw the static floor of `layout` (from parseLayout) and forget the robots and humans drawn before. */
  setLayout(layout) {
    this.layout = layout;
    const svg = this.svg;
    svg.replaceChildren();
    this.view = { x: 0, y: 0, w: layout.width * C, h: layout.height * C };
    svg.setAttribute("viewBox", `0 0 ${layout.width * C} ${layout.height * C}`);
    svg.dataset.zoom = "1.000";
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
    this.robots = [];
    this.selected = null;
  }

  /**
   * Move the robots and humans.
   * robots: [{index, cell: [r, c], status, target: [r, c] | null, route: [[r, c], ...] | undefined, carrying,
   *   nearHuman}] (nearHuman: a human closer than MinDist, drawn with the class "near-human").
   */
  update(tick, robots, humans) {
    if (!this.layout) return;
    this.svg.dataset.tick = tick;
    this.robots = robots;
    this._humans(humans);
    const mode = robots.length > CANVAS_ABOVE ? "canvas" : "svg";
    if (mode !== this.mode) {
      this.mode = mode;
      this.svg.dataset.renderer = mode;
      this.canvas.hidden = mode !== "canvas";
      this.routes.replaceChildren();
      this.robotsLayer.replaceChildren();
      this.robotNodes.clear();
    }
    if (mode === "svg") this._robots(robots);
    else this._paint();
  }

  /** Canvas mode: paint every robot (one path per colour), and the selected robot's route and destination. */
  _paint() {
    if (this.mode !== "canvas" || !this.layout || !this.view) return;
    const canvas = this.canvas;
    const rect = this.rect;
    const ratio = window.devicePixelRatio || 1;
    const width = Math.round(rect.width * ratio);
    const height = Math.round(rect.height * ratio);
    if (canvas.width !== width || canvas.height !== height) [canvas.width, canvas.height] = [width, height];
    const ctx = canvas.getContext("2d");
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, width, height);
    const scale = this._scale() * ratio;
    const ox = (width - this.view.w * scale) / 2;
    const oy = (height - this.view.h * scale) / 2;
    ctx.setTransform(scale, 0, 0, scale, ox - this.view.x * scale, oy - this.view.y * scale);
    const byColour = new Map();
    let selected = null;
    for (const robot of this.robots) {
      const colour = robot.nearHuman ? NEAR_HUMAN : STATUS_COLOURS[robot.status] || STATUS_COLOURS.idle;
      let list = byColour.get(colour);
      if (!list) byColour.set(colour, (list = []));
      list.push(robot);
      if (robot.index === this.selected) selected = robot;
    }
    const r = C * 0.42;
    for (const [colour, list] of byColour) {
      ctx.beginPath();
      for (const robot of list) {
        const [x, y] = centre(robot.cell);
        ctx.moveTo(x + r, y);
        ctx.arc(x, y, r, 0, 2 * Math.PI);
      }
      ctx.fillStyle = colour;
      ctx.fill();
      if (colour === NEAR_HUMAN) {
        ctx.lineWidth = 4;
        ctx.strokeStyle = CELL_COLOURS.human;
        ctx.stroke();
      }
    }
    this.svg.dataset.robotsDrawn = this.robots.length;
    if (!selected) return;
    const colour = STATUS_COLOURS[selected.status] || STATUS_COLOURS.idle;
    const cells = routeCells(selected.cell, selected.route, this.layout);
    ctx.lineWidth = 5;
    ctx.strokeStyle = colour;
    ctx.setLineDash([10, 6]);
    if (cells.length) {
      ctx.beginPath();
      [selected.cell, ...cells].forEach((cell, i) => {
        const [x, y] = centre(cell);
        if (i === 0) ctx.moveTo(x, y);
        else ctx.lineTo(x, y);
      });
      ctx.stroke();
    }
    if (selected.target) {
      const [tx, ty] = centre(selected.target);
      ctx.beginPath();
      ctx.arc(tx, ty, C * 0.6, 0, 2 * Math.PI);
      ctx.stroke();
    }
    ctx.setLineDash([]);
    const [x, y] = centre(selected.cell);
    ctx.beginPath();
    ctx.arc(x, y, C * 0.62, 0, 2 * Math.PI);
    ctx.lineWidth = 4;
    ctx.strokeStyle = CELL_COLOURS.text;
    ctx.stroke();
    this.svg.dataset.routeDrawn = JSON.stringify(cells);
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
      node.querySelector(".disc").setAttribute("fill", robot.nearHuman ? NEAR_HUMAN : colour);
      node.classList.toggle("near-human", Boolean(robot.nearHuman));
      node.classList.toggle("selected", robot.index === this.selected);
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
