"""The arrows point one way (docs/architecture.md): read every module's imports."""

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
OURS = {"protocol", "sitl", "service"}


def imports_of(package: str) -> dict[str, set[str]]:
    """Module path -> the modules it imports, relative imports resolved to dotted names."""
    found = {}
    for path in (ROOT / package).rglob("*.py"):
        here = list(path.relative_to(ROOT).parent.parts)  # the importing module's package
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = here[:len(here) - node.level + 1] if node.level else []
                names.add(".".join(base + ([node.module] if node.module else [])))
        found[str(path.relative_to(ROOT))] = names
    return found


@pytest.mark.parametrize("package,allowed", [("protocol", {"protocol"}), ("sitl", {"protocol", "sitl"})])
def test_lower_layers_import_nothing_above_them(package, allowed):
    for module, names in imports_of(package).items():
        ours = {name.split(".")[0] for name in names} & OURS
        assert ours <= allowed, f"{module} imports {sorted(ours - allowed)}"


def test_the_planner_imports_only_numerics_and_the_units():
    for module, names in imports_of("service/planning").items():
        outside = {n for n in names if n.split(".")[0] in OURS and n != "protocol.frames"
                   and not n.startswith("service.planning")}
        assert not outside, f"{module} imports {sorted(outside)}"
