"""Native CPU kernel of the solver step: build, cache and call ``lbm_kernel.c``.

``torch.compile`` keeps the fused pull + collision in three passes with masked loads
on the CPU; the C kernel does the same step (:func:`~afc_graph.solver.step.step_rebuilt`,
from the same :class:`~afc_graph.solver.tables.StepTables`) in one pass and runs ``n_steps``
steps per call. It is compiled
once per machine with the system C compiler (``$CC``, default ``cc``) into the cache
directory (``$AFC_GRAPH_CACHE`` or the user cache dir), keyed by the source, the flags,
the compiler and the CPU; the shared object is written atomically, its SHA-256 recorded beside it
and checked before every load (a mismatch rebuilds it), in a directory only this user may write.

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

import torch

from ..cache import default_cache_dir
from ..tables import StepTables
from . import Backend, BackendUnavailable, register

SOURCE = Path(__file__).with_name("lbm_kernel.c")
FLAGS = ("-O3", "-std=c11", "-fPIC", "-shared", "-fno-math-errno")
#: Tried first; dropped where the compiler rejects it.
ARCH_FLAGS = ("-march=native",)
_SUFFIX = {torch.float32: ("float", "_f32", ctypes.c_float), torch.float64: ("double", "_f64", ctypes.c_double)}
_LOADED: dict = {}
_REFINED: dict = {}  # dtype -> lbm_refined_advance
#: Why the last :func:`load` returned ``None``.
LAST_ERROR: str | None = None


class NativeUnavailable(BackendUnavailable):
    """The native kernel could not be built or loaded (no C compiler, unsupported dtype or device)."""


def _layout() -> list[tuple[str, str]]:
    """``(kind, name)`` of every field the kernel receives, in struct order.

    ``kind``: ``"n"`` an integer, ``"REAL"`` or ``"int64_t"`` an array of that C type.
    """
    c_type = {"n": "n", "real": "REAL", "index": "int64_t"}
    return [(c_type[f.metadata["kind"]], f.name) for f in StepTables.native_fields()]


def _struct_type() -> type[ctypes.Structure]:
    """The ctypes mirror of the kernel's ``Tables``: the integers, one length per array, the arrays, scratch."""
    layout = _layout()
    ints = [(name, ctypes.c_int64) for kind, name in layout if kind == "n"]
    arrays = [name for kind, name in layout if kind != "n"]
    fields = ints + [(f"len_{name}", ctypes.c_int64) for name in arrays] + [(name, ctypes.c_void_p) for name in arrays]
    return type("Tables", (ctypes.Structure,), {"_fields_": fields + [("scratch", ctypes.c_void_p)]})


def layout_string() -> str:
    """What the kernel's ``lbm_layout`` must return for the struct above (checked at load)."""
    return ",".join(name if kind == "n" else f"{kind} {name}" for kind, name in _layout())


Tables = _struct_type()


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
    target = _private_dir(cache_dir / "native") / f"lbm_kernel{suffix}-{key}.so"
    if _verified(target):
        return target
    target.unlink(missing_ok=True)
    _digest_path(target).unlink(missing_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=target.name, suffix=".tmp")
    os.close(fd)
    errors = []
    try:
        for arch in (ARCH_FLAGS, ()):
            cmd = [cc, *FLAGS, *arch, f"-DREAL={real}", f"-DSUFFIX={suffix}", str(SOURCE), "-o", tmp]
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
            if run.returncode == 0:
                # the digest first: a shared object without its digest is never loaded
                _write_digest(target, _file_digest(Path(tmp)))
                os.replace(tmp, target)
                return target
            errors.append(f"{' '.join(cmd)}: {run.stderr.strip()[-500:]}")
        raise NativeUnavailable("C compiler failed: " + " | ".join(errors))
    finally:
        Path(tmp).unlink(missing_ok=True)


def _private_dir(path: Path) -> Path:
    """``path``, created readable and writable by this user only; refused if others may write to it.

    The kernel is loaded into the process: a directory that someone else can write to would let them
    plant code there.
    """
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = path.stat()
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise NativeUnavailable(f"kernel cache directory {path} belongs to another user; set $AFC_GRAPH_CACHE "
                                "to a directory of your own")
    if st.st_mode & 0o022:
        raise NativeUnavailable(f"kernel cache directory {path} is writable by others (mode {st.st_mode & 0o777:o}); "
                                f"chmod 700 it or set $AFC_GRAPH_CACHE to a private directory")
    return path


def _digest_path(target: Path) -> Path:
    return target.with_name(target.name + ".sha256")


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_digest(target: Path, digest: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=target.name, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(digest + "\n")
    os.replace(tmp, _digest_path(target))


def _verified(target: Path) -> bool:
    """Whether ``target`` exists and its bytes match the digest recorded when it was built."""
    try:
        recorded = _digest_path(target).read_text().strip()
        return target.is_file() and _file_digest(target) == recorded
    except OSError:
        return False


def load(dtype=torch.float32, cache_dir=None):
    """The kernel's ``lbm_advance`` function for ``dtype`` (float32 or float64), or ``None`` if it cannot be built."""
    global LAST_ERROR
    if dtype not in _SUFFIX:
        LAST_ERROR = f"dtype {dtype} (allowed: float32, float64)"
        return None
    if dtype in _LOADED:
        return _LOADED[dtype]
    real, suffix, c_real = _SUFFIX[dtype]
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    try:
        # _build checks the cached file against the digest recorded at build time and rebuilds it on a
        # mismatch (truncated by a full disk, bit flips, replaced): a damaged file is never mapped
        lib = ctypes.CDLL(str(_build(real, suffix, root)))
        fn = getattr(lib, f"lbm_advance{suffix}")
        layout_fn = getattr(lib, f"lbm_layout{suffix}")
        layout_fn.restype = ctypes.c_char_p
        found = layout_fn().decode()
        if found != layout_string():
            raise NativeUnavailable(f"the kernel's Tables struct ({found}) differs from StepTables "
                                    f"({layout_string()}); keep lbm_kernel.c in step with tables.py")
    except (NativeUnavailable, OSError, subprocess.SubprocessError, AttributeError) as exc:
        LAST_ERROR = str(exc)
        return None
    p = ctypes.c_void_p
    fn.argtypes = [ctypes.POINTER(Tables), ctypes.c_int64, ctypes.c_int64, p, p, p, p, p, c_real, p, p]
    fn.restype = ctypes.c_int64
    refined = getattr(lib, f"lbm_refined_advance{suffix}")
    i64 = ctypes.c_int64
    refined.argtypes = [p, p, i64, p, i64, i64, i64, p, p, p, p, p, c_real, p, p]
    refined.restype = None
    _REFINED[dtype] = refined
    _LOADED[dtype] = fn
    return fn


class _Split:
    """Runs ``run(k)`` for ``k < parts``: part 0 on the calling thread, the others on a pool kept between calls.

    The kernel runs without the GIL, so the parts run at once; returns part 0's result.
    """

    def __init__(self):
        self._pool, self._size = None, 0

    def __call__(self, run, parts: int):
        if parts == 1:
            return run(0)
        if self._size < parts - 1:
            if self._pool is not None:
                self._pool.shutdown(wait=False)
            self._pool = ThreadPoolExecutor(parts - 1, thread_name_prefix="afc-graph-lbm")
            self._size = parts - 1
        others = [self._pool.submit(run, k) for k in range(1, parts)]
        first = run(0)
        for job in others:
            job.result()
        return first


@register
class Native(Backend):
    """The step on the native kernel (CPU, float32/float64).

    Holds contiguous CPU copies of the step tables (the struct points into them) and one scratch
    buffer per thread it splits a batch over; one ``advance`` at a time per instance.
    """

    name = "native"
    description = "native kernel"

    def __init__(self, tables: StepTables, device, dtype):
        super().__init__(tables, device, dtype)
        if torch.device(device).type != "cpu":
            raise NativeUnavailable(f"the native kernel runs on the CPU (got device {device})")
        self._fn = load(dtype)
        if self._fn is None:
            raise NativeUnavailable(LAST_ERROR or "native kernel unavailable")
        self._keep = {}
        struct = Tables()
        for kind, name in _layout():
            value = getattr(tables, name)
            if kind == "n":
                setattr(struct, name, int(value))
                continue
            t = value.detach().to("cpu").contiguous()
            t = t.to(torch.int64 if kind == "int64_t" else dtype)
            self._keep[name] = t
            setattr(struct, f"len_{name}", t.numel())
            setattr(struct, name, t.data_ptr())
        # link values, then the (9, Nb) boundary block
        self._scratch_size = struct.len_source1 + 9 * struct.len_b_omega_plus
        self._keep["scratch"] = torch.empty(self._scratch_size, dtype=dtype)
        struct.scratch = self._keep["scratch"].data_ptr()
        self._struct = struct
        self._workers: list = []  # per extra thread: (Tables copy, its scratch buffer)
        self._split = _Split()

    def advance(self, populations: torch.Tensor, strength: torch.Tensor, command: torch.Tensor, n_steps: int,
                blend: float, threads: int | None = None, out: torch.Tensor | None = None):
        """``n_steps`` (>= 1) steps of every flow: returns populations, final strength, forces ``(B, n, 2)``
        (lattice units) and the applied strengths ``(B, n)``. The inputs are not modified.

        The flows are independent, so a batch is split over ``threads`` (default
        ``torch.get_num_threads()``) Python threads; the kernel runs without the GIL, and the
        results do not depend on the split. ``out``: a buffer like ``populations`` for the result of a
        one-step call (the refined grid's blocks reuse theirs instead of allocating one per step).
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
        reuse = (out is not None and n_steps == 1 and out.shape == f.shape and out.dtype == f.dtype
                 and out.is_contiguous())
        bufs = (out if reuse else torch.empty_like(f), torch.empty_like(f) if n_steps > 1 else None)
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

        if parts > 1:
            self._add_workers(parts - 1)
        which = self._split(run, parts)
        return bufs[which], q, forces, strengths

    def _add_workers(self, count: int) -> None:
        """Tables for ``count`` extra threads: the same arrays, each its own scratch buffer."""
        while len(self._workers) < count:
            scratch = torch.empty(self._scratch_size, dtype=self.dtype)
            struct = Tables.from_buffer_copy(self._struct)
            struct.scratch = scratch.data_ptr()
            self._workers.append((struct, scratch))


class Coupling(ctypes.Structure):
    """The ctypes mirror of the kernel's ``Coupling`` (one interface of a refined grid)."""

    _fields_ = [(name, ctypes.c_int64 if name.startswith("n_") else ctypes.c_void_p) for name in (
        "n_into0", "n_into", "into_to", "into_tap", "into_w", "n_corner0", "n_corner", "corner_to", "corner_src",
        "n_gather0", "n_gather", "gather_src", "gather_to", "n_slots", "slots")]


class NativeBlocks:
    """Every block of a refined grid advanced by the native kernel, the interfaces included, flow by flow.

    ``natives``: one :class:`Native` per block, finest first; ``couplings``: each interface's
    :meth:`~afc_graph.solver.interface.Interface.native_tables`; ``offsets``: where each block starts
    in a flow's ``S`` populations. :meth:`advance` has the :class:`Backend` signature on ``(B, S)``
    populations; the forces are the mean over each solver step's finest steps.
    """

    name = "native"

    def __init__(self, natives: list[Native], couplings: list[dict], offsets: list[int], size: int, dtype):
        self.natives, self.dtype, self.size = natives, dtype, size
        self._fn = _REFINED[dtype]
        self._keep: list = []
        self._couplings = []
        for tables in couplings:
            c = Coupling()
            for name, value in tables.items():
                if name.startswith("n_"):
                    setattr(c, name, int(value))
                    continue
                t = torch.as_tensor(value).to(dtype if name == "into_w" else torch.int64).contiguous()
                self._keep.append(t)
                setattr(c, name, t.data_ptr())
            c.n_into, c.n_corner = len(tables["into_to"]), len(tables["corner_to"])
            c.n_gather, c.n_slots = len(tables["gather_src"]), len(tables["slots"])
            self._couplings.append(c)
        self._coupling_ptrs = (ctypes.c_void_p * len(self._couplings))(
            *[ctypes.addressof(c) for c in self._couplings])
        self._offsets = (ctypes.c_int64 * len(offsets))(*offsets)
        self._tables_ptrs: list = []  # per thread: the blocks' Tables pointers
        self._split = _Split()

    def _tables_for(self, threads: int):
        while len(self._tables_ptrs) < threads:
            k = len(self._tables_ptrs)
            structs = []
            for native in self.natives:
                if k > 0:
                    native._add_workers(k)
                structs.append(native._struct if k == 0 else native._workers[k - 1][0])
            self._tables_ptrs.append((ctypes.c_void_p * len(structs))(*[ctypes.addressof(s) for s in structs]))
        return self._tables_ptrs

    def advance(self, populations, strength, command, n_steps, blend, threads: int | None = None):
        b = populations.shape[0]
        if (populations.dim() != 2 or populations.shape[1] != self.size or populations.dtype != self.dtype
                or populations.device.type != "cpu" or strength.numel() != b or command.numel() != b):
            raise ValueError(f"RefinedFlow.advance (native): populations must be a CPU {self.dtype} tensor of shape "
                             f"(B, {self.size}) with B jet strengths and commands; got {tuple(populations.shape)} "
                             f"{populations.dtype} on {populations.device}")
        f = populations.contiguous()
        out, spare = torch.empty_like(f), torch.empty_like(f)
        q = strength.to(self.dtype).contiguous().clone()
        cmd = command.to(self.dtype).contiguous()
        forces = f.new_empty(b, n_steps, 2)
        strengths = f.new_empty(b, n_steps)
        arrays = (f, out, spare, q, cmd, forces, strengths)
        parts = max(1, min(b, threads or torch.get_num_threads()))
        bounds = [round(k * b / parts) for k in range(parts + 1)]
        tables = self._tables_for(parts)

        def run(k: int) -> None:
            lo, hi = bounds[k], bounds[k + 1]
            ptrs = [t.data_ptr() + lo * t.stride(0) * t.element_size() for t in arrays]
            self._fn(tables[k], self._coupling_ptrs, len(self.natives), self._offsets, self.size, hi - lo, n_steps,
                     ptrs[0], ptrs[1], ptrs[2], ptrs[3], ptrs[4], blend, ptrs[5], ptrs[6])

        self._split(run, parts)
        return out, q, forces, strengths
