"""sim.vehicle, sim.inbox and sim.telemetry import one way (vehicle -> inbox -> telemetry ->
state), also counting the imports made only for type checking; at run time no sim module
imports itself round a circle."""

import ast
from pathlib import Path

SIM = Path(__file__).resolve().parents[2] / "sim"
MODULES = {p.stem for p in SIM.glob("*.py")}


def imports_of(module: str, *, typing_too: bool = True) -> set[str]:
    """The sim modules `module` imports (with `typing_too`, also under TYPE_CHECKING)."""
    tree = ast.parse((SIM / f"{module}.py").read_text())
    skip = set()
    if not typing_too:
        for node in ast.walk(tree):
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                skip.update(id(n) for b in node.body for n in ast.walk(b))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1 and id(node) not in skip:
            found.update([node.module.split(".")[0]] if node.module else
                         [a.name for a in node.names])
    return found & MODULES


def test_vehicle_inbox_and_telemetry_import_each_other_in_no_circle():
    assert {"inbox", "telemetry", "state"} <= imports_of("vehicle")
    assert "telemetry" in imports_of("inbox")
    for m in ("inbox", "telemetry", "state"):
        assert "vehicle" not in imports_of(m), m
    assert "inbox" not in imports_of("telemetry") | imports_of("state")
    assert "telemetry" not in imports_of("state")


def test_no_import_circle_at_run_time():
    graph = {m: imports_of(m, typing_too=False) for m in MODULES}
    done, active = set(), []

    def visit(m):
        assert m not in active, " -> ".join([*active[active.index(m):], m])
        if m in done:
            return
        active.append(m)
        for n in sorted(graph[m]):
            visit(n)
        active.pop()
        done.add(m)

    for m in sorted(MODULES):
        visit(m)
