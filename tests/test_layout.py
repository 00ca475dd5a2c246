"""The packages' layout is their architecture: every entry point imports through its path, the
layers import one way only, the science never imports ROS, and only cp_msgs_py spells a topic."""
import ast
import importlib
import os
import pkgutil
import re

import pytest

SRC = os.path.join(os.path.dirname(__file__), "..", "ros2_ws", "src")

# Rank of each part; a module may import parts of its own rank or lower, never higher.
# cp_estimator: the science (signal < crossing < fusion), bags beside it, then the parameter
# table, then what a user runs. cp_sim: the model, then its node and studies.
RANKS = {
    "cp_msgs_py": 0,
    "cp_estimator.signal": 1,
    "cp_estimator.bags": 1,
    "cp_estimator.bags.zone_scan": 2.5,      # reads a bag by the crossing's bridge zones
    "cp_estimator.crossing": 2,
    "cp_estimator.registry.bridges": 1.5,    # read by the segmentation and gnss
    "cp_estimator.registry.vehicles": 2.5,   # built into the crossing's vehicle dataclasses
    "cp_estimator.registry": 1.5,
    "cp_estimator.fusion": 3,
    "cp_estimator.estimator_config": 4,
    "cp_estimator.nodes": 5,
    "cp_estimator.commands": 5,
    "cp_sim.model": 1,
    "cp_sim.bridge_pass": 5,
    "cp_sim.modes_cli": 5,
    "cp_sim.study": 5,
}
SCIENCE = ("cp_estimator.signal", "cp_estimator.registry", "cp_estimator.crossing",
           "cp_estimator.fusion", "cp_sim.model", "cp_sim.study")
PACKAGE_ROOT = ("cp_estimator", "cp_sim")          # the __init__ of each: BLAS threads only


def _part(module: str):
    for name in sorted(RANKS, key=len, reverse=True):
        if module == name or module.startswith(name + "."):
            return name
    return None


def _modules():
    for pkg in ("cp_msgs_py", "cp_estimator", "cp_sim"):
        base = os.path.join(SRC, pkg)
        for root, _dirs, files in os.walk(os.path.join(base, pkg)):
            for f in files:
                if f.endswith(".py"):
                    path = os.path.join(root, f)
                    rel = os.path.relpath(path, base)[:-3].replace(os.sep, ".")
                    yield (rel[:-len(".__init__")] if rel.endswith(".__init__") else rel), path


def _imports(path: str, module: str):
    tree = ast.parse(open(path, encoding="utf-8").read())
    package = module if path.endswith("__init__.py") else module.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                yield f"{target}.{a.name}" if _part(f"{target}.{a.name}") and not _part(target) else target


MODULES = sorted(_modules())


def test_every_module_belongs_to_a_part():
    orphans = [m for m, _ in MODULES if _part(m) is None and m not in PACKAGE_ROOT]
    assert not orphans, f"modules outside the known parts (add them to RANKS): {orphans}"


@pytest.mark.parametrize("module,path", MODULES, ids=[m for m, _ in MODULES])
def test_layers_import_one_way(module, path):
    own = _part(module)
    if own is None:
        return
    for target in _imports(path, module):
        other = _part(target)
        if other is None:
            continue
        assert RANKS[other] <= RANKS[own] or other == own, (
            f"{module} (rank {RANKS[own]}) imports {target} of a higher layer ({other}, rank {RANKS[other]})")
        assert not (own.startswith("cp_estimator") and other.startswith("cp_sim")), (
            f"{module}: the product must not import the simulator ({target})")


def _science(module):
    return (_part(module) or "").startswith(SCIENCE)


@pytest.mark.parametrize("module,path", [(m, p) for m, p in MODULES if _science(m)],
                         ids=[m for m, _ in MODULES if _science(m)])
def test_science_never_imports_ros(module, path):
    ros = [t for t in _imports(path, module) if t.split(".")[0] in ("rclpy", "rosbags")]
    assert not ros, f"{module} imports {ros}: science stays free of ROS"


TOPIC_LITERAL = re.compile(r"""["'](/?(vehicle/(rear_)?(body|axle)/imu|vehicle/position|vehicle/fix|"""
                           r"""/cp/[a-z_]+|/sim/bridge_modes))["']""")


@pytest.mark.parametrize("module,path", [(m, p) for m, p in MODULES if not m.startswith("cp_msgs_py")],
                         ids=[m for m, _ in MODULES if not m.startswith("cp_msgs_py")])
def test_only_cp_msgs_py_spells_a_topic(module, path):
    found = TOPIC_LITERAL.findall(open(path, encoding="utf-8").read())
    assert not found, f"{module} spells the topic {found[0][0]!r}: take it from cp_msgs_py.topics"


def _console_scripts(pkg):
    tree = ast.parse(open(os.path.join(SRC, pkg, "setup.py"), encoding="utf-8").read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and " = " in node.value \
                and ":" in node.value:
            name, target = (s.strip() for s in node.value.split(" = "))
            yield name, target


ENTRY_POINTS = [(pkg, name, target) for pkg in ("cp_estimator", "cp_sim") for name, target in _console_scripts(pkg)]


def test_entry_points_are_declared():
    names = {(pkg, name) for pkg, name, _ in ENTRY_POINTS}
    assert {("cp_estimator", n) for n in ("estimator", "recorder", "replay", "fleet", "bag_repair")} <= names
    assert {("cp_sim", n) for n in ("bridge_pass", "modes", "study")} <= names


@pytest.mark.parametrize("pkg,name,target", ENTRY_POINTS, ids=[f"{p}:{n}" for p, n, _ in ENTRY_POINTS])
def test_entry_point_imports_through_its_path(pkg, name, target):
    module, func = target.split(":")
    assert _part(module) in ("cp_estimator.nodes", "cp_estimator.commands", "cp_estimator.bags",
                             "cp_sim.bridge_pass", "cp_sim.modes_cli", "cp_sim.study"), (
        f"{pkg} {name}: {module} is not in a part that users run")
    assert callable(getattr(importlib.import_module(module), func))


@pytest.mark.parametrize("pkg", ["cp_msgs_py", "cp_estimator", "cp_sim"])
def test_every_module_imports(pkg):
    root = importlib.import_module(pkg)
    names = [info.name for info in pkgutil.walk_packages(root.__path__, pkg + ".")]
    assert names
    for name in names:
        importlib.import_module(name)


@pytest.mark.parametrize("module,path", [(m, p) for m, p in MODULES if p.endswith("__init__.py")],
                         ids=[m for m, p in MODULES if p.endswith("__init__.py")])
def test_every_package_has_a_map(module, path):
    doc = ast.get_docstring(ast.parse(open(path, encoding="utf-8").read()))
    assert doc and len(doc) > 40, f"{module}: its __init__ docstring is the package's map"


@pytest.mark.parametrize("pkg,name,target", ENTRY_POINTS, ids=[f"{p}:{n}" for p, n, _ in ENTRY_POINTS])
def test_help_into_a_closed_pipe_ends_quietly(pkg, name, target):
    """`ros2 run PKG EXE --help | head -1` where the reader has gone before the usage is written:
    no traceback, whatever the command."""
    import subprocess
    proc = subprocess.Popen(["ros2", "run", pkg, name, "--help"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()                      # the reader goes away first, so every write fails
    _, err = proc.communicate(timeout=60)
    assert b"Traceback" not in err, err.decode(errors="replace")[-400:]
