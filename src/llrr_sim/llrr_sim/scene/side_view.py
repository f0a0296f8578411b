"""The scene description drawn with matplotlib: a 2D side view and a 3D picture.

The side view looks at the sagittal plane from the patient's left (the paper's x-y plane,
+x anterior, y up, z towards the viewer), the convention of docs/model.md; shapes nearer
the viewer are drawn over farther ones. The 3D picture draws the same primitives in the ROS
world frame (z up) for docs/view.md's screenshot.
"""

from __future__ import annotations

import math
from typing import Any, Final

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Polygon

from llrr_sim.scene.leg import (
    REFERENCE_SUFFIX,
    Ball,
    Capsule,
    FloatArray,
    Label,
    Polyline,
    Scene,
    world_from_base,
)

#: Points of a capsule's outline per half circle.
CAP_POINTS: Final = 12
#: Line widths and text sizes of the scene are in metres; the 3D picture's points per metre.
POINTS_PER_METRE_3D: Final = 160.0
GHOST_LAYER: Final = 1.0
SHAPE_LAYER: Final = 2.0
LABEL_LAYER: Final = 10.0


def _to_base(matrix: FloatArray, point: FloatArray) -> FloatArray:
    return np.asarray(matrix[:3, :3] @ point + matrix[:3, 3], dtype=np.float64)


def capsule_outline(start: FloatArray, end: FloatArray, radius: float) -> FloatArray:
    """Return the outline (M, 2) of a capsule from ``start`` to ``end`` (2,) seen from +z."""
    axis = end - start
    heading = math.atan2(axis[1], axis[0]) if np.linalg.norm(axis) > 0 else 0.0
    back = np.linspace(heading + math.pi / 2, heading + 3 * math.pi / 2, CAP_POINTS)
    front = back + math.pi
    ring = [start + radius * np.column_stack((np.cos(back), np.sin(back))),
            end + radius * np.column_stack((np.cos(front), np.sin(front)))]
    return np.vstack(ring)


def draw_side_view(ax: Axes, scene: Scene) -> list[Artist]:
    """Draw ``scene`` on ``ax`` (data units m) and return the artists, to remove later.

    Line widths and text sizes follow the axes' scale (set its limits first).
    """
    artists: list[Artist] = []
    low, high = ax.get_xlim()
    points_per_metre = ax.get_window_extent().width * 72.0 / ax.figure.dpi / (high - low)
    for entity in scene.entities:
        matrix = scene.frame(entity.frame)
        layer = GHOST_LAYER if entity.frame.endswith(REFERENCE_SUFFIX) else SHAPE_LAYER
        for shape in entity.shapes:
            if isinstance(shape, Capsule):
                start, end = _to_base(matrix, shape.start), _to_base(matrix, shape.end)
                depth = 0.5 * (start[2] + end[2])
                artists.append(ax.add_patch(Polygon(
                    capsule_outline(start[:2], end[:2], shape.radius), closed=True,
                    facecolor=shape.colour, edgecolor=(0.2, 0.2, 0.2, shape.colour[3]),
                    linewidth=0.6, zorder=layer + depth)))
            elif isinstance(shape, Ball):
                centre = _to_base(matrix, shape.centre)
                artists.append(ax.add_patch(Circle(
                    (centre[0], centre[1]), shape.radius, facecolor=shape.colour,
                    edgecolor='none', zorder=layer + 1.0 + centre[2])))
            elif isinstance(shape, Polyline):
                points = np.array([_to_base(matrix, p) for p in shape.points])
                artists += ax.plot(points[:, 0], points[:, 1], color=shape.colour,
                                   linewidth=shape.width * points_per_metre,
                                   solid_capstyle='round', zorder=layer + 0.5)
            elif isinstance(shape, Label):
                position = _to_base(matrix, shape.position)
                artists.append(ax.text(position[0], position[1], shape.text,
                                       color=shape.colour,
                                       fontsize=shape.size * points_per_metre,
                                       fontweight='bold', zorder=LABEL_LAYER,
                                       ha='center' if shape.centred else 'left',
                                       va='center'))
    return artists


def draw_3d(ax: Any, scene: Scene) -> None:
    """Draw ``scene`` on a 3D axes in the world frame (z up): tubes, spheres, lines, text.

    ``ax`` is an ``mpl_toolkits.mplot3d.Axes3D`` (matplotlib ships it without types). Its
    depth sorting per surface cannot order overlapping tubes, so the drawing order decides:
    the ghost first, under the leg.
    """
    world = world_from_base()
    ax.computed_zorder = False
    ghost_first = sorted(scene.entities,
                         key=lambda entity: not entity.frame.endswith(REFERENCE_SUFFIX))
    for entity in ghost_first:
        matrix = world @ scene.frame(entity.frame)
        for shape in entity.shapes:
            if isinstance(shape, Capsule):
                _tube(ax, _to_base(matrix, shape.start), _to_base(matrix, shape.end),
                      shape.radius, shape.colour)
            elif isinstance(shape, Ball):
                _sphere(ax, _to_base(matrix, shape.centre), shape.radius, shape.colour)
            elif isinstance(shape, Polyline):
                points = np.array([_to_base(matrix, p) for p in shape.points])
                ax.plot(points[:, 0], points[:, 1], points[:, 2], color=shape.colour,
                        linewidth=shape.width * POINTS_PER_METRE_3D)
            elif isinstance(shape, Label):
                position = _to_base(matrix, shape.position)
                ax.text(position[0], position[1], position[2], shape.text,
                        color=shape.colour, fontsize=shape.size * POINTS_PER_METRE_3D,
                        fontweight='bold')


def _tube(ax: Any, start: FloatArray, end: FloatArray, radius: float,
          colour: tuple[float, float, float, float]) -> None:
    axis = end - start
    length = float(np.linalg.norm(axis))
    if length == 0.0:
        return
    unit = axis / length
    helper = np.array((1.0, 0.0, 0.0)) if abs(unit[0]) < 0.9 else np.array((0.0, 1.0, 0.0))
    first = np.cross(unit, helper)
    first /= np.linalg.norm(first)
    second = np.cross(unit, first)
    angle, along = np.meshgrid(np.linspace(0, 2 * math.pi, 16), np.linspace(0.0, length, 2))
    points = (start[:, None, None] + unit[:, None, None] * along
              + radius * (first[:, None, None] * np.cos(angle)
                          + second[:, None, None] * np.sin(angle)))
    ax.plot_surface(points[0], points[1], points[2], color=colour, shade=True,
                    linewidth=0.0, antialiased=False)
    for centre in (start, end):
        _sphere(ax, centre, radius, colour)


def _sphere(ax: Any, centre: FloatArray, radius: float,
            colour: tuple[float, float, float, float]) -> None:
    polar, azimuth = np.meshgrid(np.linspace(0, math.pi, 8), np.linspace(0, 2 * math.pi, 12))
    ax.plot_surface(centre[0] + radius * np.sin(polar) * np.cos(azimuth),
                    centre[1] + radius * np.sin(polar) * np.sin(azimuth),
                    centre[2] + radius * np.cos(polar), color=colour, shade=True,
                    linewidth=0.0, antialiased=False)
