"""
`vibration-shaping tune`: identify the modes of a running system and apply them.

One tune cycle moves the chosen joints together, entirely through ROS (tools/live.py), against
a running trajectory_generator and a response topic (sensor_msgs/JointState, `position` = the
signal: flexible_axis_sim's ~/deflection by default, or an accelerometer-like topic with
--signal acceleration):
  1. waits until every joint of the generator rests (its joint_trajectory stream) and the
     response is still;
  2. before: moves each chosen joint by --amplitude with the generator's parameters and
     measures the residual and the settle time on the response;
  3. excites: --excitations moves back and forth on ~/excitation_goal, which the generator
     plans unshaped and time-optimal (they excite the modes most); after each, the free decay
     is recorded for --window s, or less once it has died out, never less than the band needs;
  4. identifies each joint's modes from its free-decay windows (core/free_decay.py cuts them
     at the rests of the recorded setpoints; core/identification.py), at most --max-modes
     (default: as many as the generator has for the joint) within --band. A refused
     identification applies nothing: exit status 1 with the joint and the reason;
  5. once no joint of the generator moves, sets the chosen joints' frequencies_hz and
     damping_ratios with one set_parameters_atomically call;
  6. after: the move of step 2 again (or its mirror image, the same for a linear plant),
     measured the same way, beside the settle time the identified model predicts for it;
  7. keeps the new parameters if that move settled, no later than before (they are then
     verified; --write-yaml OUT saves them), else restores the old ones (exit status 1);
  8. moves the joints back to where they started.

Parameters never change while a joint of the generator moves (its setpoint stream at rest, and
no goal of the cycle in flight: sent, not refused, its plan not yet over on the response).
Ctrl-C leaves the generator as it was, or with verified parameters. It takes effect once no
motion of the cycle is in flight (a move in progress ends first; a second Ctrl-C does not
wait): before step 5 nothing has changed; from step 5 until the verification passed, the old
parameters are restored once the joints rest (at once after a second Ctrl-C: the generator
applies parameters to the next goal from rest only, never to a motion in progress). Exit
status 1 after an interruption.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import math
from pathlib import Path
import signal
import threading
from typing import Any, Dict, List, Mapping, Optional, Sequence, TextIO, Tuple

from .arguments import check_positive, names, UsageError
from .identify import band, write_parameter_yaml
from .live import (
    columns_of,
    Interrupted,
    is_still,
    measure,
    MoveRefused,
    NodeError,
    Run,
    Session,
    start_move,
    TOLERANCE,
    wait_still,
)

AMPLITUDE = 0.5
"""Default move of each joint (its unit)."""
EXCITATIONS = 3
"""Default number of excitation moves (free-decay windows)."""
WINDOW_S = 3.0
"""Default longest free-decay window (s)."""
MAX_WAIT_S = 30.0
"""Default longest wait for the response to settle or be still (s)."""
VERIFY_MARGIN = 0.02
"""The new parameters pass if the verification settles within (1 + this) x the baseline's."""
DISCOVERY_TIMEOUT_S = 30.0
_NS = 1_000_000_000


@dataclass(frozen=True)
class TuneOptions:
    """What one tune cycle does (see the module docstring; units: s, Hz, the joint's unit)."""

    joints: Tuple[str, ...]
    generator: str = '/trajectory_generator'
    response: str = '/flexible_axis_sim/deflection'
    signal: str = 'position'
    amplitude: float = AMPLITUDE
    excitations: int = EXCITATIONS
    window_s: float = WINDOW_S
    band: Optional[Tuple[float, float]] = None  # None: the identification's default band
    max_modes: Optional[int] = None  # None: the joint's current count (at least 1)
    tolerance: float = TOLERANCE
    max_wait_s: float = MAX_WAIT_S
    write_yaml: Optional[Path] = None


@dataclass
class TuneResult:
    """What a tune cycle found and did (figures per joint name)."""

    before: Optional[Run] = None
    after: Optional[Run] = None
    old_modes: Dict[str, List[Any]] = field(default_factory=dict)  # Mode per joint
    identified: Dict[str, Any] = field(default_factory=dict)  # Identification per joint
    applied: bool = False  # the new parameters are (or were) in the generator
    verified: bool = False
    # settle times the identified model predicts for the before and after moves
    predicted_before: Dict[str, float] = field(default_factory=dict)
    predicted: Dict[str, float] = field(default_factory=dict)
    windows: Dict[str, int] = field(default_factory=dict)
    moves: Dict[str, Dict[str, Tuple[float, float]]] = field(default_factory=dict)
    # 'before' and 'after': joint -> (start, goal) of that move
    config: Any = None  # the GeneratorConfig with the identified modes


class TuneError(RuntimeError):
    """A tune cycle that could not finish; the message says why and what the generator has."""


# ---------------------------------------------------------------------------------------------
# command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the tune options."""
    from ..core.identification import DEFAULT_BAND, SIGNALS

    parser.add_argument('--joints', required=True, type=names,
                        help='comma-separated joints to tune (moved together)')
    parser.add_argument('--generator', default='/trajectory_generator',
                        help='fully qualified name of the trajectory_generator node '
                             '(default /trajectory_generator)')
    parser.add_argument('--response-topic', default='/flexible_axis_sim/deflection',
                        help='sensor_msgs/JointState whose position is the measured signal '
                             '(default /flexible_axis_sim/deflection)')
    parser.add_argument('--signal', choices=SIGNALS, default='position',
                        help='what the response is: position (a deflection) or acceleration')
    parser.add_argument('--amplitude', type=float, default=AMPLITUDE,
                        help=f'move of each joint, in its unit (default {AMPLITUDE:g})')
    parser.add_argument('--excitations', type=int, default=EXCITATIONS,
                        help=f'unshaped excitation moves, one free-decay window each (default '
                             f'{EXCITATIONS})')
    parser.add_argument('--window', type=float, default=WINDOW_S,
                        help=f'longest free decay recorded after each excitation, s (default '
                             f'{WINDOW_S:g})')
    parser.add_argument('--band', type=band, default=None, metavar='FMIN:FMAX',
                        help=f'FMIN:FMAX, the natural frequencies looked for, Hz (default '
                             f'{DEFAULT_BAND[0]:g}:{DEFAULT_BAND[1]:g})')
    parser.add_argument('--max-modes', type=int, default=None,
                        help="most modes per joint (default: as many as the generator's "
                             'parameters have, at least 1)')
    parser.add_argument('--tolerance', type=float, default=TOLERANCE,
                        help=f"settle tolerance in the response's unit (default {TOLERANCE:g})")
    parser.add_argument('--max-wait', type=float, default=MAX_WAIT_S,
                        help=f'longest wait for a move to settle or the response to be still, s '
                             f'(default {MAX_WAIT_S:g})')
    parser.add_argument('--write-yaml', type=Path, default=None, metavar='OUT',
                        help='write the verified modes as a parameter file fragment')


def options_from_args(args: argparse.Namespace) -> TuneOptions:
    """Check the parsed options (UsageError) and return them as TuneOptions."""
    from ..core.identification import DEFAULT_BAND, MIN_PERIODS

    if not args.joints:
        raise UsageError('--joints names no joint')
    if len(set(args.joints)) != len(args.joints):
        raise UsageError(f'--joints names a joint twice: {",".join(args.joints)}')
    for option, value in (('--amplitude', args.amplitude), ('--window', args.window),
                          ('--tolerance', args.tolerance), ('--max-wait', args.max_wait)):
        check_positive(option, value)
    if args.excitations < 1:
        raise UsageError(f'--excitations must be >= 1, got {args.excitations}')
    if args.max_modes is not None and args.max_modes < 1:
        raise UsageError(f'--max-modes must be >= 1, got {args.max_modes}')
    low = (args.band or DEFAULT_BAND)[0]
    if args.window < MIN_PERIODS / low:
        raise UsageError(f'--window {args.window:g} s is shorter than {MIN_PERIODS:g} periods '
                         f"of the band's lower edge {low:g} Hz: give at least "
                         f'{MIN_PERIODS / low:.3g} s, or raise --band')
    return TuneOptions(joints=tuple(args.joints), generator=args.generator,
                       response=args.response_topic, signal=args.signal,
                       amplitude=args.amplitude, excitations=args.excitations,
                       window_s=args.window, band=args.band, max_modes=args.max_modes,
                       tolerance=args.tolerance, max_wait_s=args.max_wait,
                       write_yaml=args.write_yaml)


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """Run one tune cycle; RuntimeError (exit status 1) when it cannot finish."""
    tune(options_from_args(args), out)


# ---------------------------------------------------------------------------------------------
# the cycle


def tune(options: TuneOptions, out: TextIO, context=None,
         session: Optional[Session] = None) -> TuneResult:
    """
    Run one tune cycle (module docstring) on ROS; return what it found and did.

    `context`: an initialised rclpy Context, or None for one of its own (on ROS_DOMAIN_ID).
    `session`: a running Session of the caller's to run on instead (made with setpoints=True,
    for options.generator and options.response): one process then spins one node, not two
    competing for the interpreter. Raises TuneError with the reason when the cycle cannot
    finish (the generator is then left with its old parameters).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    if session is not None:
        if (session.generator, session.response) != (options.generator, options.response) \
                or not session.streams_setpoints:
            raise ValueError('the session must stream the setpoints of options.generator and '
                             'subscribe options.response')
        return _Cycle(options, session, out).run()
    own = context is None
    if own:
        context = rclpy.Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        session = Session(context, options.generator, options.response, name='vibration_tune',
                          setpoints=True)
        try:
            return _Cycle(options, session, out).run()
        finally:
            session.close()
    finally:
        if own:
            rclpy.try_shutdown(context=context)


class _Interrupts:
    """Counts SIGINTs while installed (main thread only: elsewhere Ctrl-C is not seen)."""

    def __init__(self) -> None:
        self.count = 0
        self._previous = None

    def __enter__(self) -> '_Interrupts':
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._on_signal)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)

    def _on_signal(self, signum, frame) -> None:
        self.count += 1


class _Cycle:
    """One tune cycle on a Session (module docstring, steps 1 to 8)."""

    def __init__(self, options: TuneOptions, session: Session, out: TextIO) -> None:
        self.options = options
        self.session = session
        self.out = out
        self.result = TuneResult()
        self.values: Dict[str, Any] = {}  # the generator's parameters before the cycle
        self.config = None  # GeneratorConfig of those values
        self.new_config = None  # GeneratorConfig with the identified modes
        self.starts: Dict[str, float] = {}
        self.ends: Dict[str, float] = {}  # the other end of each joint's moves
        self.at_start = True
        self.decays: List[Tuple[int, int]] = []  # excitations: start, end of the window (ns)

    def say(self, text: str) -> None:
        self.out.write(f'tune: {text}\n')
        self.out.flush()

    # ---- the steps ------------------------------------------------------------------------

    def run(self) -> TuneResult:
        session = self.session
        previous = session.stop_requested  # the caller's, when the session is the caller's
        with _Interrupts() as interrupts:
            # Ctrl-C once: stop when no motion of ours is in flight; twice: stop now.
            session.stop_requested = lambda: interrupts.count > 1 or (
                interrupts.count > 0 and not session.goal_in_flight())
            try:
                self._connect()
                self._cycle()
            except Interrupted:
                session.stop_requested = lambda: interrupts.count > 1
                self._interrupted()
            except BaseException:
                session.stop_requested = lambda: interrupts.count > 1
                if self.result.applied and not self.result.verified:
                    self._restore('the cycle failed')
                raise
            finally:
                session.stop_requested = previous
        return self.result

    def _connect(self) -> None:
        session = self.session
        if not session.spin_until(
                lambda: (len(session.samples) > 10 and session.setpoints and session.diagnostics
                         and session.excitation_pub.get_subscription_count() > 0
                         and session.goal_pub.get_subscription_count() > 0
                         and session.parameters.services_are_ready()),
                DISCOVERY_TIMEOUT_S):
            missing = [what for what, ok in (
                (f'samples on {self.options.response}', len(session.samples) > 10),
                (f'setpoints of {self.options.generator}', bool(session.setpoints)),
                (f'/diagnostics of {self.options.generator}', bool(session.diagnostics)),
                (f'{self.options.generator}/excitation_goal (a generator without it is too '
                 'old to tune)', session.excitation_pub.get_subscription_count() > 0),
                (f'the parameter services of {self.options.generator}',
                 session.parameters.services_are_ready())) if not ok]
            raise TuneError(f'nothing heard within {DISCOVERY_TIMEOUT_S:g} s: '
                            f'{"; ".join(missing)}')
        from ..nodes.parameters import generator_config_from_values, generator_parameter_names

        generator_names = list(session.get_parameters(['joint_names'])['joint_names'] or [])
        unknown = [j for j in self.options.joints if j not in generator_names]
        if unknown:
            raise TuneError(f'{self.options.generator} has no joint {", ".join(unknown)} (it has '
                            f'{", ".join(generator_names)})')
        try:
            columns_of(session, self.options.joints)
        except NodeError as error:
            raise TuneError(str(error)) from None
        self.values = session.get_parameters(generator_parameter_names(generator_names))
        self.config = generator_config_from_values(self.values)
        scheduled = [j for j in self.options.joints if self.config.joint(j).schedule is not None]
        if scheduled:
            raise TuneError(f'{", ".join(scheduled)}: the modes follow a frequency schedule '
                            '(frequencies_hz is its base, the modes at one pose are not): '
                            'tune identifies one pose, not a schedule')
        self.result.old_modes = {j: list(self.config.joint(j).modes) for j in self.options.joints}
        self.say(f'{self.options.generator}: profile {self.config.profile}, shaper '
                 f'{self.config.shaper}; response {self.options.response} '
                 f'({self.options.signal})')

    def _cycle(self) -> None:
        options, result = self.options, self.result
        self._wait_rest('before the first move')
        self._choose_moves()
        still = options.tolerance / 10
        if not wait_still(self.session, still, options.max_wait_s, names=options.joints):
            self.say(f'the response still exceeds {still:g}: it adds to the first move')
        result.before = self._measure('before')
        for k in range(1, options.excitations + 1):
            self._excite(k)
        identified = self._identify()
        self._wait_rest('before changing parameters')
        new_values = self._new_values(identified)
        result.applied = True  # from the request on: should it be lost, restoring is harmless
        refused = self.session.set_parameters(new_values)
        if refused:
            result.applied = False
            raise TuneError(f'{options.generator} refused the identified modes ({refused}); '
                            'its parameters are unchanged')
        self.say('applied with set_parameters_atomically: ' + '; '.join(
            f'{name} = [{", ".join(f"{v:.6g}" for v in value)}]'
            for name, value in new_values.items()))
        self._wait_rest('before the verification move')
        if not wait_still(self.session, still, options.max_wait_s, names=options.joints):
            self.say(f'the response still exceeds {still:g}: it adds to the verification move')
        result.after = self._measure('after')
        result.config = self.new_config
        result.predicted_before = self._predicted(identified, self.config, 'before')
        result.predicted = self._predicted(identified, self.new_config, 'after')
        before, after = result.before, result.after
        result.verified = after.settled and (
            not before.settled or after.settle_s <= before.settle_s * (1.0 + VERIFY_MARGIN))
        self.out.write('\n' + report(result, options) + '\n\n')
        if not result.verified:
            self._restore('the verification move did not settle sooner than before')
            self._go_home()
            raise TuneError('the identified modes did not shorten the settle time; the old '
                            'parameters are back')
        self.say('verified: the new parameters stay')
        if options.write_yaml is not None:
            write_parameter_yaml(
                options.write_yaml, {joint: (identified[joint], []) for joint in options.joints},
                f'`vibration-shaping tune` of {options.generator} ({options.response}, '
                f'{options.signal}), verified')
            self.say(f'wrote {options.write_yaml}')
        self._go_home()

    def _choose_moves(self) -> None:
        session = self.session
        positions = dict(zip(session.setpoint_names, session.setpoints[-1][1]))
        for joint in self.options.joints:
            limits = self.config.joint(joint).limits
            start = positions[joint]
            for end in (start + self.options.amplitude, start - self.options.amplitude):
                try:
                    limits.check_position(end)
                    break
                except ValueError:
                    end = None
            if end is None:
                raise TuneError(f'{joint} at {start:.6g} cannot move by {self.options.amplitude:g}'
                                ' either way within its position bounds: lower --amplitude')
            self.starts[joint], self.ends[joint] = start, end
            modes = ', '.join(f'{m.frequency_hz:g} Hz z {m.damping:g}'
                              for m in self.result.old_modes[joint]) or 'none'
            self.say(f'{joint}: moves between {start:.6g} and {end:.6g}; modes in the generator: '
                     f'{modes}')

    def _targets(self) -> List[float]:
        """Return the other end of every joint's moves (they alternate between the two ends)."""
        self.at_start = not self.at_start
        side = self.starts if self.at_start else self.ends
        return [side[joint] for joint in self.options.joints]

    def _measure(self, label: str) -> Run:
        run = Run(label)
        starts = self.starts if self.at_start else self.ends
        targets = self._targets()
        self.result.moves[label] = {joint: (starts[joint], target)
                                    for joint, target in zip(self.options.joints, targets)}
        try:
            measure(self.session, run, targets, (), self.options.max_wait_s,
                    self.options.joints, self.options.tolerance)
        except MoveRefused as error:
            raise TuneError(str(error)) from None
        settled = '' if run.settled else ' (not settled: longer than that)'
        self.say(f'{label}: ' + '; '.join(
            f'{joint} move {run.durations[joint]:.3f} s, residual {run.residuals[joint]:.4g}, '
            f'settle {run.settles[joint]:.3f} s' for joint in self.options.joints) + settled)
        return run

    def _excite(self, k: int) -> None:
        from ..core.identification import MIN_PERIODS

        options, session = self.options, self.session
        self._wait_rest(f'before excitation {k}')
        try:
            move = start_move(session, self._targets(), options.joints, excitation=True,
                              label=f'excitation {k}')
        except MoveRefused as error:
            raise TuneError(f'{error}; the parameters are unchanged') from None
        end_ns = move.end_ns
        longest = int(options.window_s * _NS)
        shortest = int(min(options.window_s, 1.2 * MIN_PERIODS / self._band()[0]) * _NS)
        columns = columns_of(session, options.joints)
        still = options.tolerance / 10

        def recorded() -> bool:
            if not session.samples:
                return False
            newest = session.samples[-1][0] - end_ns
            return newest >= longest or (newest >= shortest
                                         and is_still(session, still, columns))

        if not session.spin_until(recorded, move.duration_s + options.window_s + 10.0):
            raise TuneError(f'excitation {k}: the response stopped coming; the parameters are '
                            'unchanged')
        self.decays.append((move.goal_ns, session.samples[-1][0]))
        self.say(f'excitation {k}/{options.excitations}: move {move.duration_s:.3f} s, free '
                 f'decay recorded for {(session.samples[-1][0] - end_ns) / _NS:.2f} s')

    def _band(self) -> Tuple[float, float]:
        from ..core.identification import DEFAULT_BAND

        return self.options.band or DEFAULT_BAND

    def _identify(self) -> Dict[str, Any]:
        from ..core.free_decay import free_decay_windows, rests_after_motion
        from ..core.identification import (identify, IdentificationError, MIN_PERIODS,
                                           MIN_SAMPLES)

        options = self.options
        setpoints = list(self.session.setpoints)  # the session's thread appends meanwhile
        samples = list(self.session.samples)
        names = self.session.setpoint_names
        origin = setpoints[0][0]
        setpoint_times = [(stamp - origin) / _NS for stamp, *_ in setpoints]
        response_times = [(stamp - origin) / _NS for stamp, _ in samples]
        identified, refusals = {}, []
        for joint, column in zip(options.joints, columns_of(self.session, options.joints)):
            j = names.index(joint)
            rests = rests_after_motion(setpoint_times, [p[j] for _, p, _, _ in setpoints],
                                       [v[j] for _, _, v, _ in setpoints],
                                       [a[j] for _, _, _, a in setpoints])
            # the joint's rest that follows each excitation (a joint may stop before the move's
            # slowest joint does), up to the end of its window
            chosen = []
            for goal_ns, last_ns in self.decays:
                begin, last = (goal_ns - origin) / _NS, (last_ns - origin) / _NS
                chosen += [(start, min(stop, last)) for start, stop in rests
                           if begin < start < last][-1:]
            decays = free_decay_windows(response_times, [v[column] for _, v in samples],
                                        chosen, min_duration=MIN_PERIODS / self._band()[0],
                                        min_samples=MIN_SAMPLES)
            for reason in decays.skipped:
                self.say(f'{joint}: a window is skipped: {reason}')
            max_modes = options.max_modes or max(1, len(self.result.old_modes[joint]))
            self.result.windows[joint] = len(decays.windows)
            try:
                if not decays.windows:
                    raise IdentificationError('no free-decay window after the excitations'
                                              + (f' ({"; ".join(decays.skipped)})'
                                                 if decays.skipped else ''))
                identified[joint] = identify(list(decays.windows), signal=options.signal,
                                             band=self._band(), max_modes=max_modes)
            except IdentificationError as error:
                refusals.append(f'{joint}: {error}')
                continue
            found = identified[joint]
            for reason in found.skipped:
                self.say(f'{joint}: left out {reason}')
            self.say(f'{joint}: identified {len(found.modes)} mode(s) from {found.windows} '
                     f'window(s), SNR {found.snr_db:.0f} dB: ' + describe_modes(found.modes))
        self.result.identified = identified
        if refusals:
            self._go_home()
            raise TuneError('identification refused, nothing applied: ' + '; '.join(refusals))
        return identified

    def _new_values(self, identified: Mapping[str, Any]) -> Dict[str, Any]:
        from ..nodes.parameters import (generator_config_from_values, joint_parameter,
                                        ParameterError)

        new_values = {}
        for joint in self.options.joints:
            modes = identified[joint].modes
            new_values[joint_parameter(joint, 'frequencies_hz')] = [m.frequency_hz
                                                                    for m in modes]
            new_values[joint_parameter(joint, 'damping_ratios')] = [m.damping for m in modes]
        try:
            self.new_config = generator_config_from_values({**self.values, **new_values})
        except ParameterError as error:
            self._go_home()
            raise TuneError(f'the identified modes do not suit the generator ({error}); '
                            'nothing applied') from None
        return new_values

    def _predicted(self, identified: Mapping[str, Any], config: Any,
                   move: str) -> Dict[str, float]:
        """
        Settle times the identified model predicts for the `move` ('before', 'after').

        The move is planned as the generator plans it with `config`: the old parameters for
        the before move, the new ones for the after move.
        """
        from ..core.flexible_axis import FlexibleAxis
        from ..core.metrics import settle_time

        if self.options.signal != 'position':
            return {}
        predicted = {}
        for joint in self.options.joints:
            start, goal = self.result.moves[move][joint]
            motion = config.planners[joint].plan(start, goal, 0.0)
            axis = FlexibleAxis.from_modes([m.mode() for m in identified[joint].modes])
            predicted[joint] = settle_time(axis, motion, self.options.tolerance)
        return predicted

    # ---- rest, restore, home ----------------------------------------------------------------

    def _at_rest(self) -> bool:
        """Whether no goal of ours is in flight and the latest setpoint holds every joint."""
        setpoints = self.session.setpoints
        return (not self.session.goal_in_flight() and bool(setpoints)
                and not any(setpoints[-1][2]) and not any(setpoints[-1][3]))

    def _wait_rest(self, when: str) -> None:
        count = len(self.session.setpoints)
        remaining = float(self.session.diagnostics.get('remaining_s', '0') or 0)
        if not self.session.spin_until(lambda: len(self.session.setpoints) > count
                                       and self._at_rest(),
                                       remaining + self.options.max_wait_s):
            raise TuneError(f'{self.options.generator} kept moving {when} (another client?)')

    def _go_home(self) -> None:
        """Move the joints back to where the cycle found them (not measured)."""
        if self.at_start:
            return
        self._wait_rest('before the move back')
        start_move(self.session, self._targets(), self.options.joints, label='back')
        self._wait_rest('after the move back')

    def _restore(self, why: str) -> None:
        """Put the old modes back once the generator rests (unless interrupted twice)."""
        session = self.session
        old = {name: self.values[name] for name in self.values
               if name.startswith('joints.') and name.rsplit('.', 1)[1] in (
                   'frequencies_hz', 'damping_ratios')
               and name.split('.')[1] in self.options.joints}
        try:
            self._wait_rest('before restoring the parameters')
        except Interrupted:
            self.say('interrupted again: restoring the parameters without waiting for rest')
        except TuneError as error:
            self.say(f'{error}: restoring the parameters anyway')
        session.stop_requested = lambda: False
        refused = session.set_parameters(old)
        if refused:
            raise TuneError(f'{why}, and restoring the old parameters failed ({refused}): set '
                            'them by hand: ' + '; '.join(f'{k} = {v}' for k, v in old.items()))
        self.result.applied = False
        self.say(f'{why}: the old parameters are back (' + '; '.join(
            f'{k} = {v}' for k, v in old.items()) + ')')

    def _interrupted(self) -> None:
        result = self.result
        if result.applied and not result.verified:
            self._restore('interrupted')
            raise TuneError('interrupted (Ctrl-C): the old parameters are back')
        if result.verified:
            raise TuneError('interrupted (Ctrl-C): the verified parameters stay')
        raise TuneError('interrupted (Ctrl-C): the parameters are unchanged')


# ---------------------------------------------------------------------------------------------
# output


def describe_modes(modes: Sequence[Any]) -> str:
    """'2.1003 Hz (+-0.0004) z 0.0250 (+-0.0003), ...' of IdentifiedMode objects."""
    return ', '.join(f'{m.frequency_hz:.5g} Hz (+-{m.frequency_std_hz:.2g}) z {m.damping:.4g} '
                     f'(+-{m.damping_std:.2g}), share {m.share:.2f}' for m in modes)


def report(result: TuneResult, options: TuneOptions) -> str:
    """Return the before/after table of a tune cycle as text."""
    unit = "the response's unit" if options.signal == 'position' else 'its unit'
    lines = [f'Tune of {", ".join(options.joints)}: the same move before and after '
             f'(tolerance {options.tolerance:g} in {unit}; measured through ROS from the goal)',
             f'{"joint":<16}{"":<8}{"move (s)":>10}{"residual":>12}{"settle (s)":>12}'
             f'{"model (s)":>11}  modes (Hz, damping)',
             '-' * 100]
    for joint in options.joints:
        for label, run, modes in (('before', result.before, result.old_modes.get(joint, ())),
                                  ('after', result.after, [
                                      m.mode() for m in result.identified[joint].modes]
                                      if joint in result.identified else ())):
            if run is None:
                continue
            settle = run.settles.get(joint, math.nan)
            settle_text = f'{settle:.3f}' if run.settled else f'> {settle:.1f}'
            model = (result.predicted if label == 'after' else result.predicted_before).get(joint)
            model_text = f'{model:.3f}' if model is not None else ''
            lines.append(f'{joint if label == "before" else "":<16}{label:<8}'
                         f'{run.durations.get(joint, math.nan):>10.3f}'
                         f'{run.residuals.get(joint, math.nan):>12.4g}'
                         f'{settle_text:>12}{model_text:>11}  '
                         + ', '.join(f'{m.frequency_hz:.5g} {m.damping:.4g}' for m in modes))
    return '\n'.join(lines)
