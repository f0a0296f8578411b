"""``llrr patient``: a report of the configured patient's leg in the robot.

It gives the segments, the composite links, the passive moments at a posture and what the
motors must give to hold and move the leg through each exercise. The figures come from
:func:`build_report` (a JSON-ready dict, ``--json``);
:func:`format_report` prints them for people; :func:`passive_figure` draws the passive moment
curves over each joint's range (``--plot``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

import numpy as np
from matplotlib.figure import Figure

from llrr_sim.model.params import JOINT_NAMES, PlantParams
from llrr_sim.model.simulator import passive_torque
from llrr_sim.patient.anthropometry import TABLE
from llrr_sim.patient.demand import Exercise, exercise_demand
from llrr_sim.patient.elastic import (
    ANATOMICAL,
    DEG,
    FRAME_SIGN,
    anatomical_angles,
    elastic_torque,
)
from llrr_sim.patient.params import PatientParams, apply, body_segments

_R: Final = math.radians
#: Examples in the manner of the control issue (#9), for when no exercise file is given:
#: postures [hip, knee, ankle] in the paper's frames, 30 deg/s. Knee: 90 -> 15 deg flexion
#: with the thigh 20 deg from vertical; seated knee: the same with the thigh horizontal (hip
#: flexion 90 deg, no seat under it); hip + knee: hip 10 -> 50 deg and knee 60 -> 20 deg
#: flexion; ankle: 30 deg plantarflexion -> 10 deg dorsiflexion, hip 20 and knee 45 deg.
EXAMPLE_EXERCISES: Final = (
    Exercise('knee', (_R(-70), _R(-90), _R(90)), (_R(-70), _R(-15), _R(90)), _R(30)),
    Exercise('knee_seated', (_R(0), _R(-90), _R(90)), (_R(0), _R(-15), _R(90)), _R(30)),
    Exercise('hip_knee', (_R(-80), _R(-60), _R(90)), (_R(-40), _R(-20), _R(90)), _R(30)),
    Exercise('ankle', (_R(-70), _R(-45), _R(60)), (_R(-70), _R(-45), _R(100)), _R(30)),
)


def _rounded(values: Any, digits: int = 4) -> Any:
    return [round(float(v), digits) for v in values]


def build_report(plant: PlantParams, patient: PatientParams, posture: Sequence[float],
                 exercises: Sequence[Exercise]) -> dict[str, Any]:
    """Return the report's figures for ``patient`` strapped into ``plant`` (the empty robot).

    :param posture: ``[hip, knee, ankle]`` in rad (paper frames) for the passive moments.
    """
    strapped = apply(plant, patient)
    rows = TABLE[patient.sex]
    segments = [{'segment': s.name, 'endpoints': '-'.join(rows[s.name].endpoints),
                 'mass_fraction': rows[s.name].mass_fraction,
                 'com_fraction': rows[s.name].com_fraction,
                 'gyration_fraction': rows[s.name].gyration_fraction,
                 'mass': round(s.mass, 4), 'length': round(s.length, 4),
                 'com_distance': round(s.com_distance, 4), 'inertia': round(s.inertia, 5)}
                for s in body_segments(patient)]
    links = []
    for name, robot, link in zip(JOINT_NAMES, plant.joints, strapped.joints, strict=True):
        links.append({'joint': name, 'robot': {'mass': robot.mass, 'length': robot.length,
                                               'com_distance': robot.com_distance,
                                               'inertia': round(robot.link_inertia, 5)},
                      'composite': {'mass': round(link.mass, 4), 'length': round(link.length, 4),
                                    'com_distance': round(link.com_distance, 4),
                                    'inertia': round(link.inertia, 5)}})
    q = np.asarray(posture, dtype=float)
    torque = passive_torque(strapped, q, np.zeros(3))
    demands = []
    for exercise in exercises:
        demand = exercise_demand(strapped, exercise)
        demands.append({'exercise': exercise.name,
                        'start_posture': _rounded(exercise.start_posture),
                        'end_posture': _rounded(exercise.end_posture),
                        'max_speed': round(exercise.max_speed, 4),
                        'hold_torque': _rounded(demand.hold_torque, 2),
                        'stall_torque': _rounded(demand.stall_torque, 2),
                        'move_torque': _rounded(demand.move_torque, 2),
                        'move_voltage': _rounded(demand.move_voltage, 2),
                        'supply_voltage': demand.supply_voltage,
                        'can_hold': demand.can_hold, 'can_move': demand.can_move})
    return {'patient': {'enabled_in_config': patient.enabled, 'sex': patient.sex,
                        'body_mass': patient.body_mass, 'height': patient.height},
            'segments': segments, 'links': links,
            'passive': {'posture': _rounded(q), 'anatomical_deg': _rounded(
                anatomical_angles(q), 2), 'torque': _rounded(torque, 3)},
            'exercises': demands}


def format_report(report: dict[str, Any]) -> str:
    """Return the report as aligned text tables."""
    p = report['patient']
    lines = [f"patient: {p['sex']}, {p['body_mass']:g} kg, {p['height']:g} m"
             + ('' if p['enabled_in_config'] else '  (patient.enabled is false in the '
                'configuration: shown strapped in)'),
             '', 'segments (de Leva 1996, Table 4; fractions of body mass / segment length)',
             f"{'segment':8}{'endpoints':>11}{'mass':>8}{'length':>8}{'com':>8}{'inertia':>10}"
             f"{'m/M':>8}{'com/L':>8}{'r/L':>7}",
             *(f"{s['segment']:8}{s['endpoints']:>11}{s['mass']:8.3f}{s['length']:8.3f}"
               f"{s['com_distance']:8.3f}{s['inertia']:10.5f}{s['mass_fraction']:8.4f}"
               f"{s['com_fraction']:8.4f}{s['gyration_fraction']:7.3f}"
               for s in report['segments']),
             '  [kg, m, m from the joint axis, kg m^2 about the centre of mass]',
             '', 'links: robot (Table 2) -> composite with the segment',
             f"{'joint':7}{'mass':>16}{'length':>16}{'com':>16}{'inertia':>20}"]
    for link in report['links']:
        r, c = link['robot'], link['composite']
        lines.append(f"{link['joint']:7}{r['mass']:7.3f} ->{c['mass']:7.3f}"
                     f"{r['length']:7.3f} ->{c['length']:7.3f}"
                     f"{r['com_distance']:7.3f} ->{c['com_distance']:7.3f}"
                     f"{r['inertia']:9.5f} ->{c['inertia']:9.5f}")
    passive = report['passive']
    angles = ', '.join(f'{name} {angle:g}' for name, angle in
                       zip(ANATOMICAL, passive['anatomical_deg'], strict=True))
    torques = ', '.join(f'{name} {torque:+.2f}' for name, torque in
                        zip(JOINT_NAMES, passive['torque'], strict=True))
    lines += ['', f"passive moments at q = {passive['posture']} rad ({angles} deg):",
              f'  {torques} N m (on q1, q2, q3)']
    if report['exercises']:
        lines += ['', 'exercises: the motor torque to hold the leg still on the path (no '
                  'friction help)', 'and the voltage to move it, against stall torque '
                  'Kg Km U / R and the supply U']
    for e in report['exercises']:
        lines.append(f"  {e['exercise']}: hold {'yes' if e['can_hold'] else 'NO'}, "
                     f"move {'yes' if e['can_move'] else 'NO'}")
        for n, name in enumerate(JOINT_NAMES):
            lines.append(f"    {name:6} hold {e['hold_torque'][n]:7.2f} / "
                         f"{e['stall_torque'][n]:.2f} N m   move {e['move_voltage'][n]:7.2f} "
                         f"/ {e['supply_voltage']:g} V")
    return '\n'.join(lines)


def passive_figure() -> Figure:
    """Return the elastic moments of Riener & Edrich over each joint's range, in their frames.

    One panel per joint, its moment against its own angle, one curve per angle of the
    neighbouring joint that couples through the two-joint muscles. The moments do not scale
    with the patient's size (``docs/patient.md``).
    """
    figure = Figure(figsize=(12.0, 4.0), layout='constrained')
    axes = figure.subplots(1, 3)
    # (joint, its range in deg, neighbour, neighbour angles in deg, the other joint's angle)
    panels = ((0, (-20.0, 120.0), 1, (0.0, 45.0, 90.0), 0.0),
              (1, (-5.0, 135.0), 0, (0.0, 45.0, 90.0), 0.0),
              (2, (-20.0, 50.0), 1, (0.0, 45.0, 90.0), 0.0))
    for ax, (joint, span, neighbour, levels, rest) in zip(axes, panels, strict=True):
        angle = np.linspace(*span, 281)
        for level in levels:
            phi = np.full((angle.size, 3), rest)
            phi[:, joint] = angle
            phi[:, neighbour] = level
            q = (phi / DEG - np.array((math.pi / 2, 0.0, math.pi / 2))) * np.array(FRAME_SIGN)
            moment = FRAME_SIGN[joint] * elastic_torque(q)[:, joint]
            ax.plot(angle, moment, label=f'{ANATOMICAL[neighbour]} {level:g} deg')
        ax.axhline(0.0, color='0.6', linewidth=0.8)
        ax.set_xlabel(f'{ANATOMICAL[joint]} [deg]')
        ax.set_ylabel(f'passive {JOINT_NAMES[joint]} moment [N m]\n'
                      f'(+ = towards {ANATOMICAL[joint]})')
        ax.set_ylim(-60.0, 60.0)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    figure.suptitle('Passive elastic joint moments, Riener & Edrich 1999 (others at 0 deg)')
    return figure
