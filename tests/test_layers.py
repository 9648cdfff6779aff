"""The tree is the architecture: the ground station needs no simulator, and imports go one way."""

import ast
import subprocess
import sys
from pathlib import Path

SITL = Path(__file__).resolve().parents[1] / "sitl"
LAYERS = ["contract", "util", "reference", "model", "control", "sim", "autopilot", "logger", "link", "process",
          "tools"]
"""Lowest first: a layer imports only from layers before it (and ``sitl.jit``, the kernels' decorator)."""


def test_the_ground_station_loads_no_numba_and_of_sitl_only_the_contract_the_utilities_and_the_references():
    code = ("import sys, gcs_tools.apps.cli, gcs_tools.apps.demo, gcs_tools.flight.fly, gcs_tools.logs.logger, "
            "gcs_tools.analysis.score, gcs_tools.analysis.plot, gcs_tools.analysis.compare, gcs_tools.apps.soak, "
            "gcs_tools.view.viewer, gcs_tools.view.scene; "
            "print('\\n'.join(sorted(m for m in sys.modules if m.split('.')[0] in ('sitl', 'numba'))))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert not [m for m in loaded if m.startswith("numba")]
    shared = ("sitl.contract", "sitl.util", "sitl.reference")
    inside = shared + tuple(f"{package}." for package in shared)
    outside = [m for m in loaded if m != "sitl" and not m.startswith(inside)]
    assert not outside, outside
    assert "sitl.contract.modes" in loaded  # the check sees what it should


def test_the_contract_and_the_utilities_are_pure_python():
    code = ("import sys, pkgutil, importlib, sitl.contract as c, sitl.util as u; "
            "[importlib.import_module(f'{p.__name__}.{m.name}') for p in (c, u) "
            "for m in pkgutil.iter_modules(p.__path__)]; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'numba', 'scipy')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def imported_sitl_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("sitl"):
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("sitl")}
    return out


def test_imports_go_one_way_between_the_layers():
    wrong = []
    for layer_index, layer in enumerate(LAYERS):
        for path in (SITL / layer).rglob("*.py"):
            for module in imported_sitl_modules(path):
                parts = module.split(".")
                if len(parts) < 2 or parts[1] not in LAYERS:
                    continue  # sitl, sitl.jit
                if LAYERS.index(parts[1]) > layer_index:
                    wrong.append(f"{path.relative_to(SITL)} imports {module}")
    assert not wrong, wrong


def test_no_two_modules_share_a_name():
    names = [p.stem for p in SITL.rglob("*.py") if p.stem != "__init__"]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)


def module_imports(root: Path, modules: dict[str, Path], name: str) -> set[str]:
    """The project modules ``name`` imports, at its top or in a function (a typing-only import under
    ``if TYPE_CHECKING:`` is not an import at run time and is left out)."""
    path = modules[name]
    tree = ast.parse(path.read_text())
    typing_only = {id(sub) for node in ast.walk(tree) if isinstance(node, ast.If)
                   and "TYPE_CHECKING" in ast.unparse(node.test) for sub in ast.walk(node)}
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return {m for m in out if m in modules and m != name}


def test_no_import_circle_between_files():
    root = SITL.parent
    modules = {}
    for package in ("sitl", "gcs_tools"):
        for path in (root / package).rglob("*.py"):
            parts = list(path.relative_to(root).with_suffix("").parts)
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {name: module_imports(root, modules, name) for name in modules}
    assert graph["gcs_tools.view.viewer"] >= {"gcs_tools.view.scene", "gcs_tools.logs.flightlog"}  # sees imports
    circles, done = [], set()

    def visit(name: str, path: list[str]) -> None:
        if name in path:
            circles.append(path[path.index(name):] + [name])
            return
        if name in done:
            return
        for imported in sorted(graph[name]):
            visit(imported, [*path, name])
        done.add(name)

    for name in sorted(graph):
        visit(name, [])
    assert not circles, circles[:5]
