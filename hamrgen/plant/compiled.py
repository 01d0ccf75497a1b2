"""The plant tick compiled to native code, batched over transmissions.

CasADi generates C for the tick function of ``transmission.tick_function``; we append a
loop that steps ``n`` independent transmissions (each with its own parameter vector) in one
call, compile it once with the host C compiler and cache the shared library under
``$HAMRGEN_CACHE`` (default ``~/.cache/hamrgen``), keyed by a hash of the source and flags.

Floating-point contraction is disabled (``-ffp-contract=off``) so that results do not
depend on whether the compiler fuses multiply-adds: the same seed gives the same numbers.
The code is compiled for this machine's CPU (``-march=native`` with gcc, :func:`target_flags`):
the transmissions' straight-line CasADi code runs in about 0.8x the time with the wider
instruction set, and with contraction off and no fast-math the results are the same
IEEE operations, bit for bit. The cache key holds a digest of every target option
``-march=native`` sets here (the CPU's name and each instruction set on or off), so a
cache shared by machines (a home directory on a cluster's workers) never hands one CPU
another's instructions; a compiler that cannot say (clang) builds for the generic target.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from hamrgen.errors import UserError
from hamrgen.plant.transmission import outputs_function, tick_function

CFLAGS: tuple[str, ...] = ("-O2", "-ffp-contract=off", "-fPIC", "-shared", "-std=c99")


@lru_cache(maxsize=None)
def _native_target(cc: str) -> str | None:
    """A digest of every target option ``-march=native`` sets on this machine for ``cc``
    (gcc's ``-Q --help=target``: the CPU's name and each instruction set on or off; two
    CPUs of one name may differ in them), or None where ``cc`` cannot say (clang, another
    compiler) or does not compile with it."""
    try:
        out = subprocess.run([cc, "-march=native", "-Q", "--help=target"], capture_output=True,
                             text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    if not any(line.split()[:1] == ["-march="] for line in out.splitlines()):
        return None
    if _flag_error(cc, "-march=native") is not None:
        return None
    return hashlib.sha256(out.encode()).hexdigest()[:16]


@lru_cache(maxsize=None)
def _flag_error(cc: str, flag: str) -> str | None:
    """The compiler's first error line for an empty file compiled with ``flag``, or None."""
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp, "empty.c")
        src.write_text("int hamrgen_flag_check;\n")
        try:
            proc = subprocess.run([cc, flag, "-c", "-o", str(Path(tmp, "empty.o")), str(src)],
                                  capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.SubprocessError) as exc:
            return str(exc)
    if proc.returncode == 0:
        return None
    lines = proc.stderr.splitlines()
    return next((ln for ln in lines if "error" in ln), lines[0] if lines else "").strip()


def target_flags(cc: str) -> tuple[tuple[str, ...], str]:
    """(flags, their cache-key part) of the target: ``-march=native`` keyed by what it means
    on this CPU (:func:`_native_target`), or nothing where ``cc`` cannot say.
    ``HAMRGEN_MARCH=generic`` compiles for the generic target, ``HAMRGEN_MARCH=<cpu>`` for
    a named one (a cache shared by machines of several CPUs: their common one); a name
    ``cc`` does not take is the user's error."""
    forced = os.environ.get("HAMRGEN_MARCH", "").strip()
    if forced == "generic":
        return (), ""
    if forced and forced != "native":
        flag = f"-march={forced}"
        err = _flag_error(cc, flag)
        if err is not None:
            raise UserError(f"HAMRGEN_MARCH={forced}: {cc} does not compile for that CPU ({err}); "
                            "unset it, or set it to 'generic' or a CPU name the compiler knows "
                            "(gcc: gcc --help=target)")
        return (flag,), flag
    target = _native_target(cc)
    return (("-march=native",), f"native:{target}") if target else ((), "")


def _cc() -> str:
    return os.environ.get("CC", "cc")


def _target() -> tuple[tuple[str, ...], str]:
    cc = _cc()
    return target_flags(cc) if shutil.which(cc) else ((), "")


def cflags() -> tuple[str, ...]:
    """The flags every simulation library is compiled with: :data:`CFLAGS` and the CPU's."""
    return CFLAGS + _target()[0]


def _cache_key(src: str, libs: tuple[str, ...]) -> str:
    flags, target = _target()
    text = src + " ".join(CFLAGS + flags + libs) + target
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _batch_loop(fn: ca.Function) -> str:
    """C loop that evaluates ``fn`` on ``n`` rows of every (dense, vector) argument."""
    ins = [fn.size1_in(i) * fn.size2_in(i) for i in range(fn.n_in())]
    outs = [fn.size1_out(i) * fn.size2_out(i) for i in range(fn.n_out())]
    if not fn.is_a("SXFunction"):
        # an SX function keeps its intermediates in locals and never touches the work
        # arrays below, so one library serves several threads (the whole robot's runs in
        # parallel, its Python and native paths); an MX function would share them
        raise ValueError(f"{fn.name()}: only SX functions are batched here (thread safety)")
    name = fn.name()
    params = ", ".join([f"const casadi_real* a{i}" for i in range(len(ins))]
                       + [f"casadi_real* r{j}" for j in range(len(outs))])
    sets = "".join(f"    arg[{i}] = a{i} + {s} * i;\n" for i, s in enumerate(ins))
    sets += "".join(f"    res[{j}] = r{j} + {s} * i;\n" for j, s in enumerate(outs))
    return f"""
/* Added by hamrgen.plant.compiled: evaluate {name} on n rows (row-major arrays),
   each row an independent transmission. Returns 0 on success. The work arrays are
   never touched by an SX function's code (its intermediates are locals). */
static casadi_real {name}_bw[{max(fn.sz_w(), 1)}];
static casadi_int {name}_biw[{fn.sz_iw() + 1}];
int {name}_batch(int n, {params}) {{
  int i;
  const casadi_real* arg[{max(len(ins), 1)}];
  casadi_real* res[{max(len(outs), 1)}];
  for (i = 0; i < n; ++i) {{
{sets}    if ({name}(arg, res, {name}_biw, {name}_bw, 0)) return 1;
  }}
  return 0;
}}
"""


def cache_dir() -> Path:
    root = os.environ.get("HAMRGEN_CACHE") or Path.home() / ".cache" / "hamrgen"
    return Path(root)


def casadi_source(fns: list[ca.Function], filename: str = "hamr_plant.c") -> str:
    """CasADi's C for ``fns``, one file without a header."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(filename, {"with_header": False})
        for fn in fns:
            cg.add(fn)
        cg.generate(tmp + os.sep)
        return Path(tmp, filename).read_text()


def _source(fns: list[ca.Function]) -> str:
    return casadi_source(fns) + "".join(_batch_loop(fn) for fn in fns)


def compile_shared(src: str, out: Path, what: str = "the plant", libs: tuple[str, ...] = ()
                   ) -> None:
    """Compile C source ``src`` into the shared library ``out`` (atomically replaced)."""
    cc = _cc()
    if shutil.which(cc) is None:
        raise UserError(f"no C compiler '{cc}' on PATH: the simulation compiles {what} "
                        "once; install gcc (apt-get install gcc) or set CC")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        c_file = Path(tmp, "src.c")
        c_file.write_text(src)
        so_tmp = Path(tmp, out.name)
        proc = subprocess.run([cc, *cflags(), "-o", str(so_tmp), str(c_file), *libs],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {what} failed:\n{proc.stderr[-4000:]}")
        os.replace(so_tmp, out)  # atomic: concurrent processes never see a partial file


def load_cached(src: str, stem: str, what: str = "the plant", libs: tuple[str, ...] = ()
                ) -> ctypes.CDLL:
    """The shared library of C source ``src`` (compiled with the extra arguments ``libs``),
    compiled once and cached under ``cache_dir()`` as ``<stem>_<hash>.so``, the hash of the
    source and the compiler arguments."""
    key = _cache_key(src, libs)
    so = cache_dir() / f"{stem}_{key}.so"
    if not so.exists():
        compile_shared(src, so, what, libs=libs)
    return ctypes.CDLL(str(so))


def load_batched(fns: list[ca.Function], stem: str, extra_source: str = "",
                 libs: tuple[str, ...] = ()) -> ctypes.CDLL:
    """Shared library holding ``fns`` and their ``<name>_batch`` loops (plus
    ``extra_source`` appended), compiled once and cached (:func:`load_cached`)."""
    return load_cached(_source(fns) + extra_source, stem, libs=libs)


class CompiledPlant:
    """Native batched plant functions for one (period, substeps).

    ``step(x, v_cmd, p)`` advances each row of ``x`` (n, N_STATES) by one tick;
    ``outputs(x, p)`` returns the ground-truth outputs (n, n_outputs), columns as in
    ``transmission.OUTPUT_LAYOUT``.
    """

    def __init__(self, period_s: float, substeps: int):
        tick = tick_function(period_s, substeps)
        flat = outputs_function()
        self._lib = load_cached(_source([tick, flat]), "hamr_plant")
        dbl = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        self._tick = self._lib.hamr_plant_tick_batch
        #: address of ``int tick_batch(int n, const double *x, const double *u,
        #: const double *p, double *out)`` for native loops (hamrgen/sil/lockstep.c)
        self.tick_address = ctypes.cast(self._tick, ctypes.c_void_p).value
        self._tick.argtypes = [ctypes.c_int, dbl, dbl, dbl, dbl]
        self._tick.restype = ctypes.c_int
        self._outs = self._lib.hamr_plant_outputs_batch
        self._outs.argtypes = [ctypes.c_int, dbl, dbl, dbl]
        self._outs.restype = ctypes.c_int
        self.n_outputs = flat.size1_out(0)
        self.period_s = period_s
        self.substeps = substeps

    def step(self, x: np.ndarray, v_cmd: np.ndarray, p: np.ndarray,
             out: np.ndarray | None = None) -> np.ndarray:
        """Advance every row of ``x`` by one tick with ``v_cmd`` held; returns ``x_next``."""
        if out is None:
            out = np.empty_like(x)
        if self._tick(x.shape[0], x, v_cmd, p, out) != 0:
            raise RuntimeError("plant tick evaluation failed")
        return out

    def outputs(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Ground-truth outputs of every row of ``x``, shape (n, n_outputs)."""
        out = np.empty((x.shape[0], self.n_outputs))
        if self._outs(x.shape[0], x, p, out) != 0:
            raise RuntimeError("plant output evaluation failed")
        return out


@lru_cache(maxsize=8)
def compiled_plant(period_s: float, substeps: int) -> CompiledPlant:
    """Shared :class:`CompiledPlant` per (period, substeps) in this process."""
    return CompiledPlant(period_s, substeps)
