import pytest
import torch

from afc_graph.solver import CylinderFlow, FlowState, SolverConfig
from afc_graph.solver.backends import native

from ..conftest import perturbed

CASES = [dict(), dict(symmetric=True), dict(cylinder_interpolation="quadratic", cylinder_offset=0.0),
         dict(jet_mass_correction=False, jet_time_constant=0.0), dict(bulk_viscosity_ratio=20.0),
         dict(equilibrium="incompressible"), dict(equilibrium="incompressible", symmetric=True)]




@pytest.mark.parametrize("kw", CASES)
def test_native_kernel_equals_the_eager_step_in_float64(kw):
    """Same scheme, same tables: only the summation order differs (round-off, 1e-12 after 41 steps)."""
    cfg = SolverConfig(cells_per_diameter=8, **kw)
    eager = CylinderFlow(cfg, dtype=torch.float64)
    fast = CylinderFlow(cfg, dtype=torch.float64, compile="native")
    assert fast.backend == "native"
    state = perturbed(eager, 3)
    before = state.populations.clone()
    command = torch.tensor([0.05, -0.03, 0.0], dtype=torch.float64)
    a, ra = eager.advance(state, command, 41)
    b, rb = fast.advance(state, command, 41)
    assert torch.equal(state.populations, before)  # the input state is not written
    assert float((a.populations - b.populations).abs().max()) < 1e-12
    for name in ("drag", "lift", "jet_strength"):
        torch.testing.assert_close(getattr(rb, name), getattr(ra, name), rtol=0, atol=1e-10)
    torch.testing.assert_close(b.jet_strength, a.jet_strength, rtol=0, atol=1e-15)
    assert torch.equal(b.step, a.step)


def test_native_kernel_in_float32_and_with_one_or_no_step():
    cfg = SolverConfig(cells_per_diameter=8)
    eager, fast = CylinderFlow(cfg), CylinderFlow(cfg, compile="native")
    state = perturbed(eager, 2)
    command = torch.tensor([0.04, -0.04])
    for n in (0, 1, 2, 25):
        a, ra = eager.advance(state, command, n)
        b, rb = fast.advance(state, command, n)
        assert rb.drag.shape == (2, n) and b.populations.dtype == torch.float32
        # float32 populations (~0.1) agree to a few ulps. C_D scales the lattice force, a sum of a few
        # hundred link terms (round-off ~1e-6), by 1 / (U^2 n / 2) = 280 here: 1e-3 is a few times that.
        torch.testing.assert_close(b.populations, a.populations, rtol=0, atol=2e-6)
        torch.testing.assert_close(rb.drag, ra.drag, rtol=0, atol=1e-3)


def test_native_kernel_is_cached_and_a_missing_compiler_falls_back_with_a_warning(tmp_path, monkeypatch):
    monkeypatch.setattr(native, "_LOADED", {})
    assert native.load(torch.float64, cache_dir=tmp_path) is not None
    built = sorted((tmp_path / "native").glob("*.so"))
    assert len(built) == 1
    stamp = built[0].stat().st_mtime_ns
    monkeypatch.setattr(native, "_LOADED", {})
    assert native.load(torch.float64, cache_dir=tmp_path) is not None
    assert built[0].stat().st_mtime_ns == stamp  # reused, not rebuilt
    damaged = native._build("float", "_f32", tmp_path / "other")  # built, never loaded (a loaded file stays mapped)
    damaged.write_bytes(b"not a shared object")
    assert native.load(torch.float32, cache_dir=tmp_path / "other") is not None  # a damaged entry is rebuilt
    assert damaged.stat().st_size > 1000

    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("AFC_GRAPH_CACHE", str(tmp_path / "empty"))
    assert native.load(torch.float32) is None
    assert "no C compiler" in native.LAST_ERROR
    with pytest.warns(RuntimeWarning, match="native kernel unavailable"):
        flow = CylinderFlow(SolverConfig(cells_per_diameter=6), compile="native")
    assert flow.backend == "inductor"  # torch.compile is lazy: nothing is compiled until a step runs


def test_compile_argument_is_checked():
    allowed = "allowed: False, True, 'inductor', 'native'"
    with pytest.raises(ValueError, match=f"CylinderFlow.compile: got 'fast', {allowed}"):
        CylinderFlow(SolverConfig(cells_per_diameter=6), compile="fast")


def test_a_batch_split_over_threads_gives_the_same_result_as_one_thread():
    """Flows are independent: the split changes nothing, to the bit."""
    flow = CylinderFlow(SolverConfig(cells_per_diameter=8), compile="native")
    state = perturbed(flow, 5)
    command = torch.linspace(-0.05, 0.05, 5)
    one = flow.stepper.advance(state.populations, state.jet_strength, command, 12, flow._blend, threads=1)
    for threads in (2, 3, 5, 8):
        split = flow.stepper.advance(state.populations, state.jet_strength, command, 12, flow._blend, threads=threads)
        for a, b in zip(one, split):
            assert torch.equal(a, b)


def test_a_state_that_does_not_fit_the_flow_is_refused_before_the_kernel_runs():
    flow = CylinderFlow(SolverConfig(cells_per_diameter=6), compile="native")
    other = CylinderFlow(SolverConfig(cells_per_diameter=8)).initial_state(1)
    with pytest.raises(ValueError, match=r"populations must be a CPU torch.float32 tensor of shape \(B, 9, 132, 25\)"):
        flow.advance(other, torch.zeros(1), 1)
    state = flow.initial_state(1)
    with pytest.raises(ValueError, match="torch.float64"):
        flow.advance(FlowState(state.populations.double(), state.jet_strength, state.step), torch.zeros(1), 1)


@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_a_damaged_cached_kernel_is_rebuilt_never_loaded(tmp_path, monkeypatch, damage):
    """A truncated shared object crashed every run (bus error) and flipped bits ran with wrong forces."""
    built = native._build("double", "_f64", tmp_path)
    good = built.read_bytes()
    if damage == "truncate":
        built.write_bytes(good[: len(good) // 3])
    else:
        flipped = bytearray(good)
        flipped[len(good) // 2] ^= 0x10
        built.write_bytes(bytes(flipped))
    monkeypatch.setattr(native, "_LOADED", {})
    assert native.load(torch.float64, cache_dir=tmp_path) is not None
    assert native._verified(built) and len(built.read_bytes()) == len(good)


def test_a_kernel_cache_that_others_may_write_is_refused(tmp_path, monkeypatch):
    shared = tmp_path / "native"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setattr(native, "_LOADED", {})
    assert native.load(torch.float64, cache_dir=tmp_path) is None
    assert "writable by others" in native.LAST_ERROR
    shared.chmod(0o700)
    assert native.load(torch.float64, cache_dir=tmp_path) is not None
