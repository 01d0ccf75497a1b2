"""Build every robot of the variant family (hamrgen.robot.variants) and print a table:
variant, worst E_est and E_cont of the SIL (fixed-point C in the loop), the verdict, the
physical limit named for a failure, and the build time.

Run: python benchmarks/robot_variants.py [--only NAME ...] [--out DIR] [--json FILE]
         [--k-i derived]
(each build takes 5-6 minutes on 2 cores: the whole family about two hours). ``--k-i
derived`` builds every variant with integral action on the lifts, off on the rig's fixed
floor (docs/design.md, "Integral action"), as ``hamrgen build --k-i derived`` does.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from hamrgen.api import DesignOptions, build
from hamrgen.report.build import limits_met
from hamrgen.robot.load import embedded_text, parse
from hamrgen.robot.variants import Variant, apply, family


def worst(tree: dict) -> float:
    if isinstance(tree, dict):
        return max(worst(v) for v in tree.values())
    return float(tree)


def build_variant(v: Variant | None, root: Path, options: DesignOptions = DesignOptions()) -> dict:
    text = embedded_text("hamr") if v is None else apply(embedded_text("hamr"), v)
    name = "default" if v is None else v.name
    robot = parse(text, f"variant {name}")
    t0 = time.perf_counter()
    res = build(robot, root / name, options, progress=None)
    seconds = time.perf_counter() - t0
    doc = res.report
    return {"variant": name, "change": "none" if v is None else v.description,
            "worst_E_est": worst(doc["E_est"]), "worst_E_cont": worst(doc["E_cont"]),
            "ok": res.ok, "failed": res.failed_metrics,
            "limits": limits_met(res.checks, doc.get("limits", [])),
            "seconds": round(seconds, 1)}


def table(rows: list[dict]) -> str:
    lines = ["| variant | change | worst E_est % | worst E_cont % | verdict | build s |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        verdict = "within bounds" if r["ok"] else "FAILED: " + "; ".join(r["failed"][:3]) + (
            f" (+{len(r['failed']) - 3} more)" if len(r["failed"]) > 3 else "")
        if not r["ok"] and r["limits"]:
            verdict += " -- limit: " + r["limits"][0]
        lines.append(f"| {r['variant']} | {r['change']} | {r['worst_E_est']:.1f} | "
                     f"{r['worst_E_cont']:.1f} | {verdict} | {r['seconds']:.0f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", action="append", help="variant name (repeat); 'default' too")
    ap.add_argument("--out", default=None, help="folder for the builds (default: temporary)")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    ap.add_argument("--k-i", default=None, choices=("derived",),
                    help="integral action on the lifts (default: none, the paper's law)")
    args = ap.parse_args()
    variants: list[Variant | None] = [None, *family()]
    if args.only:
        variants = [v for v in variants if (v.name if v else "default") in args.only]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.out) if args.out else Path(tmp)
        rows = []
        for v in variants:
            rows.append(build_variant(v, root, DesignOptions(k_i=None) if args.k_i else DesignOptions()))
            print(table(rows[-1:]).splitlines()[-1], flush=True)
    print()
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
