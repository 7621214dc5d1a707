"""Shared by the node tests: the example arm's YAML, and nodes spun in a background thread."""
from pathlib import Path
import threading
import time

from vibration_shaping_ros.nodes.runtime import make_executor
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'small_arm.yaml'
NAMES = ['shoulder_pan', 'shoulder_lift', 'elbow', 'wrist']


def load_config():
    with open(CONFIG) as stream:
        return yaml.safe_load(stream)


def write_config(tmp_path, config, name='params.yaml'):
    path = tmp_path / name
    with open(path, 'w') as stream:
        yaml.safe_dump(config, stream)
    return path


def wait_for(predicate, timeout=10.0, process=None):
    """Poll `predicate` until it holds or `timeout` s pass; fail early if `process` exited."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        assert process is None or process.poll() is None, 'the node exited early'
        time.sleep(0.005)
    return bool(predicate())


def spin_probe(executor, predicate, timeout, process):
    """Spin a probe's `executor` until `predicate` holds or `timeout` s pass (`process` alive)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        assert process.poll() is None, 'the executable exited early'
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def end_probe(process, executor, probe):
    """Kill `process` if it still runs; shut the probe's executor down, destroy the probe."""
    if process.poll() is None:
        process.kill()
        process.wait()
    executor.shutdown()
    probe.destroy_node()


class SpinThread:
    """One executor serving `nodes` from a background thread; close() destroys them."""

    def __init__(self, context, *nodes):
        self.context = context
        self.nodes = nodes
        self.executor = make_executor(context)
        for node in nodes:
            self.executor.add_node(node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def close(self):
        """Stop spinning, shut the executor down, destroy the nodes (last first)."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()
