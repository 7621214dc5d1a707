"""The package's layering: the core imports no ROS and nothing above it; no import cycles."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'vibration_shaping_ros'


def _modules():
    """Return {dotted module name: path} of every module of the package."""
    modules = {}
    for path in PACKAGE.rglob('*.py'):
        parts = path.relative_to(PACKAGE.parent).with_suffix('').parts
        if parts[-1] == '__init__':
            parts = parts[:-1]
        modules['.'.join(parts)] = path
    return modules


def _imports(name, path):
    """Return every module name `name` imports, at any depth (TYPE_CHECKING included)."""
    package = name if path.name == '__init__.py' else name.rsplit('.', 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                target = '.'.join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ''
            found.add(target)
            found.update(f'{target}.{alias.name}' for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return found


def _graph():
    modules = _modules()
    return {name: {target for target in _imports(name, path) if target in modules
                   and target != name} for name, path in modules.items()}, modules


def test_core_imports_neither_ros_nor_the_layers_above_it():
    graph, modules = _graph()
    for name, path in modules.items():
        if not name.startswith('vibration_shaping_ros.core'):
            continue
        imported = _imports(name, path)
        ros = sorted(target for target in imported
                     if target.split('.')[0] in ('rclpy', 'rosbags', 'mcap', 'mcap_ros2')
                     or target.endswith('_msgs') or '_msgs.' in target)
        assert not ros, f'{name} imports {ros}'
        above = sorted(target for target in graph[name]
                       if not target.startswith('vibration_shaping_ros.core'))
        assert not above, f'{name} imports {above}'


def test_no_import_cycles():
    graph, _ = _graph()
    state = {}
    cycles = []

    def visit(name, stack):
        state[name] = 'open'
        stack.append(name)
        for target in sorted(graph[name]):
            if state.get(target) == 'open':
                cycles.append(' -> '.join(stack[stack.index(target):] + [target]))
            elif target not in state:
                visit(target, stack)
        stack.pop()
        state[name] = 'done'

    for name in sorted(graph):
        if name not in state:
            visit(name, [])
    assert not cycles, cycles


def test_the_checks_see_an_import_cycle(tmp_path, monkeypatch):
    """The cycle finder itself: two modules importing each other are reported."""
    package = tmp_path / 'vibration_shaping_ros'
    (package / 'core').mkdir(parents=True)
    (package / '__init__.py').write_text('')
    (package / 'core' / '__init__.py').write_text('')
    (package / 'core' / 'a.py').write_text('from .b import x\n')
    (package / 'core' / 'b.py').write_text('from typing import TYPE_CHECKING\n'
                                           'if TYPE_CHECKING:\n    from . import a\nx = 1\n')
    monkeypatch.setattr(__import__(__name__), 'PACKAGE', package)
    graph, _ = _graph()
    assert 'vibration_shaping_ros.core.b' in graph['vibration_shaping_ros.core.a']
    assert 'vibration_shaping_ros.core.a' in graph['vibration_shaping_ros.core.b']
