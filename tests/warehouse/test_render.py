"""Headless rendering: text and RGB frames, PNG and GIF files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from warehouse import palette
from warehouse.render import (
    DESK_EDGE_RGB,
    DESK_RGB,
    FLOOR_RGB,
    GOAL_EDGE_RGB,
    GOAL_RGB,
    GRID_RGB,
    HUMAN_RGB,
    SHELF_EDGE_RGB,
    SHELF_RGB,
    STATUS_RGB,
    frame_ansi,
    frame_picture,
    frame_rgb,
    robot_colours,
    robot_glyph,
    robot_status,
    save_gif,
    save_image,
    save_png,
)
from warehouse.sim import Stage, WarehouseConfig, WarehouseSim


def sim_at(stage: Stage = 4, seed: int = 0, **config: Any) -> WarehouseSim:
    sim = WarehouseSim(WarehouseConfig(stage=stage, **config))
    sim.reset(seed=seed)
    return sim


def grid_of(text: str) -> list[str]:
    return text.splitlines()[:-1]


# ----------------------------------------------------------------- text
def test_ansi_draws_every_glyph_where_it_belongs() -> None:
    sim = sim_at(stage=4)
    text = frame_ansi(sim)
    grid = grid_of(text)
    assert len(grid) == 21 and all(len(row) == 21 for row in grid)
    joined = "".join(grid)
    assert joined.count("#") == 20
    assert joined.count("D") == 3
    assert joined.count("G") == 3
    assert joined.count("H") == 2
    for i, p in enumerate(sim.pos):
        r, c = divmod(p, 21)
        assert grid[r][c] == str(i)
    assert set(joined) == {".", "#", "D", "G", "H", "0", "1", "2"}
    assert text.splitlines()[-1].startswith("tick 0/200  stage 4")


def test_ansi_has_no_shelves_in_stage_1_and_counts_ticks() -> None:
    sim = sim_at(stage=1)
    sim.step([0])
    text = frame_ansi(sim)
    assert "#" not in "".join(grid_of(text))
    assert "H" not in "".join(grid_of(text))
    assert "tick 1/200" in text


def test_robots_that_left_the_floor_are_not_drawn() -> None:
    sim = sim_at(stage=4)
    sim.step([0, 1, 1])  # robot 0 reaches its desk
    sim.step([0, 1, 1])  # ... and walks off the grid
    assert not sim.active[0]
    grid = "".join(grid_of(frame_ansi(sim)))
    assert "0" not in grid and "1" in grid and "2" in grid
    assert "robots on floor 2/3" in frame_ansi(sim)


def test_robot_glyphs_go_from_digits_to_letters() -> None:
    assert [robot_glyph(i) for i in (0, 9, 10, 35)] == ["0", "9", "a", "z"]
    assert robot_glyph(36) == "*"


# ----------------------------------------------------------------- pixels
def centre(frame: np.ndarray, cell: tuple[int, int], px: int = 16) -> tuple[int, ...]:
    return tuple(int(v) for v in frame[cell[0] * px + px // 2, cell[1] * px + px // 2])


@pytest.mark.parametrize("cell_px", (4, 8, 16, 23))
def test_rgb_shape_and_dtype(cell_px: int) -> None:
    frame = frame_rgb(sim_at(stage=3), cell_px=cell_px)
    assert frame.shape == (21 * cell_px, 21 * cell_px, 3)
    assert frame.dtype == np.uint8


def test_rgb_colours_mark_each_kind_of_cell() -> None:
    sim = sim_at(stage=4)
    frame = frame_rgb(sim)
    layout = sim.layout

    def edge(cell: tuple[int, int]) -> tuple[int, ...]:
        return tuple(int(v) for v in frame[cell[0] * 16 + 1, cell[1] * 16 + 8])

    assert centre(frame, (10, 10)) == FLOOR_RGB
    assert tuple(int(v) for v in frame[10 * 16, 10 * 16]) == GRID_RGB
    shelf = sorted(layout.shelves)[0]
    assert centre(frame, shelf) == SHELF_RGB and edge(shelf) == SHELF_EDGE_RGB
    assert centre(frame, layout.goals[0]) == GOAL_RGB and edge(layout.goals[0]) == GOAL_EDGE_RGB
    for h in sim.humans:
        assert centre(frame, divmod(h, 21)) == HUMAN_RGB
    for i, p in enumerate(sim.pos):
        # Each robot heads for its own desk first (picking): a disc and a ring in that status's colour.
        assert robot_status(sim, i) == "picking"
        assert centre(frame, divmod(p, 21)) == STATUS_RGB["picking"]
        r, c = layout.destinations[sim.destination(i)]
        assert edge((r, c)) == STATUS_RGB["picking"]
        assert centre(frame, (r, c)) == DESK_RGB
    untargeted = [d for d in layout.desks if d not in {layout.destinations[sim.destination(i)] for i in range(3)}]
    for desk in untargeted:
        assert edge(desk) == DESK_EDGE_RGB


def test_robot_colour_follows_its_leg() -> None:
    sim = sim_at(stage=4)
    for leg, status in ((0, "picking"), (1, "delivering"), (2, "returning")):
        sim.leg[0] = leg
        assert robot_status(sim, 0) == status
        assert robot_colours(sim)[0] == STATUS_RGB[status]
        assert centre(frame_rgb(sim), divmod(int(sim.pos[0]), 21)) == STATUS_RGB[status]


def test_rgb_stage_1_has_no_shelves() -> None:
    sim = sim_at(stage=1)
    frame = frame_rgb(sim)
    shelf = sorted(sim.layout.shelves)[0]
    if sim.pos[0] != sim.layout.index(shelf):
        assert centre(frame, shelf) == FLOOR_RGB


def test_render_colours_are_the_palette() -> None:
    """`warehouse render` draws with `warehouse.palette`, the scheme the dashboard uses."""
    cells = {"floor": FLOOR_RGB, "grid": GRID_RGB, "shelf": SHELF_RGB, "shelf_edge": SHELF_EDGE_RGB,
             "desk": DESK_RGB, "desk_edge": DESK_EDGE_RGB, "goal": GOAL_RGB, "goal_edge": GOAL_EDGE_RGB,
             "human": HUMAN_RGB}
    for name, colour in cells.items():
        assert colour == palette.rgb(palette.CELLS[name]), name
    assert {name: palette.rgb(c) for name, c in palette.STATUSES.items()} == STATUS_RGB
    with pytest.raises(ValueError, match="colour: expected '#rrggbb'"):
        palette.rgb("red")


def test_robot_colours_are_distinct_and_unlike_the_cells() -> None:
    cells = (FLOOR_RGB, GRID_RGB, SHELF_RGB, DESK_RGB, GOAL_RGB, HUMAN_RGB)
    moving = [STATUS_RGB[s] for s in palette.ROBOT_STATUSES]
    assert len(set(moving)) == len(moving)
    for colour in moving:
        for cell in cells:  # far from every cell colour, so a robot never blends into the floor plan
            assert sum(abs(a - b) for a, b in zip(colour, cell, strict=True)) > 90, (colour, cell)
    for i in range(len(moving)):  # and the statuses far from each other
        for j in range(i):
            assert sum(abs(a - b) for a, b in zip(moving[i], moving[j], strict=True)) > 80


def test_picture_has_status_line_numbers_and_legend() -> None:
    sim = sim_at(stage=4)
    grid = frame_rgb(sim, 24)
    pic = frame_picture(sim, 24)
    assert pic.dtype == np.uint8 and pic.shape[2] == 3
    assert pic.shape[0] > grid.shape[0] and pic.shape[1] > grid.shape[1] + 100  # header and legend panel
    header = pic.shape[0] - grid.shape[0]
    assert (pic[:header] < 100).any()  # text in the status line
    below = pic[header:header + grid.shape[0], :grid.shape[1]]
    for k, (r, c) in enumerate(sim.layout.desks):  # a dark number inside each desk cell
        cell = below[r * 24 + 4:(r + 1) * 24 - 4, c * 24 + 4:(c + 1) * 24 - 4]
        assert (cell.sum(axis=2) < 200).any(), k
    for i, p in enumerate(sim.pos):  # a white number on each robot's disc
        r, c = divmod(p, 21)
        cell = below[r * 24 + 6:(r + 1) * 24 - 6, c * 24 + 6:(c + 1) * 24 - 6]
        assert (cell.min(axis=2) > 240).any(), i
    legend = pic[header:, grid.shape[1]:]
    for status in ("picking", "delivering", "returning"):  # each status's colour swatch
        assert (legend == np.array(STATUS_RGB[status], dtype=np.uint8)).all(axis=2).any(), status
    assert frame_picture(sim, 24, legend=False).shape[1] == grid.shape[1]


def test_save_image_writes_png_and_jpeg(tmp_path: Path) -> None:
    frame = frame_picture(sim_at(stage=4), 16)
    save_image(tmp_path / "a.jpg", frame)
    save_image(tmp_path / "a.png", frame)
    assert Image.open(tmp_path / "a.jpg").format == "JPEG"
    assert Image.open(tmp_path / "a.png").format == "PNG"
    with pytest.raises(ValueError, match="png, .jpg"):
        save_image(tmp_path / "a.bmp", frame)


def test_frames_are_fresh_arrays() -> None:
    sim = sim_at(stage=4)
    first = frame_rgb(sim)
    first[:] = 0
    assert frame_rgb(sim).any()


def test_tiny_cells_are_refused() -> None:
    with pytest.raises(ValueError, match="cell_px"):
        frame_rgb(sim_at(), cell_px=2)


# ----------------------------------------------------------------- files
def test_save_png_round_trips(tmp_path: Path) -> None:
    frame = frame_rgb(sim_at(stage=3), cell_px=8)
    path = tmp_path / "frame.png"
    save_png(path, frame)
    with Image.open(path) as img:
        assert img.format == "PNG"
        np.testing.assert_array_equal(np.asarray(img.convert("RGB")), frame)


def test_save_gif_writes_an_animation(tmp_path: Path) -> None:
    sim = sim_at(stage=4)
    frames = [frame_rgb(sim, cell_px=8)]
    for _ in range(4):
        sim.step([1, 1, 1])
        frames.append(frame_rgb(sim, cell_px=8))
    path = tmp_path / "episode.gif"
    save_gif(path, frames, fps=4)
    with Image.open(path) as img:
        assert img.format == "GIF"
        assert getattr(img, "n_frames", 1) == len(frames)
        assert img.size == (21 * 8, 21 * 8)
        assert img.info["duration"] == 250
        np.testing.assert_array_equal(np.asarray(img.convert("RGB")), frames[0])


def test_save_refuses_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="uint8"):
        save_png(tmp_path / "x.png", np.zeros((4, 4), dtype=np.uint8))
    with pytest.raises(ValueError, match="frames"):
        save_gif(tmp_path / "x.gif", [])
    with pytest.raises(ValueError, match="fps"):
        save_gif(tmp_path / "x.gif", [np.zeros((4, 4, 3), dtype=np.uint8)], fps=0)


def test_picture_size_stays_the_same_through_an_episode() -> None:
    sim = sim_at(stage=4, seed=3)
    rng = np.random.default_rng(0)
    shapes = {frame_picture(sim, 16).shape}
    while not sim.done:
        sim.step([int(a) for a in rng.integers(0, 4, size=sim.n_robots)])
        shapes.add(frame_picture(sim, 16).shape)
    assert len(shapes) == 1
    assert not any(sim.active)  # robots left the floor (crashed or done) and the legend text changed
