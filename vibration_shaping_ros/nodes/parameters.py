"""
ROS parameters <-> core objects, shared by the trajectory_generator and flexible_axis_sim nodes.

The joint description (the same for both nodes, usually in a ``/**`` YAML section)::

    joint_names: [shoulder, elbow]
    joints:
      elbow:
        frequencies_hz: [6.0, 17.5]     # parallel arrays: one entry per mode
        damping_ratios: [0.03, 0.08]
        max_velocity: 1.5               # generator only (with_limits=True)
        max_acceleration: 4.0
        max_jerk: 40.0
        min_position: -2.5              # optional
        max_position: 2.5               # optional
      shoulder:
        frequencies_hz: [2.5]
        # optional frequency schedule (both nodes): at each position of the scheduling
        # joint (here the elbow; '' or absent: the joint's own position) a factor on every
        # mode's frequency (or one per mode, row-major: P x K values), piecewise linear,
        # clamped beyond the end points; frequency_scale_dampings (optional, P or P x K
        # values) the same for the damping ratios. The simulator's plant follows it; the
        # generator plans the joint for it (scheduled_planner below)
        frequency_scale_joint: elbow
        frequency_scale_positions: [-2.5, 0.0, 2.5]
        frequency_scale_factors: [0.7, 1.0, 0.7]
        ...

The modes, limits and methods are checked by the core constructors (Mode, JointLimits,
MotionPlanner), which raise ValueError with a message; this module checks what only a node has
(rate_hz, profile and shaper names, initial_positions, synchronization, the simulator's
timing and noise), names the parameter at fault (ParameterError) and wires the checks to ROS: at
start-up (declare_* then *_from_node raise ParameterError) and on ``set_parameters``
(ParameterGuard: the change is refused with the reason, or accepted and handed to the node as
a new, fully built configuration).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import PROFILES
from vibration_shaping_ros.core.schedule import FrequencySchedule
from vibration_shaping_ros.core.shapers import SHAPER_NAMES
from vibration_shaping_ros.core.synchronization import check_phase, SYNCHRONIZATIONS
from vibration_shaping_ros.nodes.affinity import check_cpus, usable_cpus

#: Per-joint parameter suffixes (``joints.<name>.<suffix>``).
MODE_KEYS = ('frequencies_hz', 'damping_ratios')
SCHEDULE_KEYS = ('frequency_scale_positions', 'frequency_scale_factors',
                 'frequency_scale_dampings', 'frequency_scale_joint')
LIMIT_KEYS = ('max_velocity', 'max_acceleration', 'max_jerk')
BOUND_KEYS = ('min_position', 'max_position')

#: Profiles the generator knows: the core's, and auto (core/auto.py).
PROFILE_NAMES = PROFILES + ('auto',)

DEFAULT_RATE_HZ = 500.0
DEFAULT_PROFILE = 'damped_jerk'
DEFAULT_SHAPER = 'none'
DEFAULT_AUTO_TOLERANCE = 1e-4
DEFAULT_AUTO_UNCERTAINTY = 0.0
DEFAULT_SYNCHRONIZATION = 'none'

_TYPE_NAMES = {
    Parameter.Type.DOUBLE: 'a double (write 1.0, not 1)',
    Parameter.Type.DOUBLE_ARRAY: 'an array of doubles (write [1.0, 2.0], not [1, 2])',
    Parameter.Type.INTEGER: 'an integer',
    Parameter.Type.STRING: 'a string',
    Parameter.Type.STRING_ARRAY: 'an array of strings',
}


class ParameterError(ValueError):
    """A parameter value the core refused; ``str()`` names the parameter and the reason."""

    def __init__(self, parameter: str, reason: str) -> None:
        super().__init__(f"invalid parameter '{parameter}': {reason}")
        self.parameter = parameter
        self.reason = reason


@dataclass(frozen=True)
class JointConfig:
    """One joint as the parameters describe it (limits is None when not asked for)."""

    name: str
    modes: Tuple[Mode, ...]
    limits: Optional[JointLimits] = None
    schedule: Optional[FrequencySchedule] = None  # None: the modes do not change


@dataclass(frozen=True)
class GeneratorConfig:
    """Everything the trajectory generator plans with; built only from valid values."""

    joints: Tuple[JointConfig, ...]
    rate_hz: float
    profile: str
    shaper: str
    initial_positions: Tuple[float, ...]
    planners: Mapping[str, Any]  # joint -> core MotionPlanner, AutoPlanner or scheduled_planner
    synchronization: str = DEFAULT_SYNCHRONIZATION
    # CPUs of the node's process and of the planner process: the parameter's, or (empty
    # parameter) every CPU the node could use at its start; () only where built by hand
    stream_cpus: Tuple[int, ...] = ()
    planner_cpus: Tuple[int, ...] = ()

    @property
    def joint_names(self) -> Tuple[str, ...]:
        """Joint names in parameter order."""
        return tuple(joint.name for joint in self.joints)

    @property
    def scheduling_joints(self) -> Tuple[str, ...]:
        """Joints whose motion schedules another joint's modes (the planner needs it)."""
        return tuple(dict.fromkeys(joint.schedule.joint for joint in self.joints
                                   if joint.schedule is not None and joint.schedule.joint))

    def joint(self, name: str) -> JointConfig:
        """Return the configuration of joint `name`."""
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise KeyError(name)

    def describe(self) -> str:
        """One line for logs and diagnostics."""
        planners = '; '.join(f'{name}: {planner.describe()}'
                             for name, planner in self.planners.items())
        synchronized = (f' synchronization={self.synchronization}'
                        if self.synchronization != DEFAULT_SYNCHRONIZATION else '')
        return (f'profile={self.profile} shaper={self.shaper} rate_hz={self.rate_hz:g}'
                f'{synchronized} [{planners}]')


# ---------------------------------------------------------------------------------------------
# declaration


def _descriptor(type_: Parameter.Type, description: str, constraints: str = '',
                read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(type=type_.value, description=description,
                               additional_constraints=constraints, read_only=read_only)


def joint_parameter(joint: str, key: str) -> str:
    """Return the full parameter name of `key` for `joint` (``joints.<joint>.<key>``)."""
    return f'joints.{joint}.{key}'


def _declare(node: Node, name: str, type_: Parameter.Type, descriptor: ParameterDescriptor,
             default: Any = None) -> None:
    """Declare one statically typed parameter; a bad override becomes a ParameterError."""
    try:
        node.declare_parameter(name, type_ if default is None else default, descriptor)
    except InvalidParameterTypeException as error:
        raise ParameterError(name, f'must be {_TYPE_NAMES.get(type_, type_.name)}; '
                                   f'got {_override_text(node, name, error)}') from None
    except InvalidParameterValueException as error:
        raise ParameterError(name, str(error)) from None


def _override_text(node: Node, name: str, error: Exception) -> str:
    override = getattr(node, '_parameter_overrides', {}).get(name)
    if override is None:
        return str(error)
    return f'{override.value!r} ({override.type_.name})'


def declare_schedule_parameters(node: Node, joint: str) -> None:
    """
    Declare ``joints.<joint>.frequency_scale_*``: the joint's optional frequency schedule.

    Both nodes declare them (declare_joint_parameters). An array not given is set to an empty
    double array: the get_parameters service answers nothing when one name is unset.
    """
    for key, text, constraints in (
            ('frequency_scale_positions', 'Positions of the scheduling joint (its unit) of the '
             'frequency schedule of joint', 'strictly increasing; empty: no schedule'),
            ('frequency_scale_factors', 'Frequency factors of the schedule of joint',
             'each > 0; one per position (every mode) or positions x modes, row-major; the '
             'modes stay in increasing order of frequency'),
            ('frequency_scale_dampings', 'Damping ratios of the schedule of joint',
             'each in [0, 1); empty (the modes keep theirs), one per position or positions x '
             'modes, row-major')):
        name = joint_parameter(joint, key)
        _declare(node, name, Parameter.Type.DOUBLE_ARRAY,
                 _descriptor(Parameter.Type.DOUBLE_ARRAY, f'{text} {joint}', constraints))
        if _value(node, name) is None:
            node.set_parameters([Parameter(name, Parameter.Type.DOUBLE_ARRAY, [])])
    _declare(node, joint_parameter(joint, 'frequency_scale_joint'), Parameter.Type.STRING,
             _descriptor(Parameter.Type.STRING, f'Joint whose position schedules the '
                         f'frequencies of joint {joint}', "one of joint_names; '' (the "
                         "default): the joint's own position"), default='')


def declare_joint_parameters(node: Node, with_limits: bool = True) -> List[str]:
    """
    Declare ``joint_names`` then, for each name, ``joints.<name>.*``; return the names.

    The per-joint names depend on ``joint_names``, so they can only be declared once it is read;
    ``joint_names`` is therefore read-only. Raises ParameterError.
    """
    _declare(node, 'joint_names', Parameter.Type.STRING_ARRAY, _descriptor(
        Parameter.Type.STRING_ARRAY,
        'Names of the joints, in the order of every published message; each one is '
        'described by the parameters joints.<name>.*',
        'non-empty, unique names; read-only', read_only=True))
    names = [str(name) for name in (_value(node, 'joint_names') or [])]
    _check_joint_names(names)
    for joint in names:
        _declare(node, joint_parameter(joint, 'frequencies_hz'), Parameter.Type.DOUBLE_ARRAY,
                 _descriptor(Parameter.Type.DOUBLE_ARRAY,
                             f'Natural frequencies (Hz) of the modes of joint {joint}',
                             'each > 0; same length as damping_ratios; may be empty'))
        _declare(node, joint_parameter(joint, 'damping_ratios'), Parameter.Type.DOUBLE_ARRAY,
                 _descriptor(Parameter.Type.DOUBLE_ARRAY,
                             f'Damping ratios of the modes of joint {joint}, parallel to '
                             'frequencies_hz (default: zeros)',
                             'each in [0, 1); same length as frequencies_hz'))
        if not with_limits:
            continue
        for key, text in (('max_velocity', 'Velocity limit (unit/s)'),
                          ('max_acceleration', 'Acceleration limit (unit/s^2)'),
                          ('max_jerk', 'Jerk limit (unit/s^3); .inf for none')):
            _declare(node, joint_parameter(joint, key), Parameter.Type.DOUBLE,
                     _descriptor(Parameter.Type.DOUBLE, f'{text} of joint {joint}', '> 0'))
        for key, text in (('min_position', 'Lower position bound'),
                          ('max_position', 'Upper position bound')):
            _declare(node, joint_parameter(joint, key), Parameter.Type.DOUBLE,
                     _descriptor(Parameter.Type.DOUBLE, f'{text} of joint {joint} (optional)',
                                 'finite; min_position <= max_position'))
    for joint in names:
        declare_schedule_parameters(node, joint)
    return names


def declare_generator_parameters(node: Node) -> List[str]:
    """Declare every parameter of the trajectory generator; return the joint names."""
    names = declare_joint_parameters(node, with_limits=True)
    _declare(node, 'rate_hz', Parameter.Type.DOUBLE, _descriptor(
        Parameter.Type.DOUBLE, 'Rate (Hz) of the joint_trajectory stream', '> 0; read-only',
        read_only=True), default=DEFAULT_RATE_HZ)
    _declare(node, 'profile', Parameter.Type.STRING, _descriptor(
        Parameter.Type.STRING, 'Reference profile of each motion',
        'one of ' + ', '.join(PROFILE_NAMES)), default=DEFAULT_PROFILE)
    _declare(node, 'shaper', Parameter.Type.STRING, _descriptor(
        Parameter.Type.STRING, 'Input shaper applied to the reference (over all the modes of '
        'each joint)', 'one of ' + ', '.join(SHAPER_NAMES)), default=DEFAULT_SHAPER)
    _declare(node, 'auto_tolerance', Parameter.Type.DOUBLE, _descriptor(
        Parameter.Type.DOUBLE, 'Settle tolerance on the deflection (joint unit) that profile '
        'auto minimises the settle time for', '> 0'), default=DEFAULT_AUTO_TOLERANCE)
    _declare(node, 'auto_uncertainty', Parameter.Type.DOUBLE, _descriptor(
        Parameter.Type.DOUBLE, 'Relative frequency uncertainty of the modes that profile auto '
        'is robust to (0.1: the plant is anywhere within +-10 % of the model)', '[0, 0.5)'),
        default=DEFAULT_AUTO_UNCERTAINTY)
    _declare(node, 'synchronization', Parameter.Type.STRING, _descriptor(
        Parameter.Type.STRING, 'How the joints of a goal move together: none (each as fast '
        'as it can), time (those starting from rest arrive together), phase (on the straight '
        "line in joint space, one filter chain holding every mode of the goal's joints)",
        'one of ' + ', '.join(SYNCHRONIZATIONS) + '; phase not with profile auto'),
        default=DEFAULT_SYNCHRONIZATION)
    _declare(node, 'initial_positions', Parameter.Type.DOUBLE_ARRAY, _descriptor(
        Parameter.Type.DOUBLE_ARRAY, 'Positions held at start-up, parallel to joint_names '
        '(default: zeros)', 'one per joint, inside the position bounds; read-only',
        read_only=True))
    for name, what in (('stream_cpus', "the node's process (goal intake, 1 kHz stream)"),
                       ('planner_cpus', 'the planner process')):
        _declare(node, name, Parameter.Type.INTEGER_ARRAY, _descriptor(
            Parameter.Type.INTEGER_ARRAY, f'CPUs {what} runs on (empty, the default: every '
            'CPU the node could use at its start); disjoint sets keep planning off the '
            "stream's core", 'CPU numbers the node could use at its start, each once'))
        if _value(node, name) is None:  # (the get_parameters service needs every name set)
            node.set_parameters([Parameter(name, Parameter.Type.INTEGER_ARRAY, [])])
    return names


# ---------------------------------------------------------------------------------------------
# values -> core objects


def _value(node: Node, name: str) -> Any:
    """Return the value of a declared parameter, None when it was declared without one."""
    try:
        value = node.get_parameter(name).value
    except ParameterUninitializedException:
        return None
    return value


def parameter_values(node: Node, names: Iterable[str]) -> Dict[str, Any]:
    """Return the current values of `names` (None for unset ones); arrays as lists."""
    values = {}
    for name in names:
        value = _value(node, name)
        if value is not None and not isinstance(value, (str, bool, int, float)):
            value = list(value)
        values[name] = value
    return values


def joint_parameter_names(names: Sequence[str], with_limits: bool = True) -> List[str]:
    """Return every per-joint parameter name for `names` (the limits' if `with_limits`)."""
    keys = MODE_KEYS + SCHEDULE_KEYS + (LIMIT_KEYS + BOUND_KEYS if with_limits else ())
    return [joint_parameter(joint, key) for joint in names for key in keys]


def generator_parameter_names(names: Sequence[str]) -> List[str]:
    """Return every parameter name of the trajectory generator."""
    return (['joint_names'] + joint_parameter_names(names)
            + ['rate_hz', 'profile', 'shaper', 'initial_positions', 'auto_tolerance',
               'auto_uncertainty', 'synchronization', 'stream_cpus', 'planner_cpus'])


def _check_joint_names(names: Sequence[str]) -> None:
    if not names:
        raise ParameterError('joint_names', 'must name at least one joint')
    seen = set()
    for name in names:
        if not name or name != name.strip():
            raise ParameterError('joint_names', f'invalid joint name {name!r}')
        if name in seen:
            raise ParameterError('joint_names', f'joint {name!r} listed twice')
        seen.add(name)


def _required(values: Mapping[str, Any], name: str) -> Any:
    value = values.get(name)
    if value is None:
        raise ParameterError(name, 'is required')
    return value


def _modes(values: Mapping[str, Any], joint: str) -> Tuple[Mode, ...]:
    f_name = joint_parameter(joint, 'frequencies_hz')
    z_name = joint_parameter(joint, 'damping_ratios')
    frequencies = list(values.get(f_name) or [])
    dampings = values.get(z_name)
    dampings = [0.0] * len(frequencies) if dampings is None else list(dampings)
    # Attribute each entry to its own array before pairing them.
    for frequency in frequencies:
        try:
            Mode(frequency, 0.0)
        except ValueError as error:
            raise ParameterError(f_name, str(error)) from None
    for damping in dampings:
        try:
            Mode(1.0, damping)
        except ValueError as error:
            raise ParameterError(z_name, str(error)) from None
    if len(frequencies) != len(dampings):
        raise ParameterError(z_name, f'has {len(dampings)} entries but {f_name} has '
                                     f'{len(frequencies)} (parallel arrays; change both '
                                     'together with set_parameters_atomically)')
    return tuple(Mode(f, z) for f, z in zip(frequencies, dampings))


def _schedule(values: Mapping[str, Any], joint: str, modes: Sequence[Mode],
              names: Sequence[str]) -> Optional[FrequencySchedule]:
    """Return `joint`'s frequency schedule (core FrequencySchedule), None when not given."""
    name = {key: joint_parameter(joint, key) for key in SCHEDULE_KEYS}
    positions = list(values.get(name['frequency_scale_positions']) or [])
    factors = list(values.get(name['frequency_scale_factors']) or [])
    dampings = list(values.get(name['frequency_scale_dampings']) or [])
    scheduling = str(values.get(name['frequency_scale_joint']) or '')
    if not positions:
        for key, given in (('frequency_scale_factors', factors),
                           ('frequency_scale_dampings', dampings)):
            if given:
                raise ParameterError(name[key], f'needs {name["frequency_scale_positions"]}')
        return None
    if not modes:
        raise ParameterError(name['frequency_scale_positions'], 'a schedule needs modes '
                             f'({joint_parameter(joint, "frequencies_hz")})')
    if scheduling and scheduling not in names:
        raise ParameterError(name['frequency_scale_joint'],
                             f'{scheduling!r} is not in joint_names')
    if scheduling == joint:
        scheduling = ''

    def rows(key: str, array: List[float]) -> List[List[float]]:
        count = len(positions)
        if len(array) == count:
            return [[x] for x in array]
        if len(array) == count * len(modes):
            return [array[i * len(modes):(i + 1) * len(modes)] for i in range(count)]
        raise ParameterError(name[key], f'has {len(array)} entries: give one per position '
                                        f'({count}) or positions x modes ({count} x '
                                        f'{len(modes)}), row-major')

    table = rows('frequency_scale_factors', factors)
    zetas = rows('frequency_scale_dampings', dampings) if dampings else None
    try:
        schedule = FrequencySchedule(positions, table, zetas, scheduling or None)
    except ValueError as error:
        text = str(error)
        key = ('frequency_scale_positions' if 'positions' in text else
               'frequency_scale_dampings' if 'damping' in text else 'frequency_scale_factors')
        raise ParameterError(name[key], text) from None
    try:
        schedule.check(modes)
    except ValueError as error:
        raise ParameterError(name['frequency_scale_factors'], str(error)) from None
    return schedule


def _limits(values: Mapping[str, Any], joint: str) -> JointLimits:
    kwargs = {key: _required(values, joint_parameter(joint, key)) for key in LIMIT_KEYS}
    kwargs.update({key: values.get(joint_parameter(joint, key)) for key in BOUND_KEYS})
    try:
        return JointLimits(**kwargs)
    except ValueError as error:
        message = str(error)
        # The core names the field first ('max_velocity must be ...', 'min_position ... >').
        key = next((key for key in LIMIT_KEYS + BOUND_KEYS if message.startswith(key)),
                   'max_velocity')
        raise ParameterError(joint_parameter(joint, key), message) from None


def joints_from_values(values: Mapping[str, Any],
                       with_limits: bool = True) -> Tuple[JointConfig, ...]:
    """Build the joint description from parameter values; raises ParameterError."""
    names = [str(name) for name in (values.get('joint_names') or [])]
    _check_joint_names(names)
    joints = []
    for joint in names:
        modes = _modes(values, joint)
        joints.append(JointConfig(name=joint, modes=modes,
                                  limits=_limits(values, joint) if with_limits else None,
                                  schedule=_schedule(values, joint, modes, names)))
    return tuple(joints)


def scheduled_method(profile: str, shaper: str) -> str:
    """
    Return the scheduled method (core/scheduled_planning.py) of a non-auto profile and shaper.

    Profiles that take phase-wise filters (ruckig, trapezoid, jerk_limited, damped_jerk) get
    one filter per phase tuned to the frequencies where that phase happens (jerk_limited and
    damped_jerk: the dissociated profiles); cubic and quintic are tuned to the modes at the
    goal pose ('@end').
    """
    from vibration_shaping_ros.core.scheduled_planning import PIECEWISE_PROFILES

    where = 'phases' if profile in PIECEWISE_PROFILES else 'end'
    return f'{profile}+{shaper}@{where}'


def scheduled_planner(joint: JointConfig, profile: str, shaper: str, tolerance: float,
                      uncertainty: float) -> Any:
    """
    Return the generator's planner of a joint with a frequency schedule (valid arguments).

    Profile auto: core ScheduledAutoPlanner (filter-based candidates of today's auto, as for
    joints without a schedule); else core ScheduledPlanner with scheduled_method. A schedule by
    another joint is completed with that joint's motion when a goal is planned (the planner
    process's ``following``).
    """
    from vibration_shaping_ros.core.scheduled_auto import ScheduledAutoPlanner
    from vibration_shaping_ros.core.scheduled_planning import ScheduledPlanner

    if profile == 'auto':
        return ScheduledAutoPlanner(joint.limits, joint.modes, joint.schedule, tolerance,
                                    uncertainty, optimal=False)
    return ScheduledPlanner(scheduled_method(profile, shaper), joint.limits, joint.modes,
                            joint.schedule)


def generator_config_from_values(values: Mapping[str, Any]) -> GeneratorConfig:
    """Build (and so validate) the generator's whole configuration; raises ParameterError."""
    from vibration_shaping_ros.core.auto import AutoPlanner
    from vibration_shaping_ros.core.methods import MotionPlanner

    joints = joints_from_values(values, with_limits=True)
    rate_hz = _positive(values, 'rate_hz', DEFAULT_RATE_HZ)
    profile = str(values.get('profile') or DEFAULT_PROFILE)
    shaper = str(values.get('shaper') or DEFAULT_SHAPER)
    if profile not in PROFILE_NAMES:
        raise ParameterError('profile', f'unknown profile {profile!r} (choose from '
                                        f'{", ".join(sorted(PROFILE_NAMES))})')
    if shaper not in SHAPER_NAMES:
        raise ParameterError('shaper', f'unknown shaper {shaper!r} (choose from '
                                       f'{", ".join(SHAPER_NAMES)})')

    initial = values.get('initial_positions')
    initial = [0.0] * len(joints) if not initial else [float(x) for x in initial]
    if len(initial) != len(joints):
        raise ParameterError('initial_positions', f'has {len(initial)} entries but joint_names '
                                                  f'has {len(joints)}')
    for joint, position in zip(joints, initial):
        try:
            joint.limits.check_position(position)
        except ValueError as error:
            raise ParameterError('initial_positions', f'joint {joint.name!r}: {error}') from None

    tolerance = values.get('auto_tolerance')
    tolerance = DEFAULT_AUTO_TOLERANCE if tolerance is None else tolerance
    uncertainty = values.get('auto_uncertainty')
    uncertainty = DEFAULT_AUTO_UNCERTAINTY if uncertainty is None else uncertainty
    planners = {}
    for joint in joints:
        if profile == 'auto':
            # The filter-based candidates only: a goal replaced mid-motion keeps its filter
            # chain, so the cancellation survives replanning.
            try:
                planners[joint.name] = AutoPlanner(joint.limits, joint.modes, tolerance,
                                                   uncertainty, optimal=False)
            except ValueError as error:
                name = 'auto_uncertainty' if 'uncertainty' in str(error) else 'auto_tolerance'
                raise ParameterError(name, str(error)) from None
        else:
            try:
                planners[joint.name] = MotionPlanner(profile=profile, shaper=shaper,
                                                     limits=joint.limits, modes=joint.modes)
            except ValueError as error:
                text = str(error)
                if not joint.modes and 'mode' in text:
                    parameter = joint_parameter(joint.name, 'frequencies_hz')
                else:
                    parameter = f'joints.{joint.name}'
                raise ParameterError(parameter, f'joint {joint.name!r} with profile '
                                                f'{profile!r} and shaper {shaper!r}: '
                                                f'{text}') from None
        if joint.schedule is not None:
            planners[joint.name] = scheduled_planner(joint, profile, shaper, tolerance,
                                                     uncertainty)
    synchronization = values.get('synchronization') or DEFAULT_SYNCHRONIZATION
    if synchronization not in SYNCHRONIZATIONS:
        raise ParameterError('synchronization', f'unknown synchronization {synchronization!r} '
                                                f'(choose from {", ".join(SYNCHRONIZATIONS)})')
    if synchronization == 'phase' and profile == 'auto':
        raise ParameterError('synchronization', 'phase needs one method for every joint, and '
                                                'profile auto chooses one per joint and goal: '
                                                'choose a profile, or synchronization time')
    scheduled = [joint.name for joint in joints if joint.schedule is not None]
    if synchronization != DEFAULT_SYNCHRONIZATION and scheduled:
        # phase: one filter chain at fixed frequencies; time: stretching a phase- or edge-wise
        # shaped motion (its reference is the filters' output) would scale its filter delays
        raise ParameterError('synchronization', f'{synchronization} is not for joints whose '
                                                'modes follow a frequency schedule '
                                                f'({", ".join(scheduled)}): their filters are '
                                                'tuned along the planned motion, which '
                                                'synchronizing would change; choose none')
    if synchronization == 'phase':
        try:
            check_phase(list(planners.values()))
        except ValueError as error:
            raise ParameterError('synchronization', str(error)) from None
    cpus = {}
    for name in ('stream_cpus', 'planner_cpus'):
        listed = list(values.get(name) or [])
        why = check_cpus(listed)
        if why:
            raise ParameterError(name, why)
        cpus[name] = tuple(listed) or tuple(sorted(usable_cpus()))
    return GeneratorConfig(joints=joints, rate_hz=rate_hz, profile=profile,
                           shaper=shaper, initial_positions=tuple(initial), planners=planners,
                           synchronization=synchronization, **cpus)


def generator_config_from_node(node: Node) -> GeneratorConfig:
    """Build the generator's configuration from a node's declared parameters."""
    if 'synchronize_joints' in getattr(node, '_parameter_overrides', {}):
        raise ParameterError('synchronize_joints', 'was replaced by synchronization (none, '
                                                   'time or phase; true is time)')
    names = [str(name) for name in (_value(node, 'joint_names') or [])]
    return generator_config_from_values(parameter_values(node, generator_parameter_names(names)))


# ---------------------------------------------------------------------------------------------
# run-time changes


class ParameterGuard:
    """
    Refuse invalid ``set_parameters`` with a reason; hand valid ones over as a new config.

    `build(values)` turns the full set of parameter values into a configuration (raising
    ValueError when they are invalid). A change is checked by building the configuration of
    the current values overlaid with the changed ones; when it builds, the change is accepted
    and, once ROS has stored it, `apply(config)` receives the configuration.
    """

    def __init__(self, node: Node, names: Sequence[str],
                 build: Callable[[Mapping[str, Any]], Any],
                 apply: Callable[[Any], None]) -> None:
        self._node = node
        self._names = list(names)
        self._build = build
        self._apply = apply
        self._pending = None
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def _on_set(self, parameters: List[Parameter]) -> SetParametersResult:
        values = parameter_values(self._node, self._names)
        for parameter in parameters:
            if parameter.name not in values:
                continue  # not ours (use_sim_time ...)
            value = parameter.value
            if value is not None and not isinstance(value, (str, bool, int, float)):
                value = list(value)
            values[parameter.name] = value
        try:
            self._pending = self._build(values)
        except ValueError as error:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: List[Parameter]) -> None:
        if self._pending is None or not any(p.name in self._names for p in parameters):
            return
        config, self._pending = self._pending, None
        self._apply(config)


# ---------------------------------------------------------------------------------------------
# flexible_axis_sim
#
# The simulator reads the same joint description (joint_names, joints.<name>.frequencies_hz /
# damping_ratios; the limits are not its business) and, per joint, optionally the mass chain
# of eq. 1, which then replaces the modes:
#
#     joints:
#       elbow:
#         masses: [2.0, 0.5]          # kg (or kg m^2), m_1..m_n after the actuator
#         stiffnesses: [800.0, 300.0] # N/m (N m/rad), k_i ties mass i to mass i-1
#         dampings: [1.0, 0.2]        # N s/m (N m s/rad); default zeros


#: Per-joint mass-chain parameter suffixes of the simulator (parallel arrays).
CHAIN_KEYS = ('masses', 'stiffnesses', 'dampings')

DEFAULT_SIM_RATE_HZ = 1000.0
DEFAULT_SIM_DELAY_S = 0.01
DEFAULT_SIM_GAP_TIMEOUT_S = 0.5
DEFAULT_MEASUREMENT_NOISE = 0.0
DEFAULT_ACCELERATION_NOISE = 0.0
DEFAULT_NOISE_SEED = 0
SIM_RTOL = 1e-8
"""Local error bound of the simulator's scheduled joints (core/scheduled_axis.py rtol)."""


@dataclass(frozen=True)
class SimConfig:
    """Everything the flexible-axis simulator runs with; built only from valid values."""

    joints: Tuple[JointConfig, ...]  # modes of the plant (from the chain's eigenvalues)
    rate_hz: float
    delay_s: float
    gap_timeout_s: float
    plants: Mapping[str, Any]  # joint name -> core FlexibleAxis or ScheduledAxis, None: rigid
    chains: Mapping[str, Optional[Tuple[Tuple[float, ...], ...]]]  # name -> (m, k, d) or None
    measurement_noise: float = DEFAULT_MEASUREMENT_NOISE  # std of e (joint unit)
    acceleration_noise: float = DEFAULT_ACCELERATION_NOISE  # std of q1'' (joint unit/s^2)
    noise_seed: int = DEFAULT_NOISE_SEED

    @property
    def joint_names(self) -> Tuple[str, ...]:
        """Joint names in parameter order."""
        return tuple(joint.name for joint in self.joints)

    def describe(self) -> str:
        """One line for logs."""
        parts = []
        for joint in self.joints:
            modes = ', '.join(f'{mode.frequency_hz:.4g} Hz z={mode.damping:.3g}'
                              for mode in joint.modes) or 'rigid'
            source = 'mass chain: ' if self.chains.get(joint.name) else ''
            scheduled = f' ({joint.schedule.describe()})' if joint.schedule else ''
            parts.append(f'{joint.name}: {source}{modes}{scheduled}')
        noise = ''
        if self.measurement_noise or self.acceleration_noise:
            noise = (f' measurement_noise={self.measurement_noise:g} acceleration_noise='
                     f'{self.acceleration_noise:g} noise_seed={self.noise_seed}')
        return (f'rate_hz={self.rate_hz:g} delay_s={self.delay_s:g} '
                f'gap_timeout_s={self.gap_timeout_s:g}{noise} [{"; ".join(parts)}]')


def declare_sim_parameters(node: Node) -> List[str]:
    """Declare every parameter of the flexible-axis simulator; return the joint names."""
    names = declare_joint_parameters(node, with_limits=False)
    for joint in names:
        for key, text in (('masses', 'Masses m_1..m_n of the chain after the actuator '
                                     '(eq. 1; kg or kg m^2); if given they replace the modes'),
                          ('stiffnesses', 'Stiffnesses k_1..k_n, k_i between mass i-1 and i '
                                          '(N/m or N m/rad), parallel to masses'),
                          ('dampings', 'Dampings d_1..d_n parallel to stiffnesses (N s/m or '
                                       'N m s/rad; default: zeros)')):
            _declare(node, joint_parameter(joint, key), Parameter.Type.DOUBLE_ARRAY,
                     _descriptor(Parameter.Type.DOUBLE_ARRAY, f'{text}, joint {joint}',
                                 'masses and stiffnesses > 0, dampings >= 0, same lengths; '
                                 'every mode of the chain underdamped'))
    _declare(node, 'rate_hz', Parameter.Type.DOUBLE, _descriptor(
        Parameter.Type.DOUBLE, 'Rate (Hz) of the published states; their stamps are the '
        'multiples of 1/rate_hz', '> 0; read-only', read_only=True), default=DEFAULT_SIM_RATE_HZ)
    _declare(node, 'delay_s', Parameter.Type.DOUBLE, _descriptor(
        Parameter.Type.DOUBLE, 'The state of instant now - delay_s is published (a few '
        'setpoint periods: the setpoint after it must have arrived for the state to be exact)',
        '>= 0; read-only', read_only=True), default=DEFAULT_SIM_DELAY_S)
    _declare(node, 'gap_timeout_s', Parameter.Type.DOUBLE, _descriptor(
        Parameter.Type.DOUBLE, 'Without a new setpoint for this long the actuator rests at '
        'the last setpoint position', '> 0; read-only', read_only=True),
        default=DEFAULT_SIM_GAP_TIMEOUT_S)
    _declare(node, 'measurement_noise', Parameter.Type.DOUBLE, _descriptor(
        Parameter.Type.DOUBLE, 'Standard deviation (joint unit) of the white Gaussian noise '
        'added to the published deflection (~/deflection position), as a real sensor has',
        '>= 0; 0 for none'), default=DEFAULT_MEASUREMENT_NOISE)
    _declare(node, 'acceleration_noise', Parameter.Type.DOUBLE, _descriptor(
        Parameter.Type.DOUBLE, 'Standard deviation (joint unit/s^2) of the white Gaussian '
        'noise added to the published load acceleration (~/load_acceleration position)',
        '>= 0; 0 for none'), default=DEFAULT_ACCELERATION_NOISE)
    _declare(node, 'noise_seed', Parameter.Type.INTEGER, _descriptor(
        Parameter.Type.INTEGER, 'Seed of the measurement noise generator (the same seed and '
        'setpoints give the same noise)', '>= 0; read-only', read_only=True),
        default=DEFAULT_NOISE_SEED)
    return names


def sim_parameter_names(names: Sequence[str]) -> List[str]:
    """Every parameter name of the flexible-axis simulator."""
    return (['joint_names'] + joint_parameter_names(names, with_limits=False)
            + [joint_parameter(joint, key) for joint in names for key in CHAIN_KEYS]
            + ['rate_hz', 'delay_s', 'gap_timeout_s', 'measurement_noise', 'acceleration_noise',
               'noise_seed'])


def _chain(values: Mapping[str, Any], joint: str) -> Optional[Tuple[Tuple[float, ...], ...]]:
    """Return the mass chain (masses, stiffnesses, dampings) of `joint`, None if not given."""
    arrays = {key: list(values.get(joint_parameter(joint, key)) or []) for key in CHAIN_KEYS}
    if not any(arrays.values()):
        return None
    masses_name = joint_parameter(joint, 'masses')
    if not arrays['masses']:
        given = next(key for key in CHAIN_KEYS if arrays[key])
        raise ParameterError(masses_name, f'is required with {joint_parameter(joint, given)}')
    if not arrays['dampings']:
        arrays['dampings'] = [0.0] * len(arrays['masses'])
    for key in ('stiffnesses', 'dampings'):
        if len(arrays[key]) != len(arrays['masses']):
            raise ParameterError(joint_parameter(joint, key),
                                 f'has {len(arrays[key])} entries but {masses_name} has '
                                 f'{len(arrays["masses"])} (parallel arrays)')
    return tuple(tuple(float(x) for x in arrays[key]) for key in CHAIN_KEYS)


def _plant(values: Mapping[str, Any], joint: JointConfig) -> Tuple[Any, Optional[tuple]]:
    """(core FlexibleAxis, ScheduledAxis or None for a rigid joint, chain or None) of a joint."""
    from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
    from vibration_shaping_ros.core.scheduled_axis import ScheduledAxis

    chain = _chain(values, joint.name)
    if joint.schedule is not None:
        if chain is not None:
            raise ParameterError(joint_parameter(joint.name, 'frequency_scale_positions'),
                                 'a schedule scales modes, not a mass chain (give '
                                 'frequencies_hz instead of masses)')
        return ScheduledAxis(joint.modes, joint.schedule, rtol=SIM_RTOL), None
    if chain is None:
        if not joint.modes:
            return None, None
        try:
            return FlexibleAxis.from_modes(joint.modes), None
        except ValueError as error:  # pragma: no cover - Mode is already valid
            raise ParameterError(joint_parameter(joint.name, 'frequencies_hz'),
                                 str(error)) from None
    try:
        return FlexibleAxis.from_mass_chain(*chain), chain
    except ValueError as error:
        # The core checks the whole chain; name the first array holding an offending entry.
        masses, stiffnesses, dampings = chain
        if not all(math.isfinite(x) and x > 0.0 for x in masses):
            key = 'masses'
        elif not all(math.isfinite(x) and x > 0.0 for x in stiffnesses):
            key = 'stiffnesses'
        else:
            key = 'dampings'  # negative, or too large: a mode is no longer underdamped
        reason = ' '.join(str(error).split())  # one line (the core may print an array)
        raise ParameterError(joint_parameter(joint.name, key), reason) from None


def _positive(values: Mapping[str, Any], name: str, default: float,
              allow_zero: bool = False) -> float:
    value = values.get(name)
    value = default if value is None else value
    if not (isinstance(value, (int, float)) and math.isfinite(value)
            and (value >= 0.0 if allow_zero else value > 0.0)):
        raise ParameterError(name, f'must be finite and {">=" if allow_zero else ">"} 0, '
                                   f'got {value!r}')
    return float(value)


def sim_config_from_values(values: Mapping[str, Any]) -> SimConfig:
    """Build (and so validate) the simulator's whole configuration; raises ParameterError."""
    joints = joints_from_values(values, with_limits=False)
    plants, chains, described = {}, {}, []
    for joint in joints:
        plant, chain = _plant(values, joint)
        plants[joint.name] = plant
        chains[joint.name] = chain
        modes = joint.modes if chain is None else tuple(plant.modes)
        described.append(JointConfig(name=joint.name, modes=modes, schedule=joint.schedule))
    seed = values.get('noise_seed')
    seed = DEFAULT_NOISE_SEED if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError('noise_seed', f'must be an integer >= 0, got {seed!r}')
    return SimConfig(joints=tuple(described),
                     rate_hz=_positive(values, 'rate_hz', DEFAULT_SIM_RATE_HZ),
                     delay_s=_positive(values, 'delay_s', DEFAULT_SIM_DELAY_S, allow_zero=True),
                     gap_timeout_s=_positive(values, 'gap_timeout_s',
                                             DEFAULT_SIM_GAP_TIMEOUT_S),
                     plants=plants, chains=chains,
                     measurement_noise=_positive(values, 'measurement_noise',
                                                 DEFAULT_MEASUREMENT_NOISE, allow_zero=True),
                     acceleration_noise=_positive(values, 'acceleration_noise',
                                                  DEFAULT_ACCELERATION_NOISE, allow_zero=True),
                     noise_seed=seed)


def sim_config_from_node(node: Node) -> SimConfig:
    """Build the simulator's configuration from a node's declared parameters."""
    names = [str(name) for name in (_value(node, 'joint_names') or [])]
    return sim_config_from_values(parameter_values(node, sim_parameter_names(names)))
