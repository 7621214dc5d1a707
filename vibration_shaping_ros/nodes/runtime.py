"""
Process plumbing shared by the package's nodes.

The executor, the spin loop, a clean start and stop, and the conversions between message
times and integer nanoseconds.
"""
import signal
import sys
import threading
from typing import Optional, Sequence

from builtin_interfaces.msg import Duration, Time
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.signals import SignalHandlerOptions

from vibration_shaping_ros.nodes.parameters import ParameterError

_NS = 1_000_000_000


def stamp_to_ns(stamp: Time) -> int:
    """Convert a builtin_interfaces Time (or Duration) to integer nanoseconds."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def seconds_to_duration(seconds: float) -> Duration:
    """Convert non-negative float seconds to a builtin_interfaces Duration (to the ns)."""
    nanoseconds = max(0, int(round(seconds * 1e9)))
    return Duration(sec=nanoseconds // _NS, nanosec=nanoseconds % _NS)


def make_executor(context=None):
    """Return an EventsExecutor where rclpy has one, else a SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def spin_until(executor, stop: threading.Event, context=None, period: float = 0.1) -> None:
    """
    Spin `executor` until `stop` is set or the context shuts down.

    A spin_once loop rather than executor.spin(): with the Jazzy PyPI wheels,
    EventsExecutor.spin() runs a timer once and then stalls, while spin_once serves timers,
    subscriptions and services at full rate.
    """
    context = context or rclpy.get_default_context()
    while not stop.is_set() and context.ok():
        executor.spin_once(timeout_sec=period)


def run_node(node_factory, name: str, args: Optional[Sequence[str]] = None) -> int:
    """
    Create a node, spin it until SIGINT/SIGTERM, shut down cleanly; return the exit status.

    A ParameterError from the factory is one FATAL log line naming the parameter, status 1.
    Shared by the package's executables.
    """
    # Our handlers first: a signal during start-up then also ends in a clean exit.
    stop = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set())
                for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(node_factory, name, args, stop)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _run(node_factory, name: str, args: Optional[Sequence[str]], stop: threading.Event) -> int:
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # bad --ros-args (unreadable params file ...)
        print(f'{name}: cannot start: {error}', file=sys.stderr)
        return 1
    status = 0
    node = None
    try:
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        spin_until(executor, stop)
    except ParameterError as error:
        get_logger(name).fatal(str(error))
        status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
