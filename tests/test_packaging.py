"""The wheel carries every package, the scenario files, the kernel source and the accuracy table."""

import os
import shlex
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def test_the_package_list_covers_the_tree():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("afc_graph", "agents")
             for p in (ROOT / top).rglob("__init__.py") if "__pycache__" not in p.parts}
    assert listed == found | {"afc_graph.scenarios"}


@pytest.mark.slow
def test_a_built_wheel_installed_elsewhere_loads_every_shipped_scenario(tmp_path):
    """A non-editable install found no scenario: they lay outside the package."""
    build = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "wheel"), str(ROOT)]
    try:
        import setuptools  # noqa: F401  (build here, without fetching a build backend)

        build.insert(4, "--no-build-isolation")
    except ImportError:
        pass
    subprocess.run(build, check=True, capture_output=True, timeout=600)
    (wheel,) = (tmp_path / "wheel").glob("afc_graph-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = sorted(p.name for p in (ROOT / "scenarios").glob("*.toml"))
    assert {f"afc_graph/scenarios/{n}" for n in shipped} <= names
    assert {"afc_graph/solver/backends/lbm_kernel.c", "afc_graph/accuracy.json"} <= names
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)],
                   check=True, capture_output=True, timeout=600)
    code = ("import afc_graph, json; from afc_graph import available_scenarios, load_scenario; "
            "[load_scenario(n) for n in available_scenarios()]; "
            "print(json.dumps([afc_graph.__file__, available_scenarios()]))")
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    import json

    where, names_loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert where.startswith(str(target)) and names_loaded == [n[:-5] for n in shipped]

    # the README's main job, as its first command states it, from the installed wheel (kernel built from the
    # wheel's C source, bank generated, training, evaluation and report)
    readme = (ROOT / "README.md").read_text()
    line = next(ln for ln in readme.splitlines() if ".venv/bin/afc-graph train" in ln)
    args = shlex.split(line.split(".venv/bin/afc-graph ", 1)[1])
    args[args.index("--out") + 1] = str(tmp_path / "demo")
    job = subprocess.run([sys.executable, "-m", "agents.cli", *args], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=900)
    assert job.returncode == 0, job.stderr[-3000:]
    assert json.loads(job.stdout.strip().splitlines()[-1])["evaluation"]["t10-20"]["r_D"] is not None
    written = {p.name for p in (tmp_path / "demo").iterdir()}
    assert {"evaluation.md", "flowfield.png", "wake.gif", "checkpoint.pt"} <= written


@pytest.mark.slow
def test_the_sdist_carries_the_scenarios_and_builds_a_complete_wheel(tmp_path):
    """The source distribution is what an index builds wheels from: it must hold the scenario files too."""
    import tarfile

    code = ("import sys; from setuptools import build_meta as b; "
            "print(b.build_sdist(sys.argv[1]))")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    sdist = tmp_path / out.stdout.strip().splitlines()[-1]
    with tarfile.open(sdist) as tar:
        names = set(tar.getnames())
        tar.extractall(tmp_path / "src", filter="data")
    root = sdist.name[:-len(".tar.gz")]
    shipped = sorted(p.name for p in (ROOT / "scenarios").glob("*.toml"))
    assert {f"{root}/scenarios/{n}" for n in shipped} <= names
    assert {f"{root}/afc_graph/solver/backends/lbm_kernel.c", f"{root}/afc_graph/accuracy.json"} <= names
    wheel_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w",
                    str(wheel_dir), str(tmp_path / "src" / root)], check=True, capture_output=True, timeout=600)
    (wheel,) = wheel_dir.glob("afc_graph-*.whl")
    assert {f"afc_graph/scenarios/{n}" for n in shipped} <= set(zipfile.ZipFile(wheel).namelist())
