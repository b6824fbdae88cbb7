"""Drawing a simulation state as an RGB frame: voxels coloured by material, terrain, a camera.

Colours follow Evolution Gym's pictures (rigid black, soft grey, horizontal actuators orange,
vertical actuators blue) on a white background with a faint cell grid; fixed terrain is slate.
Frames are drawn with pillow at :data:`SUPERSAMPLE` times the output size and box-filtered
down, which anti-aliases the edges at a cost of about a millisecond per frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from morphbench.core import H_ACT, RIGID, SOFT, V_ACT
from morphbench.sim import VOXEL, Simulation
from morphbench.tasks.worlds import Camera

CELL_PIXELS = 16
"""Default output pixels per voxel edge: a 5 x 5 robot is 80 pixels wide."""
SUPERSAMPLE = 2
"""Frames are drawn this many times larger, then reduced: anti-aliased edges."""

BACKGROUND = (255, 255, 255)
GRID = (236, 236, 236)
TERRAIN = (88, 96, 110)
TERRAIN_EDGE = (60, 66, 78)
MATERIAL_COLOURS: dict[int, tuple[int, int, int]] = {
    RIGID: (38, 38, 38),
    SOFT: (190, 190, 190),
    H_ACT: (252, 142, 60),
    V_ACT: (96, 168, 222),
}
"""Fill colour of each voxel material (Evolution Gym's palette)."""
EDGE_DARKENING = 0.6
"""Voxel outlines are the fill colour times this factor."""

GIF_FRAME_MS = 20
"""Duration of one GIF frame (ms). Browsers slow down frames shorter than 20 ms, so a GIF
shows every second control step (10 ms each) to play in real time."""
GIF_STRIDE = max(1, round(GIF_FRAME_MS / 10))
"""Control steps (10 ms each) per GIF frame, so that the GIF plays in real time."""


def _edge(colour: tuple[int, int, int]) -> tuple[int, int, int]:
    return tuple(int(c * EDGE_DARKENING) for c in colour)  # type: ignore[return-value]


class Renderer:
    """Draws one simulation's state through a camera that follows the tracked bodies.

    Args:
        sim: the simulation to draw (its current state is read at every :meth:`frame`).
        camera: view size in cells, tracked bodies and floor row.
        cell_pixels: output pixels per voxel edge.
    """

    def __init__(self, sim: Simulation, camera: Camera, cell_pixels: int = CELL_PIXELS) -> None:
        if cell_pixels < 1:
            raise ValueError(f"cell_pixels must be a positive integer, got {cell_pixels}")
        self.camera = camera
        self.cell_pixels = int(cell_pixels)
        self.size = (camera.size[0] * self.cell_pixels, camera.size[1] * self.cell_pixels)
        self._scale = self.cell_pixels * SUPERSAMPLE / VOXEL  # drawing pixels per world unit
        self._outline = max(1, SUPERSAMPLE * self.cell_pixels // 16)
        self.attach(sim)

    def attach(self, sim: Simulation) -> None:
        """Draw ``sim`` from now on (e.g. a new world after a reset that moved the terrain)."""
        self.sim = sim
        self._bodies = sim.body_names
        self._materials = {name: sim.lattice(name).voxel_materials for name in self._bodies}
        self._terrain = sim.terrain_cells().astype(np.float64)
        if len(self._terrain):
            self._x_extent = (float(self._terrain[:, 0].min()) * VOXEL, float(self._terrain[:, 0].max() + 1) * VOXEL)
        else:
            self._x_extent = (-np.inf, np.inf)
        self._background: Image.Image | None = None

    def _background_canvas(self) -> tuple[Image.Image, float, float] | None:
        """The grid and terrain drawn once over every view the camera can take while the tracked
        bodies stay within half a view above the terrain: ``(image, left, top)`` in world units.
        ``None`` for a world without terrain."""
        if not np.isfinite(self._x_extent[0]):
            return None
        if self._background is None:
            width, height = (s * VOXEL for s in self.camera.size)
            low, high = self._x_extent
            left = 0.5 * (low + high) - width / 2 if high - low <= width else low
            right = left + max(width, high - low)
            bottom = self.camera.floor * VOXEL
            top = max(float(self._terrain[:, 1].max() + 1) * VOXEL, bottom + height) + height / 2
            size = (round((right - left) * self._scale), round((top - bottom) * self._scale))
            self._background_top = bottom + size[1] / self._scale
            self._background_left = left
            image = Image.new("RGB", size, BACKGROUND)
            draw = ImageDraw.Draw(image)
            self._draw_grid(draw, left, bottom, size)
            self._draw_terrain(draw, left, bottom, size)
            self._background = image
        return self._background, self._background_left, self._background_top

    def view(self) -> tuple[float, float]:
        """World ``(left, bottom)`` of the current view.

        The view is centred on the tracked bodies' mean centre of mass, kept within the terrain's
        x extent (centred on it when the terrain is narrower than the view) and never below the
        camera's floor row.
        """
        centre = np.mean([self.sim.com(name) for name in self.camera.track], axis=0)
        width, height = (s * VOXEL for s in self.camera.size)
        low, high = self._x_extent
        if high - low <= width:
            left = 0.5 * (low + high) - width / 2
        else:
            left = min(max(centre[0] - width / 2, low), high - width)
        return float(left), float(max(centre[1] - height / 2, self.camera.floor * VOXEL))

    def frame(self) -> np.ndarray:
        """The current state as an RGB image, ``(height, width, 3)`` uint8.

        The grid and terrain come from a background drawn once per world (the view is snapped
        to its drawing pixels, 1/32 of a voxel at the default scale); views outside it are drawn
        afresh.
        """
        big = (self.size[0] * SUPERSAMPLE, self.size[1] * SUPERSAMPLE)
        left, bottom = self.view()
        canvas = self._background_canvas()
        image = None
        if canvas is not None:
            background, canvas_left, canvas_top = canvas
            column = round((left - canvas_left) * self._scale)
            row = round((canvas_top - bottom) * self._scale) - big[1]
            if 0 <= column <= background.width - big[0] and 0 <= row <= background.height - big[1]:
                image = background.crop((column, row, column + big[0], row + big[1]))
                left = canvas_left + column / self._scale
                bottom = canvas_top - (row + big[1]) / self._scale
        if image is None:
            image = Image.new("RGB", big, BACKGROUND)
            draw = ImageDraw.Draw(image)
            self._draw_grid(draw, left, bottom, big)
            self._draw_terrain(draw, left, bottom, big)
        else:
            draw = ImageDraw.Draw(image)
        for name in self._bodies:
            self._draw_body(draw, name, left, bottom, big)
        return np.asarray(image.reduce(SUPERSAMPLE))

    def _to_pixels(self, points: np.ndarray, left: float, bottom: float, height: int) -> np.ndarray:
        pixels = np.empty_like(points, dtype=np.float64)
        pixels[..., 0] = (points[..., 0] - left) * self._scale
        pixels[..., 1] = height - (points[..., 1] - bottom) * self._scale
        return pixels

    def _draw_grid(self, draw: ImageDraw.ImageDraw, left: float, bottom: float, size: tuple[int, int]) -> None:
        step = VOXEL * self._scale
        x0 = (np.ceil(left / VOXEL) * VOXEL - left) * self._scale
        for x in np.arange(x0, size[0], step).tolist():
            draw.line([(x, 0), (x, size[1])], fill=GRID, width=1)
        y0 = size[1] - (np.ceil(bottom / VOXEL) * VOXEL - bottom) * self._scale
        for y in np.arange(y0, -1, -step).tolist():
            draw.line([(0, y), (size[0], y)], fill=GRID, width=1)

    def _draw_terrain(self, draw: ImageDraw.ImageDraw, left: float, bottom: float, size: tuple[int, int]) -> None:
        cells = self._terrain
        if len(cells) == 0:
            return
        right, top = left + size[0] / self._scale, bottom + size[1] / self._scale
        x, y = cells[:, 0] * VOXEL, cells[:, 1] * VOXEL
        visible = (x + VOXEL > left) & (x < right) & (y + VOXEL > bottom) & (y < top)
        corners = np.stack([cells[visible] * VOXEL, (cells[visible] + 1) * VOXEL], axis=1)  # (n, 2, 2)
        pixels = self._to_pixels(corners, left, bottom, size[1])
        for (x0, y0), (x1, y1) in pixels.tolist():
            draw.rectangle([x0, y1, x1, y0], fill=TERRAIN, outline=TERRAIN_EDGE, width=self._outline)

    def _draw_body(self, draw: ImageDraw.ImageDraw, name: str, left: float, bottom: float, size: tuple[int, int]) -> None:
        polygons = self._to_pixels(self.sim.voxel_polygons(name), left, bottom, size[1])
        for polygon, material in zip(polygons.tolist(), self._materials[name].tolist()):
            colour = MATERIAL_COLOURS[material]
            draw.polygon([tuple(p) for p in polygon], fill=colour, outline=_edge(colour), width=self._outline)


def save_png(frame: np.ndarray, path: str | Path) -> None:
    """Write one RGB frame as a PNG file."""
    Image.fromarray(frame).save(path, format="PNG")


def save_gif(frames: Sequence[np.ndarray], path: str | Path, frame_ms: int = GIF_FRAME_MS) -> None:
    """Write RGB frames as a looping GIF, ``frame_ms`` milliseconds each."""
    if not frames:
        raise ValueError("a GIF needs at least one frame")
    images = [Image.fromarray(frame) for frame in frames]
    palette = images[0].quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    quantised = [image.quantize(palette=palette, dither=Image.Dither.NONE) for image in images]
    quantised[0].save(path, format="GIF", save_all=True, append_images=quantised[1:], duration=frame_ms, loop=0, optimize=False)
