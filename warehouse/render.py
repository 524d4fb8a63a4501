"""Headless pictures of a `WarehouseSim`: text frames, RGB frames, PNG and GIF files.

No window, no pyglet: frames are strings and numpy arrays, written with Pillow.
The static part of a picture (floor, shelves, desks, goals, grid lines) is
built once per layout and copied; only robots, humans and destinations are
drawn per frame. `frame_picture` is the explained picture `warehouse render`
writes: a status line, numbered desks, goals and robots, and a legend.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from warehouse import palette
from warehouse.layout import DESK, FREE, GOAL, HUMAN, SHELF, Layout
from warehouse.sim import WarehouseSim

Colour = tuple[int, int, int]
Frame = NDArray[np.uint8]

# Every colour comes from `warehouse.palette`, the scheme the live dashboard draws with too.
FLOOR_RGB: Colour = palette.rgb(palette.CELLS["floor"])
GRID_RGB: Colour = palette.rgb(palette.CELLS["grid"])
SHELF_RGB: Colour = palette.rgb(palette.CELLS["shelf"])
SHELF_EDGE_RGB: Colour = palette.rgb(palette.CELLS["shelf_edge"])
DESK_RGB: Colour = palette.rgb(palette.CELLS["desk"])
DESK_EDGE_RGB: Colour = palette.rgb(palette.CELLS["desk_edge"])
GOAL_RGB: Colour = palette.rgb(palette.CELLS["goal"])
GOAL_EDGE_RGB: Colour = palette.rgb(palette.CELLS["goal_edge"])
HUMAN_RGB: Colour = palette.rgb(palette.CELLS["human"])
TEXT_RGB: Colour = palette.rgb(palette.CELLS["text"])
PANEL_RGB: Colour = palette.rgb(palette.CELLS["panel"])
STATUS_RGB: dict[str, Colour] = {name: palette.rgb(c) for name, c in palette.STATUSES.items()}
"""Colour of each robot status, as the dashboard draws its robots."""

# Robot i is drawn as ROBOT_GLYPHS[i]; the letters are lower case so they never read as D, G or H.
ROBOT_GLYPHS = "0123456789abcdefghijklmnopqrstuvwxyz"
MANY_ROBOTS_GLYPH = "*"
MIN_CELL_PX = 4


def robot_glyph(i: int) -> str:
    """The character robot `i` is drawn with in text frames."""
    return ROBOT_GLYPHS[i] if i < len(ROBOT_GLYPHS) else MANY_ROBOTS_GLYPH


def robot_status(sim: WarehouseSim, i: int) -> str:
    """The dashboard's name for what robot `i` is doing: heading for a goal is ``delivering``,
    heading for a desk is ``picking`` on its first leg and ``returning`` after a delivery."""
    if sim.destination(i) >= len(sim.layout.desks):
        return "delivering"
    return "picking" if int(sim.leg[i]) == 0 else "returning"


def robot_colours(sim: WarehouseSim) -> tuple[Colour, ...]:
    """The colour of every robot of `sim`: the colour of its status (`robot_status`)."""
    return tuple(STATUS_RGB[robot_status(sim, i)] for i in range(sim.n_robots))


def _mix(a: Colour, b: Colour, share: float) -> Colour:
    r, g, bl = (int(round(x + (y - x) * share)) for x, y in zip(a, b, strict=True))
    return (r, g, bl)


# ----------------------------------------------------------------- text
@functools.lru_cache(maxsize=32)
def _ansi_background(layout: Layout, has_shelves: bool) -> tuple[tuple[str, ...], ...]:
    rows = [[FREE] * layout.width for _ in range(layout.height)]
    if has_shelves:
        for r, c in layout.shelves:
            rows[r][c] = SHELF
    for r, c in layout.desks:
        rows[r][c] = DESK
    for r, c in layout.goals:
        rows[r][c] = GOAL
    return tuple(tuple(row) for row in rows)


def frame_ansi(sim: WarehouseSim) -> str:
    """The floor as text, one character per cell, and a status line below it.

    ``#`` shelf (stages 2–4 only), ``D`` desk, ``G`` goal, ``.`` floor, ``H``
    human; robots still on the floor are drawn over everything as ``0``–``9``
    then ``a``–``z`` (``*`` beyond).
    """
    layout = sim.layout
    rows = [list(row) for row in _ansi_background(layout, sim.config.has_shelves)]
    width = layout.width
    for h in sim.humans:
        r, c = divmod(h, width)
        rows[r][c] = HUMAN
    on_floor = 0
    for i, (p, active) in enumerate(zip(sim.pos, sim.active, strict=True)):
        if active:
            r, c = divmod(p, width)
            rows[r][c] = robot_glyph(i)
            on_floor += 1
    deliveries = sum(m.deliveries for m in sim.metrics)
    collisions = sum(m.collisions for m in sim.metrics)
    status = (
        f"tick {sim.t}/{sim.config.max_steps}  stage {sim.config.stage}  "
        f"robots on floor {on_floor}/{sim.n_robots}  deliveries {deliveries}  collisions {collisions}"
    )
    return "\n".join("".join(row) for row in rows) + "\n" + status


# ----------------------------------------------------------------- pixels
@functools.lru_cache(maxsize=8)
def _sprites(cell_px: int) -> dict[str, NDArray[np.bool_]]:
    """Boolean masks, one cell in size, for the shapes drawn inside a cell."""
    y, x = np.mgrid[0:cell_px, 0:cell_px]
    centre = (cell_px - 1) / 2
    dy, dx = y - centre, x - centre
    inset = max(1, cell_px // 8)
    # Distance (in pixels) from the cell's edge, 0 on the outermost ring.
    from_edge = np.minimum(np.minimum(y, x), np.minimum(cell_px - 1 - y, cell_px - 1 - x))
    sprites = {
        "cell": from_edge >= 1,  # the cell inside its grid line
        "inner": from_edge >= inset + 1,  # inside the edge of a shelf, desk or goal
        "robot": dx * dx + dy * dy <= (0.36 * cell_px) ** 2,
        "human": np.abs(dx) + np.abs(dy) <= 0.42 * cell_px,
    }
    thick = max(1, cell_px // 8)
    for k in range(_max_rings(cell_px)):
        lo = 1 + k * thick
        sprites[f"ring{k}"] = (from_edge >= lo) & (from_edge < lo + thick)
    for mask in sprites.values():
        mask.setflags(write=False)
    return sprites


def _max_rings(cell_px: int) -> int:
    thick = max(1, cell_px // 8)
    return max(1, (cell_px // 2 - 1) // thick)


@functools.lru_cache(maxsize=32)
def _rgb_background(layout: Layout, has_shelves: bool, cell_px: int) -> Frame:
    h, w, p = layout.height, layout.width, cell_px
    img = np.empty((h * p, w * p, 3), dtype=np.uint8)
    img[:] = GRID_RGB
    sprites = _sprites(p)
    for r in range(h):
        for c in range(w):
            img[r * p : (r + 1) * p, c * p : (c + 1) * p][sprites["cell"]] = FLOOR_RGB
    # Shelves, desks and goals as the dashboard draws them: a fill inside an edge of a darker shade.
    kinds = [(layout.desks, DESK_EDGE_RGB, DESK_RGB), (layout.goals, GOAL_EDGE_RGB, GOAL_RGB)]
    if has_shelves:
        kinds.insert(0, (tuple(sorted(layout.shelves)), SHELF_EDGE_RGB, SHELF_RGB))
    for cells, edge, fill in kinds:
        for r, c in cells:
            block = img[r * p : (r + 1) * p, c * p : (c + 1) * p]
            block[sprites["cell"]] = edge
            block[sprites["inner"]] = fill
    img.setflags(write=False)
    return img


def frame_rgb(sim: WarehouseSim, cell_px: int = 16) -> Frame:
    """The floor as an RGB image (uint8, height·cell_px × width·cell_px × 3).

    The colours of `warehouse.palette`, as on the dashboard: a light floor with
    grid lines, brown shelves (stages 2–4 only), blue-edged desks, green-edged
    goals, diamonds for humans, a disc per robot on the floor in the colour of
    its status (`robot_status`: picking, delivering, returning) and a ring of
    the same colour around that robot's current destination. `frame_picture`
    adds numbers, a status line and a legend.
    """
    if cell_px < MIN_CELL_PX:
        raise ValueError(f"cell_px: must be at least {MIN_CELL_PX}, got {cell_px}")
    layout = sim.layout
    img = _rgb_background(layout, sim.config.has_shelves, cell_px).copy()
    sprites = _sprites(cell_px)
    p, width = cell_px, layout.width
    colours = robot_colours(sim)
    destinations = layout.destinations
    rings: dict[int, int] = {}
    n_rings = _max_rings(cell_px)
    for i, active in enumerate(sim.active):
        if not active:
            continue
        r, c = destinations[sim.destination(i)]
        # Robots sharing a destination get nested rings, outermost first.
        k = rings.get(r * width + c, 0)
        rings[r * width + c] = k + 1
        img[r * p : (r + 1) * p, c * p : (c + 1) * p][sprites[f"ring{min(k, n_rings - 1)}"]] = (
            colours[i]
        )
    for h in sim.humans:
        r, c = divmod(h, width)
        img[r * p : (r + 1) * p, c * p : (c + 1) * p][sprites["human"]] = HUMAN_RGB
    for i, (pos, active) in enumerate(zip(sim.pos, sim.active, strict=True)):
        if active:
            r, c = divmod(pos, width)
            img[r * p : (r + 1) * p, c * p : (c + 1) * p][sprites["robot"]] = colours[i]
    return img


# ----------------------------------------------------------------- annotated picture
def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: one fixed-size bitmap font
        return ImageFont.load_default()


def _destination_name(layout: Layout, d: int) -> str:
    n_desks = len(layout.desks)
    return f"desk {d}" if d < n_desks else f"goal {d - n_desks}"


def frame_picture(sim: WarehouseSim, cell_px: int = 24, legend: bool = True) -> Frame:
    """`frame_rgb` with a status line (tick, deliveries, collisions) above, desk, goal and robot
    numbers in their cells, and (with `legend`) a panel naming every colour and each robot's
    destination. Numbers are drawn when cells are at least 12 pixels wide."""
    from PIL import ImageDraw

    layout = sim.layout
    grid = frame_rgb(sim, cell_px)
    p = cell_px
    colours = robot_colours(sim)
    font_px = max(10, min(16, p - 4))
    font = _font(font_px)
    cell_font = _font(max(8, int(p * 0.62)))
    line_h = font_px + 6
    header_h = line_h + 6
    rows: list[tuple[str, Colour | None, str]] = [
        ("square", FLOOR_RGB, "floor"), ("square", SHELF_RGB, "shelf"),
        ("square", DESK_RGB, "desk (its number)"), ("goal", GOAL_RGB, "goal (its number)"),
        ("human", HUMAN_RGB, "human"),
        *(("robot", STATUS_RGB[st], f"robot: {st}") for st in ("picking", "delivering", "returning")),
        ("ring", STATUS_RGB["idle"], "ring: a robot's destination"),
    ]
    outcome_text = {1: "done", 2: "hit a shelf or wall", 3: "hit a human", 4: "hit a robot"}
    max_robot_rows = max(1, (grid.shape[0] + header_h) // line_h - len(rows) - 2)
    for i in range(min(sim.n_robots, max_robot_rows)):
        if sim.active[i]:
            what = f"robot {i} -> {_destination_name(layout, sim.destination(i))}"
        else:
            what = f"robot {i}: {outcome_text.get(sim.metrics[i].outcome, 'off the floor')}"
        rows.append(("robot", colours[i], what))
    if sim.n_robots > max_robot_rows:
        rows.append(("", None, f"... and {sim.n_robots - max_robot_rows} more robots"))
    panel_w = 0
    if legend:
        measure = ImageDraw.Draw(Image.new("RGB", (1, 1)))
        # Sized for the longest text any frame of this episode can show, so every frame of a GIF
        # has the same size.
        last = min(sim.n_robots, max_robot_rows) - 1
        longest = [text for _, _, text in rows] + [
            f"robot {last}: {max(outcome_text.values(), key=len)}",
            f"robot {last} -> goal {len(layout.goals) - 1}", f"robot {last} -> desk {len(layout.desks) - 1}",
        ]
        panel_w = 24 + line_h + max(int(measure.textlength(text, font=font)) for text in longest)
    height = max(header_h + grid.shape[0], header_h + line_h * len(rows) + 8 if legend else 0)
    img = Image.new("RGB", (grid.shape[1] + panel_w, height), PANEL_RGB)
    img.paste(Image.fromarray(grid), (0, header_h))
    draw = ImageDraw.Draw(img)
    deliveries = sum(m.deliveries for m in sim.metrics)
    collisions = sum(m.collisions for m in sim.metrics)
    on_floor = sum(1 for a in sim.active if a)
    draw.text((6, 4), f"tick {sim.t}/{sim.config.max_steps}   stage {sim.config.stage}   deliveries {deliveries}   "
              f"collisions {collisions}   robots on the floor {on_floor}/{sim.n_robots}", fill=TEXT_RGB, font=font)
    if p >= 12:
        def label(cell: tuple[int, int], text: str, fill: Colour) -> None:
            r, c = cell
            draw.text((c * p + p / 2, header_h + r * p + p / 2), text, fill=fill, font=cell_font, anchor="mm")

        for k, cell in enumerate(layout.desks):
            label(cell, str(k), TEXT_RGB)
        for k, cell in enumerate(layout.goals):
            label(cell, str(k), TEXT_RGB)
        for i, (pos, active) in enumerate(zip(sim.pos, sim.active, strict=True)):
            if active:
                label(divmod(pos, layout.width), robot_glyph(i), (255, 255, 255))
    if legend:
        x0 = grid.shape[1] + 12
        s = line_h - 6
        for n, (kind, colour, text) in enumerate(rows):
            y = header_h + 4 + n * line_h
            box = (x0, y, x0 + s, y + s)
            if kind in ("square", "goal") and colour is not None:
                edge = {SHELF_RGB: SHELF_EDGE_RGB, DESK_RGB: DESK_EDGE_RGB, GOAL_RGB: GOAL_EDGE_RGB}
                draw.rectangle(box, fill=colour, outline=edge.get(colour, GRID_RGB), width=2)
            elif kind == "human" and colour is not None:
                m = s / 2
                draw.polygon([(x0 + m, y), (x0 + s, y + m), (x0 + m, y + s), (x0, y + m)], fill=colour)
            elif kind == "ring" and colour is not None:
                draw.rectangle(box, outline=colour, width=2)
            elif kind == "robot" and colour is not None:
                draw.ellipse(box, fill=colour)
            draw.text((x0 + s + 8, y + s / 2), text, fill=TEXT_RGB, font=font, anchor="lm")
    return np.asarray(img, dtype=np.uint8).copy()


# ----------------------------------------------------------------- files
def _check_frame(frame: NDArray[np.generic]) -> None:
    if (
        not isinstance(frame, np.ndarray)
        or frame.ndim != 3
        or frame.shape[2] != 3
        or frame.dtype != np.uint8
    ):
        shape = getattr(frame, "shape", None)
        dtype = getattr(frame, "dtype", type(frame).__name__)
        raise ValueError(
            f"frame: expected a uint8 array of shape (height, width, 3), got {dtype} {shape}"
        )


def save_png(path: str | os.PathLike[str], frame: Frame) -> None:
    """Write one RGB frame (from `frame_rgb`) as a PNG file."""
    _check_frame(frame)
    Image.fromarray(frame).save(path, format="PNG")


IMAGE_FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG"}


def save_image(path: str | os.PathLike[str], frame: Frame) -> None:
    """Write one RGB frame as PNG or JPEG, chosen by the file's suffix (.png, .jpg, .jpeg)."""
    _check_frame(frame)
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    fmt = IMAGE_FORMATS.get(suffix)
    if fmt is None:
        raise ValueError(f"path: expected a .png, .jpg or .jpeg file name, got {os.fspath(path)!r}")
    options = {"quality": 92} if fmt == "JPEG" else {}
    Image.fromarray(frame).save(path, format=fmt, **options)


def save_gif(path: str | os.PathLike[str], frames: Sequence[Frame], fps: float = 8) -> None:
    """Write RGB frames as a looping animated GIF at `fps` frames per second.

    Pillow merges consecutive identical frames into one longer frame, so the
    file may hold fewer frames than were given; the total duration is kept.
    """
    if fps <= 0:
        raise ValueError(f"fps: must be positive, got {fps}")
    if len(frames) == 0:
        raise ValueError("frames: need at least one frame")
    for frame in frames:
        _check_frame(frame)
    images = [Image.fromarray(frame) for frame in frames]
    images[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=max(1, round(1000 / fps)),
        loop=0,
    )
