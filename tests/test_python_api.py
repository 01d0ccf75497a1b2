"""The public Python API (docs/python-api.md): its names, its frozen result types, and the
guide's example script, run as written."""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import hamrgen

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "python-api.md"


def example_script() -> str:
    """The first ```python block of docs/python-api.md."""
    m = re.search(r"^```python\n(.*?)^```", GUIDE.read_text(), re.S | re.M)
    assert m, f"{GUIDE} has no ```python block"
    return m.group(1)


def test_all_names_exist():
    assert len(set(hamrgen.__all__)) == len(hamrgen.__all__)
    missing = [n for n in hamrgen.__all__ if not hasattr(hamrgen, n)]
    assert not missing, f"hamrgen.__all__ names what hamrgen lacks: {missing}"
    for name in ("load_robot", "identify", "design_robot", "generate", "validate", "build",
                 "load_design", "save_design"):
        assert callable(getattr(hamrgen, name)), name


@pytest.mark.parametrize("name", ["Identification", "Design", "Firmware", "Validation",
                                  "BuildResult"])
def test_result_types_are_frozen_dataclasses(name):
    cls = getattr(hamrgen, name)
    assert dataclasses.is_dataclass(cls), name
    assert cls.__dataclass_params__.frozen, f"{name} is not frozen"


def test_options_are_frozen_dataclasses():
    for cls in (hamrgen.IdentOptions, hamrgen.DesignOptions, hamrgen.ReferenceSet):
        assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen, cls.__name__
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(cls(), dataclasses.fields(cls)[0].name, None)


def test_errors_are_user_errors():
    for name in ("RobotError", "TrajectoryError", "IdentificationError", "DesignError",
                 "CodegenError"):
        assert issubclass(getattr(hamrgen, name), hamrgen.UserError), name


def test_load_and_save_design_round_trip(tmp_path):
    """hamrgen.save_design writes the design file `hamrgen design` writes; load_design reads
    it back to the same design (its generated core has the same hash)."""
    import gzip

    from hamrgen.checks.fuzz import TEST_DESIGN
    from hamrgen.codegen.render import build_core

    src = tmp_path / "in.json"
    src.write_bytes(gzip.decompress(TEST_DESIGN.read_bytes()))
    des = hamrgen.load_design(src)
    assert isinstance(des, hamrgen.Design)
    out = tmp_path / "out.json"
    hamrgen.save_design(des, out, {"note": "kept"})
    again = hamrgen.load_design(str(out))
    assert build_core(again).design_hash == build_core(des).design_hash
    assert "kept" in out.read_text()               # the report is stored beside the design
    # a design kept compressed reads as itself (`hamrgen run --design x.json.gz` too)
    assert build_core(hamrgen.load_design(TEST_DESIGN)).design_hash == build_core(des).design_hash


def test_load_design_refuses_a_file_that_is_not_one(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text("{}")
    with pytest.raises(hamrgen.UserError, match="x.json"):
        hamrgen.load_design(bad)
    gz = tmp_path / "x.json.gz"
    gz.write_text("not gzip")
    with pytest.raises(hamrgen.UserError, match="x.json.gz: not a readable design file"):
        hamrgen.load_design(gz)


def test_guide_example_runs(tmp_path):
    """The guide's script, in a fresh interpreter and an empty working folder, importing
    this checkout's hamrgen. It asserts its own results (bit-exact firmware, a refused
    pairing); it takes ~20-25 s with the plant model cached."""
    script = tmp_path / "example.py"
    script.write_text(example_script())
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in
                                         env.get("PYTHONPATH", "").split(os.pathsep) if p])
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"example failed:\n{proc.stdout}\n{proc.stderr}"
    assert "bit exact: True" in proc.stdout, proc.stdout
    assert not any(p.name != script.name for p in tmp_path.iterdir()), \
        "the example left files in its working folder"
