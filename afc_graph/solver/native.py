"""Native CPU kernel of the solver step: build, cache and call ``lbm_kernel.c``.

``torch.compile`` keeps the fused pull + TRT collision in three passes with masked loads
on the CPU; the C kernel does the same step (same index tables as
``CylinderFlow._step``) in one pass and runs ``n_steps`` steps per call. It is compiled
once per machine with the system C compiler (``$CC``, default ``cc``) into the cache
directory (``$AFC_GRAPH_CACHE`` or the user cache dir), keyed by the source, the flags,
the compiler and the CPU; the shared object is written atomically.

:func:`load` returns ``None`` (with the reason in :data:`LAST_ERROR`) where no compiler
works; :class:`~afc_graph.solver.CylinderFlow` then falls back to ``torch.compile``.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch

SOURCE = Path(__file__).with_name("lbm_kernel.c")
FLAGS = ("-O3", "-std=c11", "-fPIC", "-shared", "-fno-math-errno")
#: Tried first; dropped where the compiler rejects it.
ARCH_FLAGS = ("-march=native",)
_SUFFIX = {torch.float32: ("float", "_f32", ctypes.c_float), torch.float64: ("double", "_f64", ctypes.c_double)}
_LOADED: dict = {}
#: Table sizes of the kernel, each the length of one of its arrays.
_COUNTS = {"n_links": "source1", "n_cylinder": "cylinder", "n_boundary": "b_omega_plus", "n_outlet": "outlet_node",
           "n_solid": "solid_node"}
#: Why the last :func:`load` returned ``None``.
LAST_ERROR: str | None = None


class NativeUnavailable(RuntimeError):
    """The native kernel could not be built or loaded (no C compiler, unsupported dtype or device)."""


class Tables(ctypes.Structure):
    """Mirror of the ``Tables`` struct of ``lbm_kernel.c`` (same field order)."""

    _fields_ = [(name, ctypes.c_int64 if kind == "n" else ctypes.c_void_p) for name, kind in (
        ("nx", "n"), ("ny", "n"), ("omega_plus", "p"), ("omega_minus", "p"), ("n_links", "n"),
        ("source1", "p"), ("source2", "p"), ("source3", "p"), ("weight1", "p"), ("weight2", "p"), ("weight3", "p"),
        ("wall_term", "p"), ("jet_term", "p"), ("jet_id", "p"), ("jet_shape", "p"), ("jet_correct", "n"),
        ("link_slot", "p"), ("n_cylinder", "n"), ("cylinder", "p"), ("cylinder_c", "p"), ("cylinder_uj", "p"),
        ("n_boundary", "n"), ("bsrc", "p"), ("bdest", "p"), ("b_omega_plus", "p"), ("b_omega_minus", "p"),
        ("n_outlet", "n"), ("outlet_node", "p"), ("outlet_slot", "p"), ("n_solid", "n"), ("solid_node", "p"),
        ("scratch", "p"))]


def _cpu_id() -> str:
    try:
        info = Path("/proc/cpuinfo").read_text()
        lines = [ln for ln in info.splitlines() if ln.startswith(("model name", "flags", "Features"))]
        return "\n".join(sorted(set(lines)))
    except OSError:
        return platform.processor() or platform.machine()


def _compiler() -> str:
    return os.environ.get("CC", "cc")


def _build(real: str, suffix: str, cache_dir: Path) -> Path:
    cc = _compiler()
    try:
        version = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        raise NativeUnavailable(f"no C compiler ({cc!r}: {exc})") from exc
    source = SOURCE.read_bytes()
    key = hashlib.sha256(b"\0".join([source, " ".join(FLAGS + ARCH_FLAGS).encode(), version.encode(),
                                     _cpu_id().encode(), real.encode()])).hexdigest()[:16]
    target = cache_dir / "native" / f"lbm_kernel{suffix}-{key}.so"
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=target.name, suffix=".tmp")
    os.close(fd)
    errors = []
    try:
        for arch in (ARCH_FLAGS, ()):
            cmd = [cc, *FLAGS, *arch, f"-DREAL={real}", f"-DSUFFIX={suffix}", str(SOURCE), "-o", tmp]
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
            if run.returncode == 0:
                os.replace(tmp, target)
                return target
            errors.append(f"{' '.join(cmd)}: {run.stderr.strip()[-500:]}")
        raise NativeUnavailable("C compiler failed: " + " | ".join(errors))
    finally:
        Path(tmp).unlink(missing_ok=True)


def load(dtype=torch.float32, cache_dir=None):
    """The kernel's ``lbm_advance`` function for ``dtype`` (float32 or float64), or ``None`` if it cannot be built."""
    global LAST_ERROR
    if dtype not in _SUFFIX:
        LAST_ERROR = f"dtype {dtype} (allowed: float32, float64)"
        return None
    if dtype in _LOADED:
        return _LOADED[dtype]
    from .bank import default_cache_dir  # the cache root shared with the start-state banks

    real, suffix, c_real = _SUFFIX[dtype]
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    try:
        path = _build(real, suffix, root)
        try:
            lib = ctypes.CDLL(str(path))
        except OSError:  # a damaged cache entry (e.g. truncated by a full disk): build it once more
            path.unlink(missing_ok=True)
            lib = ctypes.CDLL(str(_build(real, suffix, root)))
        fn = getattr(lib, f"lbm_advance{suffix}")
    except (NativeUnavailable, OSError, subprocess.SubprocessError, AttributeError) as exc:
        LAST_ERROR = str(exc)
        return None
    p = ctypes.c_void_p
    fn.argtypes = [ctypes.POINTER(Tables), ctypes.c_int64, ctypes.c_int64, p, p, p, p, p, c_real, p, p]
    fn.restype = ctypes.c_int64
    _LOADED[dtype] = fn
    return fn


class NativeStepper:
    """The step of a :class:`~afc_graph.solver.CylinderFlow` on the native kernel (CPU, float32/float64).

    Holds contiguous copies of the flow's index tables (the struct points into them; ``tables``
    maps the struct's array fields and ``nx``, ``ny``, ``jet_correct`` to values, the sizes follow
    from the arrays) and one scratch buffer per thread it splits a batch over; one ``advance``
    at a time per stepper.
    """

    def __init__(self, flow, tables: dict):
        if flow.device.type != "cpu":
            raise NativeUnavailable(f"the native kernel runs on the CPU (got device {flow.device})")
        self._fn = load(flow.dtype)
        if self._fn is None:
            raise NativeUnavailable(LAST_ERROR or "native kernel unavailable")
        self.dtype = flow.dtype
        self._keep = {}
        struct = Tables()
        for name, value in tables.items():
            if isinstance(value, (int, np.integer)):
                setattr(struct, name, int(value))
                continue
            t = value.detach().to("cpu").contiguous()
            t = t.to(torch.int64) if not t.is_floating_point() else t.to(self.dtype)
            self._keep[name] = t
            setattr(struct, name, t.data_ptr())
        for count, array in _COUNTS.items():
            setattr(struct, count, self._keep[array].numel())
        self._scratch_size = struct.n_links + 9 * struct.n_boundary  # link values, then the (9, Nb) block
        self._keep["scratch"] = torch.empty(self._scratch_size, dtype=self.dtype)
        struct.scratch = self._keep["scratch"].data_ptr()
        self._struct = struct
        self._workers: list = []  # per extra thread: (Tables copy, its scratch buffer)
        self._pool, self._pool_size = None, 0

    def advance(self, populations: torch.Tensor, strength: torch.Tensor, command: torch.Tensor, n_steps: int,
                blend: float, threads: int | None = None):
        """``n_steps`` (>= 1) steps of every flow: returns populations, final strength, forces ``(B, n, 2)``
        (lattice units) and the applied strengths ``(B, n)``. The inputs are not modified.

        The flows are independent, so a batch is split over ``threads`` (default
        ``torch.get_num_threads()``) Python threads; the kernel runs without the GIL, and the
        results do not depend on the split.
        """
        shape = (9, self._struct.nx, self._struct.ny)
        b = populations.shape[0] if populations.dim() == 4 else -1
        if (tuple(populations.shape[1:]) != shape or populations.dtype != self.dtype
                or populations.device.type != "cpu" or strength.numel() != b or command.numel() != b):
            # the kernel indexes raw memory: a mismatch must stop here, not in C
            raise ValueError(f"CylinderFlow.advance (native): populations must be a CPU {self.dtype} tensor of shape "
                             f"(B, {', '.join(map(str, shape))}) with B jet strengths and commands; got "
                             f"{tuple(populations.shape)} {populations.dtype} on {populations.device}, "
                             f"{strength.numel()} strengths, {command.numel()} commands")
        f = populations.contiguous()
        bufs = (torch.empty_like(f), torch.empty_like(f) if n_steps > 1 else None)
        q = strength.to(self.dtype).contiguous().clone()
        cmd = command.to(self.dtype).contiguous()
        forces = f.new_empty(b, n_steps, 2)
        strengths = f.new_empty(b, n_steps)
        arrays = (f, bufs[0], bufs[1], q, cmd, forces, strengths)
        parts = max(1, min(b, threads or torch.get_num_threads()))
        bounds = [round(k * b / parts) for k in range(parts + 1)]

        def run(k: int) -> int:
            lo, hi = bounds[k], bounds[k + 1]
            ptrs = [None if t is None else t.data_ptr() + lo * t.stride(0) * t.element_size() for t in arrays]
            struct = self._struct if k == 0 else self._workers[k - 1][0]
            return self._fn(ctypes.byref(struct), hi - lo, n_steps, ptrs[0], ptrs[1], ptrs[2], ptrs[3], ptrs[4],
                            blend, ptrs[5], ptrs[6])

        if parts == 1:
            which = run(0)
        else:
            self._add_workers(parts - 1)
            if self._pool_size < parts - 1:
                if self._pool is not None:
                    self._pool.shutdown(wait=False)
                self._pool = ThreadPoolExecutor(parts - 1, thread_name_prefix="afc-graph-lbm")
                self._pool_size = parts - 1
            others = [self._pool.submit(run, k) for k in range(1, parts)]
            which = run(0)
            for job in others:
                job.result()
        return bufs[which], q, forces, strengths

    def _add_workers(self, count: int) -> None:
        """Tables for ``count`` extra threads: the same arrays, each its own scratch buffer."""
        while len(self._workers) < count:
            scratch = torch.empty(self._scratch_size, dtype=self.dtype)
            struct = Tables.from_buffer_copy(self._struct)
            struct.scratch = scratch.data_ptr()
            self._workers.append((struct, scratch))
