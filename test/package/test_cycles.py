"""No import cycles anywhere in dpend_ros: between modules, at any depth, lazy imports too."""

import json
import os
import subprocess
import sys

import pytest

SOURCE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def cycles(graph, package):
    """Return the strongly connected sets of two or more modules of ``package`` (Tarjan)."""
    modules = sorted(m for m in graph.modules if m == package or m.startswith(package + '.'))
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(start):
        # Iterative, so that a deep chain of imports does not reach Python's recursion limit.
        work = [(start, iter(sorted(graph.find_modules_directly_imported_by(start))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            module, edges = work[-1]
            for imported in edges:
                if imported not in modules:
                    continue
                if imported not in index:
                    index[imported] = low[imported] = len(index)
                    stack.append(imported)
                    on_stack.add(imported)
                    work.append((imported, iter(sorted(
                        graph.find_modules_directly_imported_by(imported)))))
                    break
                if imported in on_stack:
                    low[module] = min(low[module], index[imported])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[module])
                if low[module] == index[module]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == module:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    for module in modules:
        if module not in index:
            visit(module)
    return found


def cycles_of(root):
    """Return the cycles of the package in ``root``, found by grimp in a fresh process."""
    run = subprocess.run([sys.executable, os.path.abspath(__file__)], cwd=root,
                         env=dict(os.environ, PYTHONPATH=root), capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_no_module_of_the_package_imports_itself_through_others():
    assert cycles_of(SOURCE) == []


@pytest.mark.parametrize('first, second', [
    ('core/control/swingup.py', 'core/model/physics.py'),
    ('ros/harness/lanes.py', 'ros/harness/trial.py'),
])
def test_a_cycle_made_on_purpose_is_found(tmp_path, first, second):
    import shutil
    shutil.copytree(os.path.join(SOURCE, 'dpend_ros'), tmp_path / 'dpend_ros',
                    ignore=shutil.ignore_patterns('__pycache__'))
    module = 'dpend_ros.' + first[:-3].replace('/', '.')
    path = tmp_path / 'dpend_ros' / second
    # A lazy import counts: a function that imports the module importing this one.
    path.write_text(path.read_text() + f'\n\ndef _loop():\n    import {module}  # noqa\n')
    found = cycles_of(str(tmp_path))
    assert any(module in c and 'dpend_ros.' + second[:-3].replace('/', '.') in c
               for c in found), found


if __name__ == '__main__':
    import grimp
    print(json.dumps(cycles(grimp.build_graph('dpend_ros', cache_dir=None), 'dpend_ros')))
