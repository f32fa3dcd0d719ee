"""The backend seam: one table dataclass, a registry, fallbacks and the native kernel's layout check."""

import pytest
import torch

from afc_graph.solver import CylinderFlow, SolverConfig, backends
from afc_graph.solver.backends import native
from afc_graph.solver.tables import StepTables


def test_the_shipped_backends_are_registered_and_each_runs_the_same_step():
    assert set(backends.available()) >= {"eager", "inductor", "native"}
    cfg = SolverConfig(cells_per_diameter=6, bulk_viscosity_ratio=5.0)
    flows = [CylinderFlow(cfg, dtype=torch.float64, compile=mode) for mode in (False, "native")]
    assert [f.backend for f in flows] == ["eager", "native"]
    state = flows[0].initial_state(2)
    results = [f.advance(state, torch.tensor([0.03, -0.01], dtype=torch.float64), 9)[0] for f in flows]
    assert float((results[0].populations - results[1].populations).abs().max()) < 1e-13


def test_an_unavailable_backend_falls_back_to_the_next_with_a_warning(monkeypatch):
    class Broken(backends.Backend):
        name, description = "broken", "broken kernel"

        def __init__(self, tables, device, dtype):
            raise backends.BackendUnavailable("no such hardware")

    monkeypatch.setitem(backends._REGISTRY, "broken", Broken)
    monkeypatch.setitem(backends.PREFERENCE, "broken-first", {"*": ("broken", "eager")})
    flow = CylinderFlow(SolverConfig(cells_per_diameter=6))
    with pytest.warns(RuntimeWarning, match=r"broken kernel unavailable \(no such hardware\); using eager mode"):
        stepper = backends.create("broken-first", flow.tables, flow.device, flow.dtype)
    assert stepper.name == "eager"


def test_the_kernel_struct_is_generated_from_the_tables_and_a_mismatch_is_refused(tmp_path, monkeypatch):
    names = [f.name for f in StepTables.native_fields()]
    assert native.layout_string().replace("REAL ", "").replace("int64_t ", "").split(",") == names
    monkeypatch.setattr(native, "_LOADED", {})
    assert native.load(torch.float64, cache_dir=tmp_path) is not None  # the shipped kernel matches
    fields = StepTables.native_fields()
    swapped = [fields[1], fields[0], *fields[2:]]  # a struct out of step with the kernel
    monkeypatch.setattr(StepTables, "native_fields", classmethod(lambda cls: swapped))
    monkeypatch.setattr(native, "_LOADED", {})
    assert native.load(torch.float64, cache_dir=tmp_path) is None
    assert "differs from StepTables" in native.LAST_ERROR
