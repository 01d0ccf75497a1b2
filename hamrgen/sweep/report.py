"""`hamrgen sweep-report`: the paper's figures and tables from a sweep's database.

- ``contours-<robot>-<gait>.png``: Fig. 8, contour maps of nu, sigma and epsilon over (S1, S2)
  for trot and (S1, S3) for pronk, one column per stride frequency; backward locomotion
  (v < 0) outlined and hatched, infeasible grid points marked x, failed ones o.
- ``baselines-<robot>.png``: Fig. 9, the best (fastest) closed-loop trial per frequency and
  gait against the coupled and decoupled open-loop sinusoids RMS-matched to it.
- ``report.md``: the counts, the ranges beside the paper's hardware ranges, the best trials
  against their baselines, and the grid tables behind the maps.

Only ok closed-loop trials make the maps (the mean over seeds); every file is written aside
and renamed into place together.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hamrgen._version import __version__  # noqa: E402
from hamrgen.atomic import check_folder, staged  # noqa: E402
from hamrgen.sweep.db import rows  # noqa: E402
from hamrgen.sweep.optimise import score  # noqa: E402
from hamrgen.whole.run import PAPER_RANGES  # noqa: E402

METRICS = (("nu", "ν"), ("sigma", "σ"), ("epsilon", "ε"))
SHAPE = {"trot": ("s2", "S2 (% A_L)"), "pronk": ("s3", "S3 (% T)")}
BASELINES = ("open-loop coupled", "open-loop decoupled")


def _closed(rs: list[dict]) -> list[dict]:
    """The grid's closed-loop trials (not the baselines, not the optimiser's candidates)."""
    return [r for r in rs if r["mode"] == "closed-loop" and r["origin"] == "grid"]


def _cells(rs: list[dict], gait: str, freq: float) -> dict[tuple[float, float], list[dict]]:
    out: dict[tuple[float, float], list[dict]] = defaultdict(list)
    key = SHAPE[gait][0]
    for r in rs:
        if r["gait"] == gait and r["freq_Hz"] == freq:
            out[(r["s1"], r[key])].append(r)
    return out


def _mean(cell: list[dict], metric: str) -> float:
    vals = [r[metric] for r in cell if r["status"] == "ok" and r[metric] is not None]
    return float(np.mean(vals)) if vals else float("nan")


def best_trials(rs: list[dict]) -> dict[tuple[str, str, float], dict]:
    """The fastest ok closed-loop trial per (robot, gait, frequency)."""
    best: dict[tuple[str, str, float], dict] = {}
    for r in _closed(rs):
        k = (r["robot"], r["gait"], r["freq_Hz"])
        if r["status"] == "ok" and (k not in best or r["v_mm_s"] > best[k]["v_mm_s"]):
            best[k] = r
    return best


def baseline_of(rs: list[dict], best: dict, mode: str) -> dict | None:
    shape = SHAPE[best["gait"]][0]
    for r in rs:
        if (r["mode"] == mode and r["robot"] == best["robot"] and r["gait"] == best["gait"]
                and r["freq_Hz"] == best["freq_Hz"] and r["s1"] == best["s1"]
                and r[shape] == best[shape] and r["seed"] == best["seed"]
                and r["seconds"] == best["seconds"]):
            return r
    return None


def plot_contours(rs: list[dict], robot: str, gait: str, path: Path) -> None:
    freqs = sorted({r["freq_Hz"] for r in rs if r["robot"] == robot and r["gait"] == gait})
    mine = [r for r in _closed(rs) if r["robot"] == robot and r["gait"] == gait]
    s1s = sorted({r["s1"] for r in mine})
    shapes = sorted({r[SHAPE[gait][0]] for r in mine})
    fig, axes = plt.subplots(len(METRICS), len(freqs), figsize=(2.6 * len(freqs) + 1, 7.5),
                             squeeze=False, sharex=True, sharey=True)
    X, Y = np.meshgrid(s1s, shapes, indexing="ij")
    for j, f in enumerate(freqs):
        cells = _cells(mine, gait, f)
        v = np.array([[_mean(cells.get((a, b), []), "v_mm_s") for b in shapes] for a in s1s])
        for i, (m, label) in enumerate(METRICS):
            ax = axes[i, j]
            z = np.array([[_mean(cells.get((a, b), []), m) for b in shapes] for a in s1s])
            zm = np.ma.masked_invalid(z)
            if len(s1s) > 1 and len(shapes) > 1 and zm.count() >= 4:
                cs = ax.contourf(X, Y, zm, levels=12, cmap="viridis")
                fig.colorbar(cs, ax=ax, fraction=0.046, pad=0.02)
                vm = np.ma.masked_invalid(v)
                if vm.min() < 0 < vm.max():   # backward locomotion outlined and hatched
                    ax.contour(X, Y, vm, levels=[0.0], colors="k", linewidths=1.5)
                    ax.contourf(X, Y, vm, levels=[vm.min() - 1, 0.0], colors="none", hatches=["//"])
            else:
                sc = ax.scatter(X.ravel(), Y.ravel(), c=z.ravel(), cmap="viridis", s=60)
                fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.02)
            for (a, b), cell in cells.items():
                st = {r["status"] for r in cell}
                if "infeasible" in st:
                    ax.plot(a, b, "x", color="red", ms=9, mew=2, clip_on=False)
                elif "ok" not in st:
                    ax.plot(a, b, "o", mfc="none", color="red", ms=9, clip_on=False)
            if i == 0:
                ax.set_title(f"{f:g} Hz")
            if j == 0:
                ax.set_ylabel(f"{label}\n{SHAPE[gait][1]}")
            if i == len(METRICS) - 1:
                ax.set_xlabel("S1 (% T)")
    fig.suptitle(f"{robot}, {gait}: ν, σ, ε over the grid (x infeasible, o failed, "
                 "hatched: backward)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_baselines(rs: list[dict], robot: str, gaits: list[str], path: Path) -> None:
    best = best_trials(rs)
    fig, axes = plt.subplots(len(gaits), len(METRICS), figsize=(12, 3.4 * len(gaits)),
                             squeeze=False)
    for i, g in enumerate(gaits):
        pts = sorted((k[2], b) for k, b in best.items() if k[0] == robot and k[1] == g)
        f = [p[0] for p in pts]
        for j, (m, label) in enumerate(METRICS):
            ax = axes[i, j]
            ax.plot(f, [p[1][m] for p in pts], "o-", label="closed loop (best trial)")
            for mode, style in zip(BASELINES, ("s--", "^:")):
                ys = []
                for _, b in pts:
                    r = baseline_of(rs, b, mode)
                    ys.append(r[m] if r is not None and r["status"] == "ok" else np.nan)
                ax.plot(f, ys, style, label=mode.split()[-1] + " sinusoids")
            ax.axhline(0.0, color="0.7", lw=0.8)
            ax.set_xlabel("stride frequency (Hz)")
            ax.set_ylabel(label)
            ax.set_title(f"{g}: {label}")
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.suptitle(f"{robot}: best closed-loop trial against RMS-matched open-loop sinusoids")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _fmt(x, digits: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{digits}f}"


def markdown(rs: list[dict], db: Path) -> str:
    closed = _closed(rs)
    lines = [f"# Sweep report\n\nDatabase `{db}`, hamrgen {__version__}. Trials: closed-loop grid "
             "points (every one runs the generated fixed-point firmware in the loop, every tick "
             "checked against the Python twin); baselines: the paper's open-loop sinusoids, "
             "RMS-matched to the best trial.\n",
             "## Trials\n", "| robot | gait | trials | ok | bit-exact | infeasible | failed | lost |",
             "|---|---|---|---|---|---|---|---|"]
    groups = sorted({(r["robot"], r["gait"]) for r in closed})
    for rb, g in groups:
        c = [r for r in closed if r["robot"] == rb and r["gait"] == g]
        n = lambda s: sum(r["status"] == s for r in c)  # noqa: E731
        exact = sum(r["status"] == "ok" and bool(r["bit_exact"]) for r in c)
        lines.append(f"| {rb} | {g} | {len(c)} | {n('ok')} | {exact} | {n('infeasible')} | "
                     f"{n('failed')} | {n('lost')} |")
    reasons = sorted({(r["robot"], r["gait"], r["s1"], r["s2"], r["s3"], r["error"])
                      for r in closed if r["status"] == "infeasible"}, key=str)
    if reasons:
        lines += ["\n### Infeasible grid points (recorded, not rescaled; every frequency)\n"]
        lines += [f"- {rb} {g} S1 {s1:g} {'S2' if g == 'trot' else 'S3'} "
                  f"{(s2 if g == 'trot' else s3):g}: {e}" for rb, g, s1, s2, s3, e in reasons]
    failed = [r for r in rs if r["status"] in ("failed", "lost")]
    if failed:
        lines += ["\n### Failed trials\n"] + [f"- `{r['key']}`: {r['error']}" for r in failed]
    lines += ["\n## Where the simulated robot lands beside the paper's hardware ranges\n",
              "Over the ok closed-loop trials (min – max); the paper's 200 hardware trials per "
              "gait in brackets.\n",
              "| robot | gait | v (mm/s) | σ | ε | COT |", "|---|---|---|---|---|---|"]
    for rb, g in groups:
        ok = [r for r in closed if r["robot"] == rb and r["gait"] == g and r["status"] == "ok"]
        if not ok:
            continue
        p = PAPER_RANGES[g]
        rng = lambda k, d=2: f"{_fmt(min(r[k] for r in ok), d)} – {_fmt(max(r[k] for r in ok), d)}"  # noqa: E731
        lines.append(f"| {rb} | {g} | {rng('v_mm_s', 0)} [{p['v_mm_per_s'][0]}–{p['v_mm_per_s'][1]}] "
                     f"| {rng('sigma')} [{p['sigma'][0]}–{p['sigma'][1]}] "
                     f"| {rng('epsilon', 3)} [{p['epsilon'][0]}–{p['epsilon'][1]}] "
                     f"| {rng('cot')} [{p['cot'][0]}–{p['cot'][1]}] |")
    lines += ["\nε = m g v / P with P the net motional power Σ mean(i^m V^m) over the window "
              "(paper-notes.md): where the simulated actuators return nearly as much energy as "
              "they take over a stride, P is small or negative and ε, COT become large or "
              "change sign; the hardware's measured power has losses the model lacks."]
    best = best_trials(rs)
    lines += ["\n## Best trial per frequency against the open-loop sinusoids (Fig. 9)\n",
              "v in mm/s; closed / coupled / decoupled. *beats coupled*: the closed loop's ν "
              "above the coupled sinusoids'.\n",
              "| robot | gait | f (Hz) | shape (S1, S2/S3) | v | ν | σ | ε | beats coupled |",
              "|---|---|---|---|---|---|---|---|---|"]
    for (rb, g, f), b in sorted(best.items()):
        base = [baseline_of(rs, b, m) for m in BASELINES]
        trio = lambda k, d=2: " / ".join(  # noqa: E731
            [_fmt(b[k], d)] + [_fmt(x[k], d) if x is not None and x["status"] == "ok" else "-"
                               for x in base])
        cpl = base[0]
        beats = "-" if cpl is None or cpl["status"] != "ok" else (
            "yes" if b["nu"] > cpl["nu"] else "no")
        shape = b["s2"] if g == "trot" else b["s3"]
        lines.append(f"| {rb} | {g} | {f:g} | {b['s1']:g}, {shape:g} | {trio('v_mm_s', 0)} | "
                     f"{trio('nu')} | {trio('sigma')} | {trio('epsilon', 3)} | {beats} |")
    lines += ["\nSpeed across the frequencies (v of the best trial; of its coupled sinusoids):\n"]
    for rb, g in groups:
        pts = [(b, baseline_of(rs, b, BASELINES[0])) for (r, gg, _), b in sorted(best.items())
               if r == rb and gg == g]
        cl = [b["v_mm_s"] for b, _ in pts]
        cp = [c["v_mm_s"] for _, c in pts if c is not None and c["status"] == "ok"]
        if cl:
            lines.append(f"- {rb} {g}: closed loop {min(cl):.0f} – {max(cl):.0f} mm/s"
                         + (f"; coupled {min(cp):.0f} – {max(cp):.0f} mm/s" if cp else "")
                         + f"; the closed loop beats the coupled sinusoids at "
                         f"{sum(1 for b, c in pts if c is not None and c['status'] == 'ok' and b['nu'] > c['nu'])}"
                         f" of the {len(cp)} frequencies with an ok baseline (of {len(pts)})")
    lines += _searched(rs)
    lines += ["\n## The grid (ν / σ / ε per cell, mean over seeds)\n"]
    for rb, g in groups:
        key = SHAPE[g][0]
        mine = [r for r in closed if r["robot"] == rb and r["gait"] == g]
        shapes = sorted({r[key] for r in mine})
        for f in sorted({r["freq_Hz"] for r in mine}):
            cells = _cells(mine, g, f)
            lines += [f"\n### {rb}, {g}, {f:g} Hz\n",
                      f"| S1 \\ {key.upper()} | " + " | ".join(f"{s:g}" for s in shapes) + " |",
                      "|---|" + "---|" * len(shapes)]
            for s1 in sorted({r["s1"] for r in mine}):
                row = []
                for s in shapes:
                    cell = cells.get((s1, s), [])
                    st = {r["status"] for r in cell}
                    row.append("infeasible" if "infeasible" in st else
                               "failed" if cell and "ok" not in st else
                               f"{_fmt(_mean(cell, 'nu'))} / {_fmt(_mean(cell, 'sigma'))} / "
                               f"{_fmt(_mean(cell, 'epsilon'), 3)}" if cell else "")
                lines.append(f"| {s1:g} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _searched(rs: list[dict]) -> list[str]:
    """The optimiser's searches against the best grid trial they started from."""
    origins = sorted({r["origin"] for r in rs if r["origin"] != "grid"})
    lines: list[str] = []
    for origin in origins:
        objective = origin.split("-", 1)[1]
        grid = _closed(rs)
        cands = [r for r in rs if r["origin"] == origin]
        lines += [f"\n## Beyond the grid: --optimise {objective}\n",
                  f"The best grid trial by {objective} against the best of the search's "
                  "candidates (the objective: v mm/s, σ, or ε = 1/COT of a forward gait).\n",
                  "| robot | gait | f (Hz) | grid best (S1, S2/S3) | searched best (S1, S2/S3) | "
                  "gain | candidates (ok, bit-exact) |", "|---|---|---|---|---|---|---|"]
        for rb, g, f in sorted({(r["robot"], r["gait"], r["freq_Hz"]) for r in cands}):
            pick = lambda pool: max((r for r in pool if r["robot"] == rb and r["gait"] == g  # noqa: E731
                                     and r["freq_Hz"] == f), default=None,
                                    key=lambda r: score(r, objective))
            gb, cb = pick(grid), pick(cands)
            mine = [r for r in cands if r["robot"] == rb and r["gait"] == g and r["freq_Hz"] == f]
            shp = lambda r: f"{r['s1']:g}, {r['s2'] if g == 'trot' else r['s3']:g}"  # noqa: E731
            sg, sc = score(gb, objective), score(cb, objective)
            lines.append(f"| {rb} | {g} | {f:g} | {_fmt(sg, 3)} ({shp(gb)}) | {_fmt(sc, 3)} "
                         f"({shp(cb)}) | {_fmt(sc - sg, 3)} | {len(mine)} "
                         f"({sum(r['status'] == 'ok' for r in mine)}, "
                         f"{sum(bool(r['bit_exact']) for r in mine if r['status'] == 'ok')}) |")
    return lines


def sweep_report(db: Path, out: Path) -> Path:
    """Write the figures and report.md of database ``db`` into folder ``out``; the
    report's path."""
    rs = rows(Path(db))
    out = Path(out)
    check_folder(out)
    closed = _closed(rs)
    pairs = sorted({(r["robot"], r["gait"]) for r in closed})
    robots = sorted({p[0] for p in pairs})
    targets = ([out / f"contours-{rb}-{g}.png" for rb, g in pairs]
               + [out / f"baselines-{rb}.png" for rb in robots] + [out / "report.md"])
    with staged(targets) as tmps:
        for (rb, g), tmp in zip(pairs, tmps):
            plot_contours(rs, rb, g, tmp)
        for rb, tmp in zip(robots, tmps[len(pairs):]):
            plot_baselines(rs, rb, sorted({g for r, g in pairs if r == rb}), tmp)
        tmps[-1].write_text(markdown(rs, Path(db)))
    return out / "report.md"


__all__ = ["sweep_report", "markdown", "best_trials", "baseline_of", "plot_contours",
           "plot_baselines"]
