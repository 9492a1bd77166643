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


def test_the_program_collects_no_garbage_while_it_imports():
    """`python -m sim` turns the collector off before its first import (sim.cli.main turns it
    on again, what start-up built frozen): the imports' collections and the exit's
    collection of everything they built were a fifth of a `sim serve` start-up."""
    tree = ast.parse((SIM / "__main__.py").read_text())
    calls = [ast.unparse(n) for n in tree.body]
    first_import = next(i for i, n in enumerate(tree.body)
                        if isinstance(n, ast.ImportFrom) and n.level == 1)
    assert "gc.disable()" in calls[:first_import], calls


def test_a_callers_command_line_leaves_its_collector_alone(capsys):
    """main(argv) in a caller's process (the tests') neither freezes its objects nor turns
    its collector off or on."""
    import gc
    import io
    import logging
    import socket

    from sim.cli import build_parser, main, serve

    frozen = gc.get_freeze_count()
    assert gc.isenabled()
    assert main(["serve", "--map", "no-such-map"]) == 2
    assert main(["--version"]) == 0
    assert gc.isenabled() and gc.get_freeze_count() == frozen
    loggers = [logging.getLogger(n) for n in ("sim", "sim.server", "sim.vehicle", "sim.mission")]
    levels = [lg.level for lg in loggers]  # serve() sets them: put back for the other tests
    gc.disable()  # a caller that has it off keeps it off, serving too
    try:
        assert main(["serve", "--map", "no-such-map"]) == 2
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:  # where it sends
            gcs.bind(("127.0.0.1", 0))
            args = build_parser().parse_args([
                "serve", "--map", "map1", "--vehicles", "1", "--duration", "0.1",
                "--speedup", "100", "--quiet", "--out-ports", str(gcs.getsockname()[1])])
            assert serve(args, io.StringIO(), should_stop=lambda: False) == 0
        assert not gc.isenabled() and gc.get_freeze_count() == frozen
    finally:
        gc.enable()
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)
    capsys.readouterr()
