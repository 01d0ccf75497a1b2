"""The CLI answers --help and argument errors without importing the heavy dependencies
(CasADi, MuJoCo, python-control, SciPy, Matplotlib, NumPy): each sub-command imports its own
modules when it runs (benchmarks/cli_startup.py times it)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "casadi", "mujoco", "control", "matplotlib", "hamrgen.api")


def python(code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=60)


def test_parsing_imports_nothing_heavy():
    """Every sub-command's parser built and an argument error raised, in a fresh
    interpreter: none of the heavy modules is loaded."""
    proc = python(
        "import sys, contextlib, io\n"
        "from hamrgen.cli import main\n"
        "with contextlib.redirect_stderr(io.StringIO()) as err:\n"
        "    try:\n"
        "        main(['run', '--freq', 'x'])\n"
        "    except SystemExit as exc:\n"
        "        assert exc.code == 2, exc.code\n"
        "assert 'invalid float value' in err.getvalue(), err.getvalue()\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]", f"imported at start-up: {proc.stdout}"


def test_the_api_names_resolve_on_use():
    """`import hamrgen` is light; its API names load hamrgen.api when used. hamrgen.design
    is the subpackage, before and after it is imported, and the API's design function is
    hamrgen.design_robot (no module class swap keeps the two apart)."""
    proc = python(
        "import sys, types, hamrgen\n"
        "assert 'hamrgen.api' not in sys.modules\n"
        "assert type(sys.modules['hamrgen']) is types.ModuleType\n"
        "assert hamrgen.design is sys.modules['hamrgen.design']\n"
        "from hamrgen.design import artifact\n"
        "from hamrgen import api\n"
        "assert hamrgen.design_robot is api.design and hamrgen.run is api.run\n"
        "assert isinstance(hamrgen.design, types.ModuleType), hamrgen.design\n"
        "import hamrgen.design.pipeline as p\n"
        "assert p.Design is hamrgen.Design\n"
        "assert all(hasattr(hamrgen, n) for n in hamrgen.__all__)\n"
        "assert set(hamrgen.__all__) <= set(dir(hamrgen))\n")
    assert proc.returncode == 0, proc.stderr


def test_sil_help_still_lists_the_faults():
    """The fault names in `hamrgen sil --help` come from the fault campaign, imported only
    when that help is printed."""
    proc = python("from hamrgen.cli import main\nmain(['sil', '--help'])")
    assert proc.returncode == 0, proc.stderr
    proc2 = python("from hamrgen.sil import faults\nprint(', '.join(faults.FAULTS))")
    names = proc2.stdout.strip()
    assert names and names.replace(" ", "") in "".join(proc.stdout.split()), proc.stdout


def test_every_command_has_its_own_parser_from_the_shared_groups():
    """build_parser is the list of per-command parsers (cli.COMMANDS); the shared groups
    give every command the same --robot / --design / --firmware / --quiet."""
    from hamrgen import cli

    ap = cli.build_parser()
    sub = next(a for a in ap._actions if isinstance(a, cli.argparse._SubParsersAction))
    assert list(sub.choices) == ["robot", "simulate", "identify", "design", "reference",
                                 "codegen", "build", "sil", "pil", "run", "sweep",
                                 "sweep-report"]
    assert len(cli.COMMANDS) == len(sub.choices)
    for argv, func in ((["build", "--quiet", "--k-p", "2e11"], cli.cmd_build),
                       (["sil", "--design", "d.json", "--firmware", "fw"], cli.cmd_sil),
                       (["pil", "--design", "d.json", "--replicas", "1"], cli.cmd_pil),
                       (["design", "--out", "d.json", "--k-i", "derived"], cli.cmd_design),
                       (["run", "--gait", "trot", "--freq", "30", "--out", "r.npz"], cli.cmd_run),
                       (["robot", "show", "--robot", "x.toml"], cli.cmd_robot_show)):
        assert ap.parse_args(argv).func is func, argv
    help_of = {c: p.format_help() for c, p in sub.choices.items()}
    for c in ("simulate", "identify", "design", "reference", "build", "run"):
        assert "--robot FILE" in help_of[c], c
    for c in ("codegen", "sil", "pil"):
        assert "--design DESIGN" in help_of[c], c
