"""The simulation-error fit of the hybrid model on multiple-shooting segments.

Each recording is cut into segments of ``segment`` seconds. Every segment is simulated by
the model's batch integrator from the state measured at its start (positions, smoothed
velocities, a velocity below :data:`STICK_SPEED` taken as exactly 0 so a joint may stick,
measured currents) under the recorded voltages; the residuals are the simulated minus the
measured positions and currents, each divided by its noise floor. Short segments keep a
sticking joint or a long horizon from making the problem ill-posed; all segments and all
finite-difference perturbations of one Jacobian run in one batch (threads over the runs).

Residuals are means over blocks of ``FitOptions.residual_period``. Parameters are fitted as
relative values (value / base value; a static friction freed with its Coulomb friction as their
difference, so that ``Fs >= Fc`` holds), from a few deterministic starts (:func:`starts`: the
regressor's linear least squares, :mod:`llrr_sim.identify.regressor`, fitted inertia first
(:func:`coarse_fit`), the base values, and a mix; the next only while the fit from the last does
not explain the bags or stopped at its evaluation limit), first on segments
:data:`COARSE_SHORTENING` times shorter (on long ones the cost far from the optimum is a narrow
valley that trf stops in), then on all. Uncertainty (:func:`covariance`): the Gauss-Newton
covariance ``s^2 (J^T J)^-1`` at the optimum, ``s^2`` the residual variance, inflated by the
residuals' integrated autocorrelation time (their samples are not independent), or the
segment-clustered sandwich if larger, plus the model's discretization error
(:func:`discretization_bias`, when the recording shows it) and the start-state error
(:func:`segmentation_spread`), and the Gauss-Newton steps still to come (:func:`finish` ends the
fit with such steps); no sigma below :data:`RESOLUTION` of its value.
The default free set is chosen from the central-difference Jacobian at the base values:
candidates in the order of :data:`CANDIDATE_FIELDS`, each kept when its column is not
(within :data:`MIN_INDEPENDENCE`) a combination of the columns kept before it; the others
are reported unidentified, with the combination of kept parameters that mimics them and its
correlation. A kept parameter whose fitted relative uncertainty exceeds :data:`MAX_SIGMA`
is reported unidentified too and keeps its base value.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares  # type: ignore[import-untyped]

from llrr_sim.identify.errors import IdentifyError
from llrr_sim.identify.options import FitOptions
from llrr_sim.identify.recording import COMMANDED, Recording
from llrr_sim.identify.regressor import linear_start, smooth
from llrr_sim.identify.stepping import run_from
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.params import JOINT_FIELDS, JOINT_NAMES, PlantParams, from_flat, to_flat

FloatArray = NDArray[np.float64]

#: Per-joint fields the default free set is chosen from (those the model has), in order of
#: preference: of parameters the data cannot separate, the later ones give way.
CANDIDATE_FIELDS: Final = tuple(f for f in (
    'coulomb_friction', 'viscous_friction', 'static_friction', 'resistance',
    'back_emf_constant', 'mass', 'com_distance', 'inertia') if f in JOINT_FIELDS)
#: Never in the default set, with the reason. Scaling a joint's torque constant, every link
#: mass and inertia and every friction by one factor leaves the motion and the currents
#: unchanged (gravity torques scale with the masses); only the rotor inertia, a few percent
#: of the joint inertia, breaks the tie, so the data hardly fix that scale.
NOT_DEFAULT: Final = {
    'torque_constant': 'kept at its datasheet value: joint torques scale with it as with the '
                       'link masses and friction together (free it with --free and keep a '
                       'mass instead)',
}
#: Fields that can be freed by name (numbers of the physics, not limits or start states).
FREEABLE_FIELDS: Final = CANDIDATE_FIELDS + (*NOT_DEFAULT, 'inductance', 'rotor_inertia',
                                             'length')
STICK_SPEED: Final = 0.01
#: A candidate joins the default free set when the part of its (central-difference)
#: Jacobian column outside the span of the columns kept before it is at least this fraction
#: of the column: below, the data cannot tell it from a combination of those.
MIN_INDEPENDENCE: Final = 1.0e-3
#: A fitted parameter with a larger relative standard uncertainty is reported unidentified
#: and keeps its base value.
MAX_SIGMA: Final = 0.05
#: No sigma is below this fraction of its value: the fit's numerical resolution (forward
#: differences across stick-slip events, located to a tolerance; a cost computed to machine
#: precision places its minimum no closer than its square root, 1.5e-8). Measured on the
#: twin's own bags, where the fit gets there: values 1e-11 to 1.2e-7 of themselves off,
#: with residual statistics giving sigmas down to 1e-14 (the ankle's back-EMF constant at
#: 94 sigma; with the floor at 1.5e-8 the ankle's viscous friction at 3.4 sigma); a live
#: bag whose coarse fits and fit on all segments all stopped at their limits left the knee's
#: mass 7.6e-6 of itself off, 7.5 sigma at a floor of 1e-6.
RESOLUTION: Final = 1.0e-5
#: Weighted residuals (in noise floors) whose rms is larger at the end of the fit mean the
#: model does not explain the recording: the sigmas are widened by that rms. A robot's bag
#: ends near 1, the twin's own below 0.2; one live bag ended at 300-1500 in a local
#: minimum (hip static friction 36 % off at 5.6 sigma before this widening).
MAX_MISFIT: Final = 10.0
#: The coarse fit restarts from the next start while its weighted residuals (rms, in noise
#: floors) are larger, or while trf stopped at its evaluation limit (where it stopped says
#: nothing of its basin): then the fit would not explain the bags (:data:`MAX_MISFIT`). Not
#: lower: on a live bag whose coarse fit ended at 9.65 from the linear start, the restarts
#: ended at 4.4-5.4, and the best of them went on to values 1.1 % off at 41 sigma (without
#: the restart: 45 floors on all segments, most parameters honestly unidentified).
RESTART_MISFIT: Final = MAX_MISFIT
#: Parameter pairs with a larger |correlation| are named as hard to separate.
CORRELATION_WARNING: Final = 0.95
_RELATIVE_STEP: Final = 5.0e-4
#: The fit starts on about this many seconds of segments :data:`COARSE_SHORTENING` times
#: shorter than ``FitOptions.segment``, then finishes on all in a few evaluations.
COARSE_SECONDS: Final = 12.0
COARSE_SHORTENING: Final = 4
#: Start-state nudges for the projection: rad, rad/s.
_START_NUDGE: Final = (1.0e-5, 1.0e-4)
_BOUNDS: Final = (0.2, 5.0)
#: A variable this close to its bound (relative values) ran into it: the bound decided it.
AT_BOUND: Final = 1.0e-3
BOUND_NOTE: Final = 'the fit ran to its bound: the data do not fix it; base kept'


@dataclass(frozen=True)
class Estimate:
    """One parameter: fitted value, standard uncertainty, base value; why not identified."""

    name: str
    value: float
    sigma: float
    base: float
    identified: bool
    note: str = ''


@dataclass(frozen=True)
class ChannelStats:
    """Per joint: residual rms and fit percentage of positions (rad) and currents (A)."""

    position_rms: FloatArray
    current_rms: FloatArray | None
    position_fit: FloatArray
    current_fit: FloatArray | None


@dataclass(frozen=True)
class Prediction:
    """Segments of one recording: measured and simulated samples, (S, n, 3) each."""

    name: str
    time: FloatArray
    position: FloatArray
    simulated_position: FloatArray
    current: FloatArray | None
    simulated_current: FloatArray | None


@dataclass(frozen=True)
class FitResult:
    """What :func:`identify` found."""

    params: PlantParams
    estimates: tuple[Estimate, ...]
    warnings: tuple[str, ...]
    noise_position: FloatArray
    noise_current: FloatArray | None
    evaluations: int
    simulated_seconds: float
    #: Bags without applied voltages: the estimated command-to-application delay and its
    #: standard uncertainty, s (``None`` when every bag has its applied voltages).
    command_delay: tuple[float, float] | None = None
    #: The start the fit went on from (:func:`starts`) and how many were tried.
    start: str = ''
    start_count: int = 0


def noise_floor(values: FloatArray) -> FloatArray:
    """Per column, the standard deviation of the measurement noise of ``values`` (N, 3).

    Quantised values (an encoder) lie on a grid: its spacing ``q`` gives ``q / sqrt(12)``.
    Otherwise white noise is read from the second differences (robustly, by their median
    absolute deviation), where a smooth signal hardly shows.
    """
    result = np.empty(values.shape[1])
    for c in range(values.shape[1]):
        column = values[:, c]
        steps = np.abs(np.diff(column))
        steps = steps[steps > 1e-12]
        if steps.size:
            grid = float(np.min(steps))
            on_grid = np.abs(column / grid - np.rint(column / grid))
            if grid > 0 and np.all(on_grid < 1e-3):
                result[c] = grid / math.sqrt(12.0)
                continue
        second = np.diff(column, 2)
        mad = float(np.median(np.abs(second - np.median(second))))
        result[c] = 1.4826 * mad / math.sqrt(6.0)
    return np.maximum(result, 1e-9)


def start_velocity(recording: Recording) -> FloatArray:
    """Per sample the velocity to start a segment from: measured, or from the positions.

    A driver that differences its encoder reports velocities far noisier than a
    Savitzky-Golay derivative of the positions; one that reports its estimator's (or the
    twin's exact) velocity beats any filter, which lags and rounds at every command step
    (a sawtooth of residuals at segment boundaries that the start-state projection removes
    to first order only). Per joint, the one that agrees better with the positions: the
    rms of ``q[k+1] - q[k] - dt (v[k] + v[k+1]) / 2``; the measured one only when it is at
    most half the filtered one's.
    """
    filtered = smooth(recording).velocity
    period = recording.period
    intact = slice(None) if recording.intact is None else recording.intact[:-1]

    def mismatch(velocity: FloatArray) -> FloatArray:  # on intervals without a lost sample
        step = np.diff(recording.position, axis=0) - period * 0.5 * (velocity[1:]
                                                                     + velocity[:-1])
        result: FloatArray = np.sqrt(np.mean(step[intact] ** 2, axis=0))
        return result

    measured_better = mismatch(recording.velocity) <= 0.5 * mismatch(filtered)
    # A filtered speed near 0 may be a stuck joint (exactly 0 lets it stick); a measured
    # one is what the joint did.
    filtered = np.where(np.abs(filtered) < STICK_SPEED, 0.0, filtered)
    velocity: FloatArray = np.where(measured_better, recording.velocity, filtered)
    return velocity


def delayed(held: FloatArray, steps: float) -> FloatArray:
    """Return the voltages of each integration step with the commands ``steps`` steps later.

    A fraction of a step is the mean over the step: part the old voltage, part the new one
    (so the cost is smooth in the delay). Before the first row, the first row's voltage.
    """
    whole = math.floor(steps)
    fraction = steps - whole
    index = np.arange(len(held)) - whole
    later: FloatArray = (1.0 - fraction) * held[np.clip(index, 0, len(held) - 1)] \
        + fraction * held[np.clip(index - 1, 0, len(held) - 1)]
    return later


class Segments:
    """The multiple-shooting problem: segments of recordings simulated from measured states."""

    def __init__(self, recordings: Sequence[Recording], options: FitOptions,
                 use_current: bool, shift: float = 0.0) -> None:
        """Cut ``recordings`` into segments, the first starting ``shift`` segments in."""
        period = recordings[0].period
        for rec in recordings:
            if abs(rec.period - period) > 1e-3 * period:
                raise IdentifyError(f'{rec.name}: sampled every {rec.period:.6g} s, the first '
                                    f'bag every {period:.6g} s: use bags of one rate')
        per_sample = round(period / options.integration_step)
        if per_sample < 1 or abs(per_sample * options.integration_step - period) > 1e-3 * period:
            raise IdentifyError(f'sample period {period:.6g} s is not a whole number of '
                                f'integration steps of {options.integration_step:g} s')
        self.step = period / per_sample
        self.period = period
        #: Residuals are block means of this many samples (``FitOptions.residual_period``).
        self.block = max(1, round(options.residual_period / period))
        length = max(2, round(options.segment / period))
        length = max(length - length % self.block, self.block)
        self.sample_steps = np.arange(length + 1) * per_sample
        starts, tables, positions, currents, owners, times = [], [], [], [], [], []
        for index, rec in enumerate(recordings):
            velocity = start_velocity(rec)
            held = np.repeat(rec.voltage, per_sample, axis=0)
            if rec.voltage_source == COMMANDED:
                held = delayed(held, options.command_delay / self.step)
            for s in range(round(shift * length), len(rec.time) - length, length):
                if rec.intact is not None and not rec.intact[s:s + length].all():
                    continue  # the recorder lost a message in it
                current0 = rec.current[s] if rec.current is not None else np.zeros(3)
                starts.append(np.concatenate((rec.position[s], velocity[s], current0)))
                tables.append(held[s * per_sample:(s + length) * per_sample])
                positions.append(rec.position[s:s + length + 1])
                if rec.current is not None:
                    currents.append(rec.current[s:s + length + 1])
                owners.append(index)
                times.append(rec.time[s:s + length + 1])
        if not starts:
            raise IdentifyError(f'recordings shorter than one segment ({options.segment} s)')
        self.starts = np.array(starts)
        self.tables = np.array(tables)
        self.position = np.array(positions)
        self.current = np.array(currents) if use_current else None
        self.owner = np.array(owners)
        self.time = np.array(times)
        self.names = [rec.name for rec in recordings]

    def thinned(self, every: int) -> Segments:
        """Return a copy with every ``every``-th segment only (cheaper, to start on)."""
        thin = copy.copy(self)
        for name in ('starts', 'tables', 'position', 'owner', 'time'):
            setattr(thin, name, getattr(self, name)[::every])
        thin.current = None if self.current is None else self.current[::every]
        return thin

    def per_sample(self) -> Segments:
        """Return a copy whose residuals are the samples themselves (blocks of one)."""
        fine = copy.copy(self)
        fine.block = 1
        return fine

    def blocks(self, values: FloatArray) -> FloatArray:
        """Block means (S, n / block, 3) of per-sample ``values`` (S, n, 3) after the start."""
        count, samples = values.shape[0], values.shape[1] - 1
        result: FloatArray = values[:, 1:].reshape(count, samples // self.block, self.block,
                                                   values.shape[2]).mean(axis=2)
        return result

    @property
    def block_count(self) -> int:
        """Residual blocks per segment and channel."""
        return (len(self.sample_steps) - 1) // self.block

    @property
    def count(self) -> int:
        """Number of segments."""
        return len(self.starts)

    @property
    def simulated_seconds(self) -> float:
        """Simulated seconds of one evaluation of every segment."""
        return float(self.count * (self.sample_steps[-1] * self.step))

    def simulate(self, params: Sequence[PlantParams],
                 offsets: Sequence[FloatArray] | None = None) -> FloatArray:
        """Simulate every segment for each parameter set: (len(params), S, n, 9).

        :param offsets: per parameter set, a (9,) change of every segment's start state.
        """
        count = self.count
        batch = [p for p in params for _ in range(count)]
        starts = np.tile(self.starts, (len(params), 1))
        if offsets is not None:
            starts += np.repeat(np.asarray(offsets), count, axis=0)
        tables = np.tile(self.tables, (len(params), 1, 1))
        states = run_from(batch, starts, tables, self.sample_steps, self.step)
        result: FloatArray = states.reshape(len(params), count, *states.shape[1:])
        return result

    def predictions(self, states: FloatArray) -> list[Prediction]:
        """Measured and simulated samples per recording (``states``: (S, n, 9))."""
        result = []
        for index, name in enumerate(self.names):
            rows = self.owner == index
            if not rows.any():
                continue
            current = None if self.current is None else self.current[rows]
            result.append(Prediction(
                name, self.time[rows], self.position[rows], states[rows, :, 0:3], current,
                None if current is None else states[rows, :, 6:9]))
        return result


def channel_stats(predictions: Sequence[Prediction]) -> ChannelStats:
    """Per-joint rms and fit percentage over ``predictions`` (segment starts excluded)."""
    def stats(measured: FloatArray, simulated: FloatArray) -> tuple[FloatArray, FloatArray]:
        error = (simulated[:, 1:] - measured[:, 1:]).reshape(-1, 3)
        values = measured[:, 1:].reshape(-1, 3)
        rms = np.sqrt(np.mean(error ** 2, axis=0))
        spread = np.linalg.norm(values - values.mean(axis=0), axis=0)
        fit = 100.0 * (1.0 - np.linalg.norm(error, axis=0) / np.maximum(spread, 1e-300))
        return rms, fit

    position = np.concatenate([p.position for p in predictions])
    simulated = np.concatenate([p.simulated_position for p in predictions])
    position_rms, position_fit = stats(position, simulated)
    current_rms = current_fit = None
    if all(p.current is not None and p.simulated_current is not None for p in predictions):
        current_rms, current_fit = stats(
            np.concatenate([p.current for p in predictions if p.current is not None]),
            np.concatenate([p.simulated_current for p in predictions
                            if p.simulated_current is not None]))
    return ChannelStats(position_rms, current_rms, position_fit, current_fit)


class Problem:
    """Free parameters as relative values, and the weighted residuals of the segments."""

    def __init__(self, base: PlantParams, names: Sequence[str], segments: Segments,
                 noise_position: FloatArray, noise_current: FloatArray | None) -> None:
        self.base = base
        self.names = list(names)
        self.segments = segments
        flat = to_flat(base)
        self.base_values = np.array([float(flat[n]) for n in self.names])
        # Fs >= Fc: with both free, static friction is fitted as Coulomb friction plus an
        # excess >= 0 (variable = excess / scale), so the bound keeps the order.
        self.excess: dict[int, tuple[int, float]] = {}
        for k, name in enumerate(self.names):
            joint, _, field = name.partition('.')
            if field == 'static_friction' and f'{joint}.coulomb_friction' in self.names:
                c = self.names.index(f'{joint}.coulomb_friction')
                self.excess[k] = (c, max(self.base_values[k] - self.base_values[c],
                                         0.1 * self.base_values[k]))
        self.noise_position = noise_position
        self.noise_current = noise_current
        # Block means of white noise shrink by sqrt(block): weights keep their unit variance.
        root = math.sqrt(segments.block)
        self.weights_position = root / noise_position
        self.weights_current = None if noise_current is None else root / noise_current
        self._measured: list[FloatArray] | None = None
        self.evaluations = 0
        self.simulated_seconds = 0.0
        self._cache: tuple[FloatArray, FloatArray, tuple[FloatArray, FloatArray]] | None = None
        self._frozen: tuple[FloatArray, FloatArray] | None = None

    def values(self, relative: FloatArray) -> FloatArray:
        """Return the free parameters' values at the variables ``relative``."""
        values: FloatArray = relative * self.base_values
        for k, (c, scale) in self.excess.items():
            values[k] = values[c] + relative[k] * scale
        return values

    def variables(self, values: FloatArray) -> FloatArray:
        """Return the variables of ``values`` (a static friction below Coulomb's: excess 0)."""
        relative: FloatArray = values / self.base_values
        for k, (c, scale) in self.excess.items():
            relative[k] = max(values[k] - values[c], 0.0) / scale
        return relative

    def value_gradient(self) -> FloatArray:
        """``d values / d variables`` (constant: the map is linear)."""
        gradient: FloatArray = np.diag(self.base_values)
        for k, (c, scale) in self.excess.items():
            gradient[k, :] = 0.0
            gradient[k, c], gradient[k, k] = self.base_values[c], scale
        return gradient

    def params_at(self, relative: FloatArray) -> PlantParams:
        """Return the parameters with the free ones at the variables ``relative``."""
        return self.params_with(self.values(relative))

    def params_with(self, free_values: FloatArray) -> PlantParams:
        """Return the base parameters with the free ones at ``free_values``."""
        flat = to_flat(self.base)
        values = dict(zip(self.names, free_values.tolist(), strict=True))
        for joint in JOINT_NAMES:
            # The model requires Fc <= Fs: a fitted Coulomb friction above lifts Fs with it.
            static, coulomb = f'{joint}.static_friction', f'{joint}.coulomb_friction'
            fs = values.get(static, flat[static])
            fc = values.get(coulomb, flat[coulomb])
            if fc > fs:
                values[static] = fc
            com, length = f'{joint}.com_distance', f'{joint}.length'
            values[com] = min(values.get(com, flat[com]), values.get(length, flat[length]))
        try:
            return from_flat(values, self.base)
        except ParameterError as error:
            raise IdentifyError(f'the fit reached invalid parameters: {error}') from None

    def segment_residuals(self, states: FloatArray) -> FloatArray:
        """Weighted residuals of one simulation of all segments: (S, channels * n * 3)."""
        seg = self.segments
        if self._measured is None:
            self._measured = [seg.blocks(seg.position)]
            if seg.current is not None:
                self._measured.append(seg.blocks(seg.current))
        parts = [(seg.blocks(states[:, :, 0:3]) - self._measured[0]) * self.weights_position]
        if seg.current is not None and self.weights_current is not None:
            parts.append((seg.blocks(states[:, :, 6:9]) - self._measured[1])
                         * self.weights_current)
        result: FloatArray = np.stack(parts, axis=1).reshape(seg.count, -1)
        return result

    def _run(self, relatives: Sequence[FloatArray],
             offsets: Sequence[FloatArray] | None = None) -> FloatArray:
        self.evaluations += len(relatives)
        self.simulated_seconds += len(relatives) * self.segments.simulated_seconds
        return self.segments.simulate([self.params_at(r) for r in relatives], offsets)

    def _projected(self, raw: FloatArray, projector: tuple[FloatArray, FloatArray]
                   ) -> FloatArray:
        sensitivity, gram = projector
        fit = np.einsum('ska,sk->sa', sensitivity, raw)[..., None]
        coefficients = np.linalg.solve(gram, fit)[..., 0]
        result: FloatArray = (raw - np.einsum('ska,sa->sk', sensitivity, coefficients)).ravel()
        return result

    def residuals(self, relative: FloatArray) -> FloatArray:
        """Weighted residuals at ``relative``, each segment's start-state error projected out.

        The measured start of a segment is off by the encoder's quantisation and the
        velocity estimate's noise; the residual directions such errors cause (from six runs
        with the start positions and velocities nudged) are removed segment by segment, so
        they are not mistaken for parameter errors (variable projection).
        """
        if self._frozen is not None:
            raw = self.segment_residuals(self._run([relative])[0])
            result = self._projected(raw, self._frozen)
            self._cache = (relative.copy(), result, self._frozen)
            return result
        nudges = [*(_START_NUDGE[0] * e for e in np.eye(9)[0:3]),
                  *(_START_NUDGE[1] * e for e in np.eye(9)[3:6])]
        states = self._run([relative] * 7, [np.zeros(9), *nudges])
        raw = self.segment_residuals(states[0])
        sensitivity = np.stack([(self.segment_residuals(states[1 + a]) - raw)
                                / _START_NUDGE[a // 3] for a in range(6)], axis=-1)
        gram = np.einsum('ska,skb->sab', sensitivity, sensitivity) \
            + 1e-9 * np.eye(6)[None] * np.einsum('ska,ska->s', sensitivity,
                                                  sensitivity)[:, None, None]
        projector = (sensitivity, gram)
        result = self._projected(raw, projector)
        self._cache = (relative.copy(), result, projector)
        return result

    def corrected_states(self, relative: FloatArray) -> FloatArray:
        """Return the simulated segments (S, n, 9), corrected to their best start states.

        Positions and currents as the projection of :meth:`residuals` on every sample leaves
        them: what the twin predicts when its start is not off by the encoder and the
        velocity filter.
        """
        seg = self.segments.per_sample()
        fine = _carry(self, self.names, seg)
        states = fine._run([relative])[0].copy()
        blocks = fine.residuals(relative).reshape(seg.count, -1, seg.block_count, 3)
        states[:, 1:, 0:3] = seg.position[:, 1:] + blocks[:, 0] / fine.weights_position
        if seg.current is not None and fine.weights_current is not None:
            states[:, 1:, 6:9] = seg.current[:, 1:] + blocks[:, 1] / fine.weights_current
        self.evaluations, self.simulated_seconds = fine.evaluations, fine.simulated_seconds
        result: FloatArray = states
        return result

    def freeze(self, relative: FloatArray) -> None:
        """Keep the start-state directions of ``relative`` for the following evaluations.

        They change little with the parameters; frozen, an evaluation is one run instead of
        seven.
        """
        self._frozen = None
        self._at(relative)
        assert self._cache is not None
        self._frozen = self._cache[2]

    def misfit(self, relative: FloatArray) -> float:
        """Return the rms of the weighted residuals at ``relative``, in noise floors.

        (With the start-state directions of ``relative`` itself, unfrozen: misfits of
        different starts compare on the same footing.)
        """
        self._frozen = None
        residuals = self.residuals(relative)
        return math.sqrt(float(residuals @ residuals) / residuals.size)

    def _at(self, relative: FloatArray) -> tuple[FloatArray, tuple[FloatArray, FloatArray]]:
        if self._cache is None or not np.array_equal(self._cache[0], relative):
            self.residuals(relative)
        assert self._cache is not None
        return self._cache[1], self._cache[2]

    def jacobian(self, relative: FloatArray) -> FloatArray:
        """Forward-difference Jacobian of :meth:`residuals`, the runs in one batch."""
        r0, projector = self._at(relative)
        states = self._run([relative + _RELATIVE_STEP * e for e in np.eye(len(relative))])
        columns = [(self._projected(self.segment_residuals(states[k]), projector)
                    - r0) / _RELATIVE_STEP for k in range(len(relative))]
        return np.stack(columns, axis=1)

    def central_jacobian(self, relative: FloatArray) -> FloatArray:
        """Central-difference Jacobian (exact degeneracies stay degenerate), one batch."""
        _, projector = self._at(relative)
        steps = _RELATIVE_STEP * np.eye(len(relative))
        states = self._run([*(relative + steps), *(relative - steps)])
        n = len(relative)
        columns = [(self._projected(self.segment_residuals(states[k]), projector)
                    - self._projected(self.segment_residuals(states[n + k]), projector))
                   / (2 * _RELATIVE_STEP) for k in range(n)]
        return np.stack(columns, axis=1)


def integrated_time(series: FloatArray) -> float:
    """Return ``1 + 2 sum rho_k`` of (M, n) series, summed until rho first drops below 0.05."""
    x = series - series.mean(axis=1, keepdims=True)
    n = x.shape[1]
    spectrum = np.fft.rfft(x, 2 * n, axis=1)
    acf = np.fft.irfft(spectrum * np.conj(spectrum), axis=1)[:, :n].mean(axis=0)
    if acf[0] <= 0.0:
        return 1.0
    rho = acf / acf[0]
    below = np.flatnonzero(rho < 0.05)
    cut = int(below[0]) if below.size else n
    return float(max(1.0, 1.0 + 2.0 * np.sum(rho[1:cut])))


def _series(problem: Problem, residuals: FloatArray) -> FloatArray:
    seg = problem.segments
    n = seg.block_count
    channels = residuals.size // (seg.count * n * 3)
    blocks = residuals.reshape(seg.count, channels, n, 3)
    series: FloatArray = blocks.transpose(0, 1, 3, 2).reshape(-1, n)
    return series


def covariance(problem: Problem, jac: FloatArray, residuals: FloatArray) -> FloatArray:
    """Covariance of the relative values (module docstring), the larger of two estimates.

    ``s^2 tau (J^T J)^-1``, and the segment-clustered sandwich
    ``(J^T J)^-1 (sum_s J_s^T r_s r_s^T J_s) (J^T J)^-1``, which also holds when the
    residuals are correlated within a segment or the misfit differs between segments.
    """
    m, p = jac.shape
    # Each segment's six start-state directions were projected out: as many fewer degrees.
    s2 = float(residuals @ residuals) / max(m - p - 6 * problem.segments.count, 1)
    tau = integrated_time(_series(problem, residuals))
    inverse = np.linalg.pinv(jac.T @ jac, rcond=1e-12, hermitian=True).astype(np.float64)
    count = problem.segments.count
    scores = np.einsum('skp,sk->sp', jac.reshape(count, -1, p), residuals.reshape(count, -1))
    clusters = count / max(count - 1, 1)  # small-sample correction of the sandwich
    sandwich: FloatArray = clusters * inverse @ (scores.T @ scores) @ inverse
    plain = s2 * tau * inverse
    ratio = np.diag(sandwich) / np.maximum(np.diag(plain), 1e-300)
    return sandwich if float(np.mean(ratio)) > 1.0 else plain


def select_free(names: Sequence[str], jac: FloatArray) -> tuple[list[int], list[int]]:
    """Return (kept, dropped) column indices of ``jac``, tried in order (module docstring)."""
    kept: list[int] = []
    basis = np.zeros((jac.shape[0], 0))
    for k in range(len(names)):
        norm = float(np.linalg.norm(jac[:, k]))
        if norm == 0.0:
            continue
        column = jac[:, k] / norm
        outside = column - basis @ (basis.T @ column)
        if np.linalg.norm(outside) >= MIN_INDEPENDENCE:
            kept.append(k)
            basis = np.column_stack((basis, outside / np.linalg.norm(outside)))
    return kept, [k for k in range(len(names)) if k not in kept]


def mimicry(names: Sequence[str], jac: FloatArray, kept: Sequence[int], k: int) -> str:
    """Describe the combination of kept parameters whose effect is closest to column ``k``."""
    column = jac[:, k]
    if not kept or not np.any(column):
        return 'no effect on the recorded data'
    basis = jac[:, list(kept)]
    coefficients, *_ = np.linalg.lstsq(basis, column, rcond=None)
    projection = basis @ coefficients
    correlation = float(projection @ column / max(
        float(np.linalg.norm(projection) * np.linalg.norm(column)), 1e-300))
    terms = sorted(zip(coefficients, [names[i] for i in kept], strict=True),
                   key=lambda t: -abs(t[0]))[:3]
    combination = ' '.join(f'{c:+.2f} {n}' for c, n in terms if abs(c) > 1e-3)
    return (f'acts like {combination or "nothing kept"} (relative changes; correlation '
            f'{correlation:.3f})')


def candidates(base: PlantParams, moving: NDArray[np.bool_]) -> list[str]:
    """Return the default candidates: :data:`CANDIDATE_FIELDS` of the joints that move."""
    flat = to_flat(base)
    return [f'{joint}.{f}' for joint, moves in zip(JOINT_NAMES, moving, strict=True) if moves
            for f in CANDIDATE_FIELDS if float(flat[f'{joint}.{f}']) > 0.0]


def check_free(names: Sequence[str], base: PlantParams, moving: NDArray[np.bool_]) -> None:
    """Refuse names that are not freeable parameters, are 0, or belong to a still joint.

    :raises IdentifyError: naming the first bad one.
    """
    flat = to_flat(base)
    for name in names:
        joint, _, field = name.partition('.')
        if joint not in JOINT_NAMES or field not in FREEABLE_FIELDS:
            raise IdentifyError(f'--free {name}: not a parameter that can be fitted (one of '
                                f'<joint>.{{{",".join(FREEABLE_FIELDS)}}})')
        if float(flat[name]) <= 0.0:
            raise IdentifyError(f'--free {name}: its base value is 0; give it a value in '
                                '--params first')
        if not moving[JOINT_NAMES.index(joint)]:
            raise IdentifyError(f'--free {name}: the {joint} never moves in the bags, so its '
                                'parameters cannot be identified')


def identify(recordings: Sequence[Recording], base: PlantParams,
             free: Sequence[str] | None = None, options: FitOptions | None = None,
             log: Callable[[str], None] = lambda _: None) -> tuple[FitResult, Problem]:
    """Fit the twin to ``recordings`` (module docstring); ``free`` None: the default set.

    :raises IdentifyError: for unusable input.
    """
    options = options or FitOptions()
    moving = np.any([rec.moving() for rec in recordings], axis=0)
    use_current = all(rec.current is not None for rec in recordings)
    noise_position = np.max([noise_floor(rec.position) for rec in recordings], axis=0)
    noise_current = (np.max([noise_floor(rec.current) for rec in recordings
                             if rec.current is not None], axis=0) if use_current else None)
    segments = Segments(recordings, options, use_current)
    warnings: list[str] = [f'{joint} never moves in the bags: its parameters are not '
                           'identified' for joint, moves in zip(JOINT_NAMES, moving,
                                                                 strict=True) if not moves]
    chosen = list(free) if free is not None else candidates(base, moving)
    if free is not None:
        check_free(chosen, base, moving)
    # The coarse fit runs on short segments: far from the optimum, a long horizon makes the
    # cost a narrow curved valley (stick-slip, the masses' coupling) that trf crawls along.
    short = Segments(recordings, dataclasses.replace(
        options, segment=options.segment / COARSE_SHORTENING), use_current)
    every = max(1, round(short.simulated_seconds / COARSE_SECONDS))
    problem = Problem(base, chosen, short.thinned(every), noise_position, noise_current)
    commanded = any(rec.voltage_source == COMMANDED for rec in recordings)
    delay: tuple[float, float] | None = None
    smoothed = [smooth(rec) for rec in recordings]
    start = problem.variables(problem.values(
        linear_start(base, chosen, smoothed, problem.params_at)))
    log(f'linear start from the regressor: {len(chosen)} parameters')
    dropped_notes: dict[str, str] = {}
    if free is None:
        dropped_notes.update({f'{joint}.{field}': note for joint, moves in
                              zip(JOINT_NAMES, moving, strict=True) if moves
                              for field, note in NOT_DEFAULT.items()})
        # At the base values, not the linear start: the regressor's clip may put a rod's
        # centre of mass on its fold (l / sqrt(12), where it moves the link as its mass
        # does): on a live bag the ankle's at 1.007 times the fold, and the ankle's centre
        # of mass, dropped as a combination of its mass, kept the fit 90 floors off.
        jac = problem.central_jacobian(problem.variables(problem.base_values.copy()))
        kept, dropped = select_free(chosen, jac)
        for k in dropped:
            dropped_notes[chosen[k]] = mimicry(chosen, jac, kept, k)
        log(f'identifiable from these bags: {len(kept)} of {len(chosen)} candidates')
        carried = _carry(problem, [chosen[k] for k in kept], problem.segments)
        start = carried.variables(problem.values(start)[kept])
        problem = carried
    names = problem.names
    end = 'nothing to fit: every parameter is fixed'
    chosen_start, start_count = '', 0
    if names:
        # Restarted from the next start while the coarse fit does not explain the bags or
        # stopped at its evaluation limit (then where it stopped says nothing of its basin).
        tried: list[CoarseEnd] = []
        for tried_start in starts(problem, start):
            tried.append(coarse_fit(problem, tried_start, options.max_evaluations))
            log(f'coarse fit on {problem.segments.count} segments of '
                f'{options.segment / COARSE_SHORTENING:g} s from {tried_start.label}'
                f'{" (inertia first)" if tried_start.inertia_first else ""}: residuals '
                f'{tried[-1].misfit:.3g} times their noise floor, '
                + (f'converged in {tried[-1].evaluations} evaluations' if tried[-1].converged
                   else f'stopped at its limit of {options.max_evaluations} evaluations'))
            if tried[-1].explains:
                break
        # The lowest residuals go on: a start that crawled (the static frictions' cost is
        # not smooth) may be nearer the truth than one converged in a minimum of its own.
        best = min(tried, key=lambda end: end.misfit)
        chosen_start, relative, start_count = best.start.label, best.point, len(tried)
        log(f'going on from {chosen_start} ({start_count} of {len(starts(problem, start))} '
            'starts tried)')
        pinned = _at_bound(problem, relative)
        if pinned.any():  # a bound, not the data, decided it: keep its base value
            for k in np.flatnonzero(pinned).tolist():
                dropped_notes[names[k]] = BOUND_NOTE
            values = problem.values(relative)[~pinned]
            names = [n for n, p in zip(names, pinned, strict=True) if not p]
            problem = _carry(problem, names, problem.segments)
            relative = problem.variables(values)
        if commanded and names:  # the delay, then the coarse fit again at that delay
            options = dataclasses.replace(options, command_delay=command_delay(
                problem, relative, recordings, options, use_current, every))
            log(f'command-to-application delay (no applied voltages in the bags): '
                f'{1e3 * options.command_delay:.2f} ms')
            segments = Segments(recordings, options, use_current)
            problem = _carry(problem, names, _short(recordings, options, use_current, every))
            relative = _solve(problem, relative, options.max_evaluations).x
        problem = _carry(problem, names, segments)
        end = 'nothing left to fit: every free parameter ran to its bound'
    if names:
        solution = _solve(problem, relative, options.final_evaluations)
        relative, residuals, jac, steps, contraction, stalled = finish(
            problem, solution.x, solution.jac, problem.residuals(solution.x),
            max(FINISH_STEPS, options.final_evaluations - solution.nfev))
        if commanded:
            cov, delay_sigma = _with_delay(problem, relative, jac, residuals, recordings,
                                           options, use_current)
            delay = (options.command_delay, delay_sigma)
            log(f'command-to-application delay: {1e3 * delay[0]:.2f} +- '
                f'{1e3 * delay[1]:.2f} ms (its uncertainty is in every sigma)')
        else:
            cov = covariance(problem, jac, residuals)
        bias = discretization_bias(problem, relative, jac, residuals, options, recordings,
                                   use_current)
        spread = segmentation_spread(problem, relative, options, recordings, use_current)
        statistical = np.diag(cov).copy()
        cov = cov + np.diag(bias ** 2 + spread ** 2)
        remaining, *_ = np.linalg.lstsq(jac, -residuals, rcond=None)
        end = fit_end(solution.nfev + steps, names, remaining / _sigmas(relative, cov),
                      stalled)
        # The values are as far from the optimum as the steps still to come would move
        # them: the next one, and after it as many as the last steps' contraction says
        # (a geometric series; the forward-difference Jacobian across stick-slip events
        # makes the steps shrink by a factor, not quadratically).
        remaining = remaining / (1.0 - min(contraction, MAX_CONTRACTION))
        cov = cov + np.diag(remaining ** 2)
        misfit = math.sqrt(float(residuals @ residuals) / residuals.size)
        if misfit > MAX_MISFIT:  # the model at these values does not explain the bags
            cov = cov * misfit ** 2
            log(f'the twin does not reproduce the training bags: residuals {misfit:.3g} times '
                'their noise floor (a local minimum of the fit or a model error); every '
                'sigma widened as much')
        log(widening(statistical, {'the start states (segments shifted by half)': spread,
                                   'the discretization (half the step)': bias,
                                   'the steps still to come': remaining.astype(np.float64)}))
    else:
        relative = np.zeros(0)
        cov = np.zeros((0, 0))
    log(end)
    gradient = problem.value_gradient()
    cov = gradient @ cov @ gradient.T
    fitted = problem.values(relative)
    sigma = np.maximum(np.sqrt(np.abs(np.diag(cov))), RESOLUTION * np.abs(fitted))
    estimates: list[Estimate] = []
    accepted = fitted.copy()
    bounded = _at_bound(problem, relative) if names else np.zeros(0, dtype=np.bool_)
    for k, name in enumerate(names):
        value = float(fitted[k])
        good = bool(0.0 < sigma[k] <= MAX_SIGMA * abs(value)) and not bounded[k]
        note = '' if good else BOUND_NOTE if bounded[k] else \
            f'relative uncertainty {sigma[k] / abs(value):.0%}: base kept'
        if not good:
            accepted[k] = problem.base_values[k]
        estimates.append(Estimate(name, value, float(sigma[k]),
                                  float(problem.base_values[k]), good, note))
    flat_base = to_flat(base)
    still = [f'{joint}.{field}' for joint, moves in zip(JOINT_NAMES, moving, strict=True)
             if not moves for field in CANDIDATE_FIELDS if free is None]
    dropped_notes.update({name: 'its joint never moves in the bags' for name in still})
    estimates += [Estimate(name, float(flat_base[name]), math.inf, float(flat_base[name]),
                           False, note) for name, note in dropped_notes.items()]
    warnings += _correlations(names, cov)
    warnings += [f'{name} not identified: {note}' for name, note in dropped_notes.items()
                 if name not in still]
    params = problem.params_with(accepted) if names else base
    result = FitResult(params, tuple(estimates), tuple(warnings), noise_position,
                       noise_current, problem.evaluations, problem.simulated_seconds, delay,
                       chosen_start, start_count)
    return result, problem


#: Delays tried for the commands of a bag without applied voltages, in sample periods.
DELAY_GRID: Final = (-1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0)


def _short(recordings: Sequence[Recording], options: FitOptions, use_current: bool,
           every: int) -> Segments:
    """Return the coarse fit's segments: :data:`COARSE_SHORTENING` times shorter, thinned."""
    return Segments(recordings, dataclasses.replace(
        options, segment=options.segment / COARSE_SHORTENING), use_current).thinned(every)


def command_delay(problem: Problem, relative: FloatArray, recordings: Sequence[Recording],
                  options: FitOptions, use_current: bool, every: int) -> float:
    """Return the command-to-application delay, s, that fits the coarse segments best.

    A bag without the driver's applied voltages holds the commands where the recorder heard
    them; the driver applied them later (a tick, a busy executor). The cost at the coarse
    fit's values over :data:`DELAY_GRID`, refined by a parabola through the best three.
    """
    period = problem.segments.period
    delays = period * np.array(DELAY_GRID)
    costs = []
    for delay in delays:
        trial = _carry(problem, problem.names, _short(
            recordings, dataclasses.replace(options, command_delay=float(delay)), use_current,
            every))
        residuals = trial.residuals(relative)
        costs.append(float(residuals @ residuals))
        problem.evaluations, problem.simulated_seconds = (trial.evaluations,
                                                          trial.simulated_seconds)
    best = int(np.argmin(costs))
    if 0 < best < len(delays) - 1:
        c0, c1, c2 = costs[best - 1:best + 2]
        curvature = c0 - 2.0 * c1 + c2
        if curvature > 0.0:
            half = (delays[best + 1] - delays[best]) * 0.5
            return float(delays[best] + half * (c0 - c2) / curvature)
    return float(delays[best])


def _with_delay(problem: Problem, relative: FloatArray, jac: FloatArray,
                residuals: FloatArray, recordings: Sequence[Recording], options: FitOptions,
                use_current: bool) -> tuple[FloatArray, float]:
    """Covariance of the free parameters with the delay as one more unknown; delay sigma, s.

    The delay's Jacobian column (in sample periods) by a forward difference of a tenth of a
    period; the parameters' block of the joint covariance carries the delay's uncertainty.
    """
    period = problem.segments.period
    step = 0.1 * period
    later = _carry(problem, problem.names, Segments(recordings, dataclasses.replace(
        options, command_delay=options.command_delay + step), use_current))
    column = (later.residuals(relative) - residuals) / (step / period)
    problem.evaluations, problem.simulated_seconds = later.evaluations, later.simulated_seconds
    joint = covariance(problem, np.column_stack((jac, column)), residuals)
    return joint[:-1, :-1], float(math.sqrt(abs(joint[-1, -1]))) * period


#: The fit counts as converged when one more Gauss-Newton step would move every value by
#: less than this many of its standard uncertainties.
CONVERGED_STEP: Final = 0.1
#: Gauss-Newton steps after trf on all segments, at least (more when trf left some of its
#: evaluations, ``--evaluations``, unused). In the curved valley of the masses
#: and centres of mass trf's steps shrink until scipy's tolerances hold 0.2 % short of the
#: optimum (sigmas of 0.01 %: the knee mass at 17 sigma on a live bag); a full step, kept
#: only when it lowers the cost, crosses the valley.
FINISH_STEPS: Final = 4
#: The steps' contraction counted at most (the steps to come at most 10 times the next).
MAX_CONTRACTION: Final = 0.9


def finish(problem: Problem, relative: FloatArray, jac: FloatArray, residuals: FloatArray,
           steps: int) -> tuple[FloatArray, FloatArray, FloatArray, int, float, bool]:
    """Take up to ``steps`` Gauss-Newton steps from ``relative``.

    Each step is kept when it lowers the cost (inside the bounds), and the steps end once
    the next one would move every value by less than :data:`CONVERGED_STEP` sigma.

    :return: the variables, their residuals and Jacobian, the evaluations made, the
        contraction (the next step's length over the last step's, 0 without a step taken),
        and whether a step no longer lowered the cost (the data and the arithmetic allow
        no closer values).
    """
    lower, upper = _bounds(problem)
    evaluations = 0
    taken = 0.0
    stalled = False
    step, *_ = np.linalg.lstsq(jac, -residuals, rcond=None)
    for _ in range(steps):
        sigma = _sigmas(relative, covariance(problem, jac, residuals))
        if np.all(np.abs(step) < CONVERGED_STEP * sigma):
            break
        trial = np.clip(relative + step, lower, upper)
        trial_residuals = problem.residuals(trial)
        evaluations += 1
        if float(trial_residuals @ trial_residuals) >= float(residuals @ residuals):
            stalled = True
            break
        relative, residuals, taken = trial, trial_residuals, float(np.linalg.norm(step))
        jac = problem.jacobian(relative)
        step, *_ = np.linalg.lstsq(jac, -residuals, rcond=None)
    contraction = float(np.linalg.norm(step)) / taken if taken > 0.0 else 0.0
    return relative, residuals, jac, evaluations, contraction, stalled


#: A model-error term is named in the output when it widens some sigma by more than this.
NOTABLE_WIDENING: Final = 1.1


def widening(statistical: FloatArray, terms: dict[str, FloatArray]) -> str:
    """Say in one line which measured model-error terms widened the statistical sigmas.

    :param statistical: per parameter the residuals' variance (relative values).
    :param terms: per term its standard deviation per parameter, added in quadrature.
    """
    base = np.sqrt(np.maximum(statistical, 1e-300))
    parts = []
    for name, term in terms.items():
        ratio = np.sqrt(statistical + term ** 2) / base
        largest = int(np.argmax(ratio))
        if ratio[largest] > NOTABLE_WIDENING:
            parts.append(f'{name} up to {ratio[largest]:.3g}x')
    if not parts:
        return 'sigmas: from the residuals\' statistics (no model-error term adds 10 %)'
    return ('sigmas: from the residuals\' statistics, widened by measured model errors: '
            + ', '.join(parts))


def _sigmas(relative: FloatArray, cov: FloatArray) -> FloatArray:
    """Return the variables' standard uncertainties, none below the fit's :data:`RESOLUTION`."""
    floor = RESOLUTION * np.maximum(np.abs(relative), 1.0)
    sigmas: FloatArray = np.maximum(np.sqrt(np.abs(np.diag(cov))), floor)
    return sigmas


def fit_end(evaluations: int, names: Sequence[str], remaining: FloatArray,
            stalled: bool) -> str:
    """Say in one line how the fit on all segments ended.

    :param evaluations: runs of every segment the fit on all segments took.
    :param remaining: the next Gauss-Newton step, in standard uncertainties per parameter.
    :param stalled: a Gauss-Newton step no longer lowered the cost.
    """
    largest = int(np.argmax(np.abs(remaining)))
    moving = float(abs(remaining[largest]))
    if moving < CONVERGED_STEP:
        return (f'fit converged after {evaluations} evaluations on all segments (one more step '
                f'would move every value by less than {max(moving, 0.01):.2g} sigma)')
    if stalled:
        return (f'fit ended after {evaluations} evaluations on all segments where a full '
                'Gauss-Newton step no longer lowers the cost: the values are final within '
                f'their sigmas, which include that step ({names[largest]} {moving:.2g} sigma)')
    return (f'fit stopped at its evaluation limit ({evaluations} on all segments) before '
            f'converging: one more step would move {names[largest]} by {moving:.2g} sigma, so '
            'each sigma includes that step (the values may be off by as much); give '
            '--evaluations more (each costs one run of every segment) for final values')


def segmentation_spread(problem: Problem, relative: FloatArray, options: FitOptions,
                        recordings: Sequence[Recording], use_current: bool) -> FloatArray:
    """How far the optimum moves with the segments shifted by half a segment (relative).

    Every segment starts from a measured state (quantised positions, filtered velocities,
    a slow joint taken as stuck); the projection removes such errors to first order only,
    and what is left is the same at every evaluation: a bias that no residual statistics
    show (masses and centres of mass 0.2-0.6 % off, 10x their Jacobian sigma, with or
    without current noise, at either integration step). Other start states give another
    such error: one Gauss-Newton step from the optimum on the shifted segments measures
    the difference, added to the uncertainty like the discretization error.
    """
    shifted = _carry(problem, problem.names, Segments(recordings, options, use_current,
                                                      shift=0.5))
    residuals = shifted.residuals(relative)
    step, *_ = np.linalg.lstsq(shifted.jacobian(relative), -residuals, rcond=None)
    problem.evaluations, problem.simulated_seconds = (shifted.evaluations,
                                                      shifted.simulated_seconds)
    spread: FloatArray = np.abs(step)
    return spread


def discretization_bias(problem: Problem, relative: FloatArray, jac: FloatArray,
                        residuals: FloatArray, options: FitOptions,
                        recordings: Sequence[Recording], use_current: bool) -> FloatArray:
    """How far the optimum would move with half the integration step (relative values).

    One Gauss-Newton step from the optimum on the residuals of the finer integration: the
    model's own discretization error, added to the statistical uncertainty (RK4's error at
    ``h`` is 16/15 of the difference between ``h`` and ``h / 2``). Measured against the
    recording: a recording made by this very integration (the twin at the same step,
    residuals of 1e-13 rad at the truth) holds no such error, and there the finer model is
    the one that is off. The term is dropped when the finer model, each moved by its own
    Gauss-Newton step, fits the recording worse by more than noise can make it (3 standard
    deviations of the cross term of the noise with the difference); a robot (continuous
    time) is fitted better by the finer model.
    """
    finer = Segments(recordings, dataclasses.replace(
        options, integration_step=problem.segments.step / 2), use_current)
    fine = Problem(problem.base, problem.names, finer, problem.noise_position,
                   problem.noise_current)
    difference = residuals - fine.residuals(relative)
    shift, *_ = np.linalg.lstsq(jac, difference, rcond=None)
    problem.evaluations += fine.evaluations
    problem.simulated_seconds += fine.simulated_seconds
    # Both residuals after their own step, projected off the Jacobian's columns.
    unexplained = difference - jac @ shift
    rest, *_ = np.linalg.lstsq(jac, residuals, rcond=None)
    projected = residuals - jac @ rest
    norm = float(np.linalg.norm(unexplained))
    worse = norm ** 2 - 2.0 * float(projected @ unexplained)  # finer misfit minus this one's
    bias: FloatArray = np.abs(shift) * 16.0 / 15.0 * float(worse <= 6.0 * norm)
    return bias


def _solve(problem: Problem, start: FloatArray, evaluations: int) -> Any:
    lower, upper = _bounds(problem)
    margin = 0.01 * (upper - lower)
    if np.any((start < lower) | (start > upper)):  # a linear start outside: from inside
        start = np.clip(start, lower + margin, upper - margin)
    problem.freeze(start)
    return least_squares(problem.residuals, start, jac=problem.jacobian,
                         bounds=(lower, upper), method='trf', x_scale=1.0,
                         max_nfev=evaluations, xtol=1e-6, ftol=1e-6, gtol=1e-8)


#: Fields the regressor estimates from accelerations (noisy; clipped to 0.5-2 times the
#: base). On two live bags of the twin moved 20-30 % its Coulomb and static friction came out
#: within 12 %, its motor circuit within 7 %, its masses and centres of mass 4-175 % off.
_INERTIAL_FIELDS: Final = ('mass', 'com_distance', 'inertia')


@dataclass(frozen=True)
class Start:
    """A start of the coarse fit: its name in the output, its variables, and how it goes on."""

    label: str
    point: FloatArray
    #: Fit the link inertias first with the rest held at the start (:func:`coarse_fit`).
    inertia_first: bool


def starts(problem: Problem, linear: FloatArray) -> list[Start]:
    """Return the coarse fit's starts in the order tried, duplicates dropped.

    The coarse fit goes on to the next while its residuals exceed :data:`RESTART_MISFIT`
    noise floors (it does not explain the bags) or it stopped at its evaluation limit
    (:attr:`CoarseEnd.explains`), and keeps the start whose fit has the lowest residuals.

    The regressor's linear start (exact equations for friction and the motor circuit, the
    masses and centres of mass from filtered accelerations), fitted inertia first; the base
    values (the params files: the datasheet); and the linear start with the masses and
    centres of mass at their base values.
    """
    base = problem.variables(problem.base_values.copy())
    mixed = linear.copy()
    for k, name in enumerate(problem.names):
        if name.partition('.')[2] in _INERTIAL_FIELDS:
            mixed[k] = base[k]
    found: list[Start] = []
    for start in (Start('the linear start', linear, True), Start('the base values', base, False),
                  Start('the linear start with base masses', mixed, False)):
        if not any(np.array_equal(start.point, other.point) for other in found):
            found.append(start)
    return found


@dataclass(frozen=True)
class CoarseEnd:
    """Where the coarse fit from one start ended."""

    start: Start
    point: FloatArray
    #: The rms of the weighted residuals there, in noise floors (:meth:`Problem.misfit`).
    misfit: float
    #: Whether trf met its tolerances (else it stopped at its evaluation limit).
    converged: bool
    #: trf's evaluations in its last stage.
    evaluations: int

    @property
    def explains(self) -> bool:
        """Converged within :data:`RESTART_MISFIT`: the fit may go on from here."""
        return self.converged and self.misfit <= RESTART_MISFIT


def coarse_fit(problem: Problem, start: Start, evaluations: int) -> CoarseEnd:
    """Return where the coarse fit from ``start`` ends, at most ``evaluations`` per stage.

    Inertia first: the masses, centres of mass and link inertias alone, the friction and
    the motor circuit held at the start's values, then every free parameter from there.
    From the regressor's values all at once, trf ended in a local minimum on each of five
    live bags (25-6630 noise floors: the inertial guesses far off, the friction pulled away
    to make up for them, on one the knee's static friction to 2.37 times the truth, every
    other parameter within 6.3 %); in two stages it reached the truth's
    basin on each (below 1e-3 floors). Not for the base values, whose friction and motor
    circuit are 20-30 % off there: the inertias fitted to them end far away.
    """
    point = start.point
    inertial = [k for k, name in enumerate(problem.names)
                if name.partition('.')[2] in _INERTIAL_FIELDS]
    if start.inertia_first and 0 < len(inertial) < len(problem.names):
        held = Problem(problem.params_at(point), [problem.names[k] for k in inertial],
                       problem.segments, problem.noise_position, problem.noise_current)
        found = _solve(held, np.ones(len(inertial)), evaluations).x
        problem.evaluations += held.evaluations
        problem.simulated_seconds += held.simulated_seconds
        values = problem.values(point)
        values[inertial] = held.values(found)
        point = problem.variables(values)
    solution = _solve(problem, point, evaluations)
    return CoarseEnd(start, solution.x, problem.misfit(solution.x), solution.status > 0,
                     int(solution.nfev))


def _carry(problem: Problem, names: list[str], segments: Segments) -> Problem:
    new = Problem(problem.base, names, segments, problem.noise_position,
                  problem.noise_current)
    new.evaluations, new.simulated_seconds = problem.evaluations, problem.simulated_seconds
    return new


def _at_bound(problem: Problem, relative: FloatArray) -> NDArray[np.bool_]:
    """Per variable, whether it ended on its bound (trf stays inside: within :data:`AT_BOUND`).

    A static friction's excess over Coulomb friction at 0 is a value (``Fs = Fc``), and the
    coarse fit passes there on its way: not a bound.
    """
    lower, upper = _bounds(problem)
    lower[list(problem.excess)] = -np.inf
    pinned: NDArray[np.bool_] = (relative <= lower + AT_BOUND) | (relative >= upper - AT_BOUND)
    return pinned


def _bounds(problem: Problem) -> tuple[FloatArray, FloatArray]:
    lower = np.full(len(problem.names), _BOUNDS[0])
    upper = np.full(len(problem.names), _BOUNDS[1])
    flat = to_flat(problem.base)
    for k, name in enumerate(problem.names):
        joint, _, field = name.partition('.')
        if k in problem.excess:
            lower[k], upper[k] = 0.0, 20.0
        if field == 'com_distance':
            length = float(flat[f'{joint}.length'])
            upper[k] = min(upper[k], length / problem.base_values[k])
            if float(flat[f'{joint}.inertia']) == 0.0 and f'{joint}.inertia' not in problem.names:
                # A rod (inertia m l^2 / 12 about its centre) moves as m c and
                # m (c^2 + l^2 / 12) say: c and l^2 / (12 c), with m c the same, give the
                # same motion and currents. The centre beyond l / sqrt(12) is the rod's.
                lower[k] = max(lower[k], length / math.sqrt(12.0) / problem.base_values[k])
    return lower, upper


def _correlations(names: Sequence[str], cov: FloatArray) -> list[str]:
    if not len(names):
        return []
    scale = np.sqrt(np.abs(np.diag(cov)))
    corr = cov / np.maximum(np.outer(scale, scale), 1e-300)
    found = []
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            if abs(corr[a, b]) > CORRELATION_WARNING:
                found.append(f'{names[a]} and {names[b]} are hard to separate '
                             f'(correlation {corr[a, b]:+.3f}): only their combination is '
                             'well determined')
    return found

