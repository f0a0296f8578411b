"""Render docs/view_scene.png: the scene ``llrr view`` sends, drawn with matplotlib 3D.

    python scripts/view_screenshot.py [-o docs/view_scene.png]

Not a screen capture of Foxglove: the same scene description (frames and primitives of
``llrr_sim.scene.leg``) that ``llrr view`` turns into FrameTransforms and a SceneUpdate,
drawn by ``llrr_sim.scene.side_view.draw_3d``. The moment shown: a median patient in a knee
exercise, the reference (ghost) ahead of the leg, a spasm pushing the knee, and the safety
monitor's tracking-error fault on the knee.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from llrr_sim.scene.leg import Posture, SafetyState, build_scene, load_leg
from llrr_sim.scene.side_view import draw_3d

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('-o', '--output', default=str(ROOT / 'docs' / 'view_scene.png'))
    args = parser.parse_args()
    leg = load_leg([ROOT / 'config' / 'llrr.yaml', ROOT / 'config' / 'patient_median.yaml'])
    posture = Posture(position=np.array((-1.05, -1.25, 1.55)),
                      reference=np.array((-1.05, -1.0, 1.55)),
                      torque=np.array((0.0, 12.0, 0.0)),
                      safety=SafetyState('tracking_error', 'knee'))
    figure = Figure(figsize=(7.0, 6.0), dpi=100)
    ax = figure.add_subplot(projection='3d')
    draw_3d(ax, build_scene(leg, posture))
    ax.set_xlim(-0.6, 0.6)
    ax.set_ylim(-0.6, 0.6)
    ax.set_zlim(-1.0, 0.35)
    ax.set_box_aspect((1.2, 1.2, 1.35))
    ax.view_init(elev=18, azim=-62)
    ax.set_xlabel('x forward [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z up [m]')
    ax.set_title('llrr view: the scene description drawn with matplotlib 3D', fontsize=10)
    figure.savefig(args.output, bbox_inches='tight')
    print(args.output)


if __name__ == '__main__':
    main()
