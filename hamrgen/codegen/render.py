"""Render a design's fixed-point core into C files through the jinja2 templates.

``templates/hamr_<file>.j2`` produces ``<prefix>_<file>`` (acados' naming: every generated
symbol, macro and file carries the prefix, so two cores link into one image). Which
templates and which hand-written support files of ``firmware/`` a folder gets is each
target's to say (:mod:`hamrgen.codegen.sources`); this module prints them. Generation is
deterministic (same design and prefix, same bytes). Regenerating replaces only the files
the folder's manifest (``core.json``) lists as generated and never touches other files.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import jinja2
import numpy as np

from hamrgen._version import __version__
from hamrgen.codegen.plan import (BASIS_BITS, LEARN_TAGS, Program, build_programs, learning_gains,
                                 learning_harmonics)
from hamrgen.codegen.sources import FOLDER_SOURCES, SourceSet, TemplateFile
from hamrgen.codegen.telemetry import TELEMETRY_BYTES
from hamrgen.design.artifact import to_document
from hamrgen.design.learning import DECIMATION
from hamrgen.design.pipeline import Design
from hamrgen.design.references import TABLE_POINTS as DESIGN_POINTS
from hamrgen.errors import CodegenError
from hamrgen.robot.shape import N_CHANNELS, N_LEGS

MANIFEST = "core.json"
DEFAULT_PREFIX = "hamr"
PREFIX_RE = re.compile(r"[a-z][a-z0-9]*(_[a-z0-9]+)*")
PREFIX_MAX = 24
#: names the hand-written support code uses for itself: a prefix must not collide
RESERVED_PREFIXES = ("hal", "hamr_fw", "hamr_core", "sil")


def check_prefix(prefix: str, where: str = "--prefix") -> str:
    """``prefix`` if it is a valid symbol prefix, else CodegenError (what, where, fix)."""
    if not (isinstance(prefix, str) and PREFIX_RE.fullmatch(prefix) and len(prefix) <= PREFIX_MAX):
        raise CodegenError(f"{where} {prefix!r}: not a usable C symbol prefix; use 1-{PREFIX_MAX} "
                           "lower-case letters, digits and single underscores, starting with a "
                           "letter (e.g. hamr or hamr_b)")
    if any(prefix == r or prefix.startswith(r + "_") for r in RESERVED_PREFIXES):
        raise CodegenError(f"{where} {prefix!r}: collides with the support code's own names "
                           f"({', '.join(RESERVED_PREFIXES)}); choose another prefix")
    return prefix


def default_prefix(robot_name: str) -> str:
    """The robot's name as a prefix: lower case, other characters as single underscores
    (``hamr`` -> ``hamr``, ``hamr-variant`` -> ``hamr_variant``)."""
    p = re.sub(r"[^a-z0-9]+", "_", robot_name.lower()).strip("_")
    if p and not p[0].isalpha():
        p = "r_" + p
    p = p[:PREFIX_MAX].rstrip("_")
    try:
        return check_prefix(p)
    except CodegenError:
        return DEFAULT_PREFIX


def templates_for(prefix: str, sources: tuple[SourceSet, ...] = FOLDER_SOURCES
                  ) -> list[TemplateFile]:
    """The template entries the folder's targets render for ``prefix``, in their order."""
    return [t for s in sources for t in s.templates
            if not (t.foreign_prefix_only and prefix == DEFAULT_PREFIX)]


def generated_names(prefix: str, sources: tuple[SourceSet, ...] = FOLDER_SOURCES) -> list[str]:
    """Files rendered from the templates for ``prefix`` (the manifest adds the copied
    support files)."""
    return [t.output.format(p=prefix) for t in templates_for(prefix, sources)]


def support_files(sources: tuple[SourceSet, ...] = FOLDER_SOURCES) -> dict[str, Path]:
    """Folder path -> hand-written file of ``firmware/`` the targets copy in (README.md
    files document the sources and never ship)."""
    out: dict[str, Path] = {}
    for s in sources:
        root = _source_dir("firmware") / s.support_dir
        for pattern in s.support:
            for src in sorted(root.glob(pattern)):
                if src.is_file() and src.name != "README.md" and "__pycache__" not in src.parts:
                    out[(Path(s.folder_dir) / src.relative_to(root)).as_posix()] = src
    return out


def core_sources(folder: Path) -> list[Path]:
    """The generated C sources of a folder (``<prefix>_ctrl.c``, ``<prefix>_tables.c``)."""
    prefix = read_manifest(Path(folder)).get("prefix", DEFAULT_PREFIX)
    return [Path(folder) / f"{prefix}_ctrl.c", Path(folder) / f"{prefix}_tables.c"]


def read_manifest(folder: Path) -> dict:
    """The folder's ``core.json``, or {} when there is none or it is unreadable."""
    try:
        return json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return {}


def table_points(des: Design) -> int:
    """Entries per stride of the core's tables: a power of two (the phase indexes them by
    a shift) with at least one entry per tick of the slowest stride, and at least the
    design's own reference resolution."""
    ticks = max([int(round(des.robot.loop_hz / r.spec.freq_Hz)) for r in des.references.values()]
                or [DESIGN_POINTS])
    return max(DESIGN_POINTS, 1 << (ticks - 1).bit_length())
#: How the routine's arguments hold the IR's inputs (carried state lives in ``t->``).
INPUT_C = {"resync": "resync{}", "vm_raw": "in_vm[{}]", "v_raw": "in_v[{}]",
           "xr": "xr[{}]", "uf": "uf[{}]", "run": "integ{}", "ath": "ath{}",
           "sgon": "sgon{}"}


def _source_dir(name: str) -> Path:
    """``templates/`` or ``firmware/``: beside the package in a checkout, else installed data."""
    here = Path(__file__).resolve().parents[2] / name
    if here.is_dir() and (here.parent / "pyproject.toml").is_file():
        return here
    installed = Path(__file__).resolve().parents[1] / name  # hamrgen/templates, hamrgen/firmware
    if installed.is_dir():
        return installed
    raise CodegenError(f"hamrgen's {name}/ folder is missing from this installation; reinstall hamrgen")


def split_index(name: str) -> tuple[str, str]:
    """A signal name's base and trailing index ("rec_p0" -> ("rec_p", "0")): the C array
    and element that hold it."""
    i = len(name)
    while i and name[i - 1].isdigit():
        i -= 1
    return name[:i], name[i:]


def c_names(prog: Program) -> dict[str, str]:
    """C expression of every input and carried state of the IR (the rest are locals)."""
    out = {}
    for name in prog.inputs:
        if name in prog.c_inputs:
            out[name] = prog.c_inputs[name]
            continue
        base, idx = split_index(name)
        out[name] = INPUT_C[base].format(idx)
    for state in (*(st for st, _ in prog.carried), *prog.persistent):
        base, idx = split_index(state)
        out[state] = f"t->{base}[{idx}]"
    return out


@dataclass
class Core:
    """Everything the templates and the twin need for one design."""

    programs: list[Program]
    refs: list[dict]
    u0_counts: int
    design_hash: str
    table_points: int = DESIGN_POINTS
    prefix: str = DEFAULT_PREFIX
    adc_max: int = 4095       # ADC full scale: the step saturates counts above it
    #: the anchor threshold's integer per leg while disabled (None: the design does not anchor)
    ath_idle: list[int] | None = None
    #: the learning term (None: the design does not learn): harmonics H_max, the learned
    #: actuators, the basis' cosine table (table_points entries, 2^-14)
    learn: dict | None = None


def sources_hash() -> str:
    """Hash of what this installation generates with: the templates, the hand-written
    firmware files and the code generator's own modules (the tick IR, its printer). With
    the design hash it identifies a generated folder's contents."""
    h = hashlib.sha256(__version__.encode())
    for name in ("templates", "firmware"):
        root = _source_dir(name)
        for f in sorted(root.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts:
                h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
    for f in sorted(Path(__file__).parent.glob("*.py")):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    # the learning term's and the stop guard's derivations are printed into the code and
    # the tables too
    for name in ("learning.py", "guard.py"):
        h.update(f"design/{name}".encode() + b"\0" + (Path(__file__).parents[1] / "design" / name).read_bytes())
    return h.hexdigest()


def design_hash(des: Design) -> str:
    text = json.dumps(to_document(des), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def reference_tables(des: Design, key: str, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Float reference (4, points, 4) and feed-forward (4, points, 2) tables of reference
    ``key``, as the core looks them up.

    The core reads entry ``floor(phase * points)``. Entry i holds the values of the first
    tick whose phase falls in it, ``ceil(i N / points) / N`` with N ticks per stride, so
    that every tick gets its own reference and feed-forward sample, not the previous
    tick's (``points`` >= N: :func:`table_points`).
    """
    ref, ffs = des.references[key], des.feedforward[key]
    n = ffs[0].cmd_V.shape[0]
    ph = np.mod(np.ceil(np.arange(points) * n / points - 1e-9) / n, 1.0)
    grid = np.arange(DESIGN_POINTS + 1) / DESIGN_POINTS
    xr = np.stack([np.stack([np.interp(ph, grid, np.r_[ref.x_ref[leg, :, j], ref.x_ref[leg, 0, j]])
                             for j in range(4)], axis=1) for leg in range(N_LEGS)])
    uf = np.stack([f.at_phase(ph) for f in ffs])
    return xr, uf


def build_core(des: Design, gaits: tuple[str, ...] | None = None,
               prefix: str | None = None) -> Core:
    """Integer programs and tables of a design (``gaits``: restrict the references;
    ``prefix``: of the C symbols, default from the robot's name)."""
    prefix = default_prefix(des.robot.name) if prefix is None else check_prefix(prefix)
    keys = sorted(des.references)
    if gaits:
        missing = [g for g in gaits if not any(k.startswith(g + "-") for k in keys)]
        if missing:
            raise CodegenError(f"the design has no references for gait(s) {', '.join(missing)} "
                            f"(it has {', '.join(keys) or 'none'}); run `hamrgen design` with them")
        keys = [k for k in keys if k.split("-")[0] in gaits]
    if not keys:
        raise CodegenError("the design holds no references: run `hamrgen design` (not only identify)")
    ref_bound = np.max([np.abs(des.references[k].x_ref).max(axis=(0, 1)) for k in keys], axis=0)
    uf_bound = max(np.abs(f.cmd_V).max() for k in keys for f in des.feedforward[k])
    progs = build_programs(des, ref_bound, uf_bound)
    points = table_points(des)
    refs = []
    for k in keys:
        ref = des.references[k]
        xr_m, uf_V = reference_tables(des, k, points)
        xr = np.empty((N_LEGS, points, 4), np.int64)
        uf = np.empty((N_LEGS, points, 2), np.int64)
        for leg, prog in enumerate(progs):
            for i in range(4):
                xr[leg, :, i] = np.floor(xr_m[leg, :, i] / prog.signals[f"xr{i}"].scale + 0.5)
            for a in range(2):
                uf[leg, :, a] = np.floor(uf_V[leg, :, a] / prog.signals[f"uf{a}"].scale + 0.5)
        refs.append({
            "key": k, "cname": k.upper().replace("-", "_").replace(".", "_"),
            "freq": f"{ref.spec.freq_Hz:g}", "freq_mHz": int(round(ref.spec.freq_Hz * 1000)),
            "dphase": int(round(ref.spec.freq_Hz / des.robot.loop_hz * 2 ** 32)),
            "offsets": [int(round(o * 2 ** 32)) % 2 ** 32 for o in ref.phase_offsets],
            "xr": xr.tolist(), "uf": uf.tolist()})
        if des.anchoring:
            refs[-1]["ath"] = anchor_counts(progs, des.anchor_threshold_m(k))
        if "sgon" in progs[0].inputs:
            refs[-1]["sgon"] = int(des.stop_guard_on(k))
        if des.learning:
            refs[-1]["lgain"] = learning_gain_counts(des, progs, k)
    idle = anchor_counts(progs, des.anchor_idle_m) if des.anchoring else None
    learn = None
    if des.learning:
        learn = {"H": learning_harmonics(des), "actuators": list(des.learned_actuators),
                 "cos": [int(np.floor(np.cos(2 * np.pi * j / points) * 2 ** BASIS_BITS + 0.5))
                         for j in range(points)]}
    return Core(progs, refs, progs[0].u0_counts, design_hash(des), points, prefix,
                int(des.board.adc_max), idle, learn)


def learning_gain_counts(des: Design, progs: list[Program], key: str) -> list:
    """Reference ``key``'s learning gains (:func:`~hamrgen.codegen.plan.learning_gains`) as
    each leg's integers, per leg and learned actuator."""
    g = learning_gains(des, key)
    out = []
    for leg, prog in enumerate(progs):
        rows = []
        for i, a in enumerate(des.learned_actuators):
            sg = prog.signals[f"lgc{LEARN_TAGS[a]}0"]
            rows.append([int(np.clip(np.floor(v / sg.scale + 0.5), -sg.int_bound, sg.int_bound))
                         for v in g[leg, i]])
        out.append(rows)
    return out


def anchor_counts(progs: list[Program], threshold_m: np.ndarray) -> list[int]:
    """Anchor thresholds (legs,) in metres of lift -> each leg's ``ath`` integers, clipped to the
    signal's proven range (a threshold beyond it would anchor always or never, as clipped)."""
    out = []
    for prog, th in zip(progs, threshold_m):
        sg = prog.signals["ath"]
        out.append(int(np.clip(np.floor(th / sg.scale + 0.5), -sg.int_bound, sg.int_bound)))
    return out


def learn_names(prog: Program, names: dict[str, str]) -> dict[str, str]:
    """C expressions in the learning section's routine, which runs after the tick stored its
    carried state: a carried state's source is read from that state; the carried states
    themselves (the previous tick's values, overwritten by then) are not readable."""
    out = dict(names)
    carried = {state for state, _ in prog.carried}
    for state, src in prog.carried:
        out[src] = names[state]
    section = prog.stmts[prog.learn_from:]
    written = {st.target for st in section}
    for st in section:
        reads = [s_ for _, s_ in st.terms] + [g for g, _ in st.gate]
        reads += [x for _, a, b in st.pairs for x in (a, b)]
        reads += [o for o in (st.operands or ()) if o is not None]
        for r in reads:
            if r in carried or not (r in out or r in written):
                raise CodegenError(f"learning statement {prog.leg}.{st.target} reads {r}, which its "
                                   "routine cannot see (hamrgen.codegen.plan.Program.learn_from)")
    return out


def _shared_context(progs: list[Program]) -> dict:
    """One routine for all transmissions: code from the common statement structure, the
    per-leg coefficients and constants in a table (``hamr_coef[leg]``); a learning section
    (:attr:`Program.learn_from`) as a second routine, ``learn_stmts``."""
    names = c_names(progs[0])
    cut = progs[0].learn_from if progs[0].learn_from is not None else len(progs[0].stmts)
    lnames = learn_names(progs[0], names) if cut < len(progs[0].stmts) else names
    n_k = n_c = 0
    coef_k: list[list[int]] = [[] for _ in progs]
    coef_c: list[list[int]] = [[] for _ in progs]
    main, main_locals = [], []
    learn, learn_locals = [], []
    for j, sts in enumerate(zip(*(p.stmts for p in progs))):
        section = j >= cut
        stmts, locals_ = (learn, learn_locals) if section else (main, main_locals)
        table = lnames if section else names

        def c_name(sig: str) -> str:
            return table.get(sig, sig)

        st0 = sts[0]
        dst = c_name(st0.target)
        if st0.target not in table and st0.target not in locals_:
            locals_.append(st0.target)
        sigs = [p.signals[st0.target] for p in progs]
        note = (f"{st0.target} [{sigs[0].unit}]: F = {st0.shift}, bound {max(s.bound for s in sigs):.6g}, "
                if st0.kind == "lin" or st0.kind == "mul" else
                f"{st0.target} [{sigs[0].unit}]: {sigs[0].doc}, "
                f"headroom >= {min(s.headroom_bits for s in sigs):.2f} bit")
        if st0.carry:
            note += ", error feedback"
        # (the learning section's routine runs on the learning tick alone)
        guard = None if section and st0.guard == ("la", True) else st0.guard
        if guard:
            note += f", only if {guard[0]} {'!=' if guard[1] else '=='} 0"
        if st0.clamp:
            lim = "DAC limits" if st0.target in progs[0].outputs else "limits"
            note += f", {lim} [{st0.clamp[0]}, {st0.clamp[1]}]"
        # exact sums of +-1 terms in 32 bits (a per-leg constant from the table)
        narrow = all(st.kind == "lin" and st.shift == 0 and not st.carry and st.acc_bound < 2 ** 31
                     and st.terms == st0.terms and all(abs(k) == 1 for k, _ in st.terms)
                     for st in sts)
        # any other sum whose every leg's accumulator, rounding half included, is proven
        # below 2^31: 32-bit products and shift (the same integers as the 64-bit rule)
        lin32 = not narrow and all(
            st.kind == "lin" and not st.carry
            and st.acc_bound + ((1 << (st.shift - 1)) if st.shift else 0) < 2 ** 31 for st in sts)
        rbase, ridx = split_index(st0.key)
        entry = {"comment": note, "kind": st0.kind, "dst": dst, "shift": st0.shift,
                 "narrow": narrow, "lin32": lin32, "carry": st0.carry, "clamp": st0.clamp,
                 "resid": f"r_{rbase}[{ridx}]" if st0.carry else "",
                 "guard": f"{c_name(guard[0])} {'!=' if guard[1] else '=='} 0" if guard else "",
                 "first_tick": [c_name(f) for f in progs[0].first_tick.get(st0.target, ())]}
        if st0.kind == "flag":
            entry["veto"] = c_name(st0.operands[0]) if st0.operands else ""
            entry["gate_terms"] = []
            for j, (g, _) in enumerate(st0.gate):
                for leg, st in enumerate(sts):
                    coef_k[leg].append(st.gate[j][1])
                entry["gate_terms"].append((n_k, c_name(g)))
                n_k += 1
        elif st0.kind == "mac":
            base, reset = st0.operands
            # 32-bit arithmetic where every leg's products, their sum, the shifted sum plus
            # the base's range and the limit all stay below 2^31 (proven bounds)
            entry["narrow32"] = all(
                st.acc_bound < 2 ** 31
                and ((st.acc_bound >> st.shift) + 1
                     + (progs[leg].signals[base].int_bound if base else 0)) < 2 ** 31
                for leg, st in enumerate(sts))
            entry["pairs"] = [(sg, c_name(a), c_name(b)) for sg, a, b in st0.pairs]
            entry["base"] = c_name(base) if base else ""
            entry["reset"] = c_name(reset) if reset else ""
            for leg, st in enumerate(sts):
                coef_k[leg].append(st.limit)
            entry["limit_slot"] = n_k
            n_k += 1
        elif st0.kind == "pick":
            cond, a, b = st0.operands
            entry["cond"], entry["a"] = c_name(cond), c_name(a)
            entry["b"] = "0" if b is None else c_name(b)
        elif st0.kind == "count":
            assert len({st.const for st in sts}) == 1
            entry["cond"], entry["prev"] = (c_name(o) for o in st0.operands)
            entry["reload"] = st0.const
        elif narrow:
            consts = {st.const for st in sts}
            if len(consts) > 1:
                # per-leg constants (a centre in whole counts): a 32-bit table entry
                for leg, st in enumerate(sts):
                    coef_k[leg].append(st.const)
                tail = [f"+ k->k[{n_k}]"]
                n_k += 1
            else:
                tail = [f"{'+' if st0.const > 0 else '-'} {abs(st0.const)}"] if st0.const else []
            entry["expr32"] = " ".join([("+ " if k > 0 else "- ") + c_name(src)
                                        for k, src in st0.terms] + tail).lstrip("+ ")
        elif st0.kind == "mul":
            entry["a"], entry["b"] = (c_name(o) for o in st0.operands)
        else:
            srcs: list[str] = []
            for st in sts:
                for _, src in st.terms:
                    if src not in srcs:
                        srcs.append(src)
            slots = []
            for src in srcs:
                for leg, st in enumerate(sts):
                    coef_k[leg].append(dict((s_, k) for k, s_ in st.terms).get(src, 0))
                slots.append((n_k, c_name(src)))
                n_k += 1
            entry["terms"] = slots
            if lin32 and any(st.const for st in sts):
                for leg, st in enumerate(sts):
                    coef_k[leg].append(st.const)
                entry["const_kslot"] = n_k
                entry["const_slot"] = None
                n_k += 1
            elif any(st.const for st in sts):
                for leg, st in enumerate(sts):
                    coef_c[leg].append(st.const)
                entry["const_slot"] = n_c
                n_c += 1
            else:
                entry["const_slot"] = None
        stmts.append(entry)
    # consecutive statements under the same guard share one block (one test)
    for stmts in (main, learn):
        for i, e in enumerate(stmts):
            prev = stmts[i - 1]["guard"] if i else ""
            nxt = stmts[i + 1]["guard"] if i + 1 < len(stmts) else ""
            e["open"] = bool(e["guard"]) and (not i or prev != e["guard"]
                                              or stmts[i - 1]["kind"] in ("flag", "pick", "count"))
            e["close"] = bool(e["guard"]) and (i + 1 == len(stmts) or nxt != e["guard"]
                                               or stmts[i + 1]["kind"] in ("flag", "pick", "count"))
    guarded = sorted({st.target for st in progs[0].stmts[:cut] if st.guard})
    carried = [(names.get(state, state), names.get(src, src)) for state, src in progs[0].carried]
    outputs = [names.get(o, o) for o in progs[0].outputs]
    gate = next(st.target for st in progs[0].stmts if st.kind == "flag")
    return {"gate_flag": names.get(gate, gate), "stmts": main, "locals": main_locals, "guarded": guarded,
            "learn_stmts": learn, "learn_locals": learn_locals,
            "learn_guarded": sorted({st.target for st in progs[0].stmts[cut:]
                                     if st.guard and st.guard != ("la", True)}),
            "coef_k": coef_k, "coef_c": coef_c, "carried": carried, "outputs": outputs,
            "rnd32": any(e.get("lin32") and e["shift"] for e in main + learn),
            "n_k": max(n_k, 1), "n_c": max(n_c, 1), "legs": [p.leg for p in progs]}


def ratio(scale: float) -> dict[str, int]:
    """``scale`` as NUM / 2^SHIFT with 2^30 <= NUM < 2^31 (relative error < 2^-30)."""
    m, e = math.frexp(scale)          # scale = m 2^e, 0.5 <= m < 1
    num = int(round(m * 2 ** 31))
    if num == 2 ** 31:
        num, e = 2 ** 30, e + 1
    return {"num": num, "shift": 31 - e}


def render(core: Core, des: Design, sources: tuple[SourceSet, ...] = FOLDER_SOURCES
           ) -> dict[str, str]:
    """File name -> text of the templates ``sources`` name (default: every target's)."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(_source_dir("templates"))),
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True,
                             undefined=jinja2.StrictUndefined, autoescape=False)
    p = core.prefix
    banner = (f"Generated by hamrgen {__version__} from design {core.design_hash[:16]} "
              f"(robot '{des.robot.name}'). Do not edit: regenerate with `hamrgen codegen`.")
    prog = core.programs[0]
    ctx = {"banner": banner, "robot": des.robot.name, "refs": core.refs, "p": p, "PU": p.upper(),
           "version": __version__, "design_hash": core.design_hash,
           "table_points": core.table_points,
           "table_bits": core.table_points.bit_length() - 1, "u0_counts": core.u0_counts,
           "adc_max": core.adc_max, "adc_pow2": (core.adc_max & (core.adc_max + 1)) == 0,
           "dac_max": prog.dac_max,
           "dac_lo": prog.dac_limits[0], "dac_hi": prog.dac_limits[1],
           "adc_lsb": ratio(des.board.adc_lsb_V), "dac_lsb": ratio(prog.dac_lsb_V),
           "loop_hz": int(round(des.robot.loop_hz)),
           "period_us": f"{des.robot.period_s * 1e6:g}",
           "period_us_int": int(round(des.robot.period_s * 1e6)),
           "x_scales": [[ratio(q.signals[f"x{i}"].scale) for i in range(6)] for q in core.programs],
           "telemetry_bytes": TELEMETRY_BYTES,
           # the robot's shape (robot/shape.py), the one definition of the counts
           "n_channels": N_CHANNELS, "n_legs": N_LEGS,
           "integral": any(f"zi{a}" in q.signals for q in core.programs for a in range(2)),
           "integrated": " and ".join(
               n for a, n in enumerate(("swings", "lifts"))
               if any(f"zi{a}" in q.signals for q in core.programs)),
           "anchor": core.ath_idle is not None, "ath_idle": core.ath_idle or [],
           "anchor_hold": any("hl0" in q.signals for q in core.programs),
           "guard_refs": "sgon" in prog.inputs,
           "landing": any("gcl0" in q.signals for q in core.programs),
           "learn": core.learn is not None,
           "learn_tags": [LEARN_TAGS[a] for a in (core.learn or {}).get("actuators", [])],
           "learn_h": (core.learn or {}).get("H", 0), "learn_k": 2 * (core.learn or {}).get("H", 0) + 1,
           "learn_m": DECIMATION,
           "learn_cos": (core.learn or {}).get("cos", []),
           "tx": _shared_context(core.programs)}
    if len({q.dac_limits for q in core.programs}) != 1 or len({q.dac_lsb_V for q in core.programs}) != 1:
        raise CodegenError("the transmissions have different DAC limits or scales; one board "
                           "drives all of them")
    return {t.output.format(p=p): env.get_template(t.template).render(**ctx)
            for t in templates_for(p, sources)}


def explain(core: Core) -> str:
    """Per-signal format, bound and headroom (``hamrgen codegen --explain``)."""
    lines = ["Rounding: acc = const + sum K x (int64); y = (acc + 2^(F-1)) >> F; error feedback "
             "on the estimate; DAC clamp only. Innovation gate: beyond the limit on either "
             "channel the estimate is not corrected.",
             f"{'leg':4} {'signal':8} {'unit':5} {'bound':>12} {'scale /LSB':>12} {'headroom':>9}"]
    for p in core.programs:
        for s in p.signals.values():
            lines.append(f"{p.leg:4} {s.name:8} {s.unit:5} {s.bound:12.5g} {s.scale:12.5g} "
                         f"{s.headroom_bits:8.2f}b")
    return "\n".join(lines)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _write_file(path: Path, data: bytes) -> None:
    """Write beside, then rename over: a reader sees the old or the new file, whole."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.hamrgen-tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write(core: Core, des: Design, out: Path) -> list[Path]:
    """Write the generated core and the support files into ``out``.

    Only files hamrgen generated there before (listed in the manifest) are replaced or,
    when no longer generated (another prefix), removed if unchanged since; every other
    file stays. A file to write that exists but is not in the manifest is someone
    else's: CodegenError, nothing written.
    """
    files = {n: t.encode() for n, t in render(core, des).items()}
    files.update({n: src.read_bytes() for n, src in support_files().items()})
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CodegenError(f"{out}: exists and is not a folder")
    old = read_manifest(out) if out.is_dir() else {}
    if out.is_dir() and (out / MANIFEST).exists() and "files" not in old:
        if old:   # an older hamrgen's folder, no file list: it owned the names it writes
            old = {"files": {n: _sha((out / n).read_bytes()) for n in files if (out / n).is_file()}}
        else:
            raise CodegenError(f"{out / MANIFEST}: not a readable hamrgen manifest; delete it "
                               "if the folder is yours, or choose another folder")
    owned: dict[str, str] = old.get("files", {})
    clash = sorted(n for n in [*files, MANIFEST] if (out / n).exists() and n not in owned
                   and not (n == MANIFEST and old))
    if clash:
        raise CodegenError(f"{out}: holds {', '.join(clash[:4])}{' ...' if len(clash) > 4 else ''} "
                           "that hamrgen did not generate; move them, or choose another folder "
                           "(hamrgen never overwrites files it did not write)")
    for name, data in files.items():
        if not (out / name).is_file() or (out / name).read_bytes() != data:
            _write_file(out / name, data)
    for name, sha in sorted(owned.items()):
        stale = out / name
        if name not in files and stale.is_file() and _sha(stale.read_bytes()) == sha:
            stale.unlink()   # generated before (another prefix), unchanged since
    manifest = {"design_sha256": core.design_hash, "generator": f"hamrgen {__version__}",
                "sources_sha256": sources_hash(), "prefix": core.prefix,
                "refs": [r["key"] for r in core.refs],
                "files": {n: _sha(d) for n, d in sorted(files.items())}}
    _write_file(out / MANIFEST, (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode())
    return [out / n for n in sorted(files) if n in render_names(core)]


def as_generated(folder: Path, core: Core) -> bool:
    """Whether ``folder``'s manifest (written by :func:`write`) says this generator
    (version, templates, firmware files, code generator) made it for ``core`` (design hash,
    references, prefix), and every file it lists is still as generated (none edited or
    missing)."""
    meta = read_manifest(folder)
    if not meta.get("files") or (
            meta.get("design_sha256"), meta.get("generator"), meta.get("sources_sha256"),
            meta.get("prefix"), meta.get("refs")) != (
            core.design_hash, f"hamrgen {__version__}", sources_hash(), core.prefix,
            [r["key"] for r in core.refs]):
        return False
    try:
        return all(_sha((folder / name).read_bytes()) == sha for name, sha in meta["files"].items())
    except OSError:
        return False


def render_names(core: Core) -> list[str]:
    return generated_names(core.prefix)
