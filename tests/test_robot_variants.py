"""The robot family (hamrgen.robot.variants): every variant builds within the bounds, or
fails with the verdict of a failed build (exit 3) naming the physical limit met."""

from __future__ import annotations

import pytest

from hamrgen.api import build
from hamrgen.report.build import limits_met
from hamrgen.robot.load import embedded_text, parse
from hamrgen.robot.variants import apply, family


def test_every_variant_is_a_valid_description_with_its_change():
    base = parse(embedded_text("hamr"), "hamr")
    for v in family():
        robot = parse(apply(embedded_text("hamr"), v), v.name)
        assert robot.name == f"hamr-{v.name}"
        assert robot.data != base.data, v.name


@pytest.mark.slow
@pytest.mark.parametrize("variant", family(), ids=lambda v: v.name)
def test_variant_builds_within_bounds_or_fails_with_a_named_limit(variant, tmp_path):
    robot = parse(apply(embedded_text("hamr"), variant), variant.name)
    res = build(robot, tmp_path / variant.name)
    assert res.checks["bit_exact"] and res.checks["dac_in_range"]
    if not res.ok:
        assert res.failed_metrics
        assert res.report.get("limits"), "a failed verdict names the physical limit"
        named = limits_met(res.checks, res.report["limits"])
        for line in res.checks["over_bounds"]:
            metric = line.split(" =")[0]
            assert any(metric in x or x.startswith(metric.split(".")[0]) for x in named), (line, named)
