"""Packaging: the shipped data found in a checkout, a wheel and a zip; the sdist and wheel contents;
the version in one place; a user's own demonstration (``wbc-dmp run --demo FILE``)."""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

import wbc_dmp
from wbc_dmp._resources import FOLDERS, data_files, data_path
from wbc_dmp.cli import main
from wbc_dmp.sim.demos import REACH_CSV, load_demo, save_demo
from wbc_dmp.sim.experiments import controller_config, experiment_dmp, make_loop

ROOT = Path(__file__).resolve().parents[1]


def shipped(folder: str) -> list[str]:
    """Files of the checkout's top-level data folder (the single source)."""
    return sorted(p.name for p in (ROOT / folder).iterdir() if p.is_file())


# ------------------------------------------------------------------ data_path
@pytest.mark.parametrize("folder", FOLDERS)
def test_data_path_finds_every_shipped_file(folder):
    assert data_files(folder) == shipped(folder) != []
    for name in shipped(folder):
        path = data_path(folder, name)
        assert path.is_file() and path.read_bytes() == (ROOT / folder / name).read_bytes()


def test_loaders_default_to_the_shipped_files():
    from wbc_dmp.control import DEFAULT_TSID_TOML
    from wbc_dmp.robot import DEFAULT_ROBOT_TOML

    assert DEFAULT_ROBOT_TOML == data_path("models", "ur5.toml")
    assert DEFAULT_TSID_TOML == data_path("controllers", "tsid.toml")
    assert REACH_CSV == data_path("models", "demo_reach_10s.csv")
    assert controller_config(60.0).dt == pytest.approx(1 / 60)


def test_data_path_errors_name_the_argument():
    with pytest.raises(ValueError, match=r"folder must be one of .*got 'studies'"):
        data_path("studies", "x.toml")
    with pytest.raises(ValueError, match=r"name: no shipped file 'nope.toml' in controllers/ \(have: .*tsid.toml"):
        data_path("controllers", "nope.toml")
    with pytest.raises(ValueError, match=r"rate_hz: no controller file for 250.0 Hz .*tsid_250hz.toml"):
        controller_config(250.0)


def test_setup_copies_the_same_folders():
    tree = ast.parse((ROOT / "setup.py").read_text())
    value = next(
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Assign) and any(getattr(t, "id", None) == "DATA_FOLDERS" for t in n.targets)
    )
    assert ast.literal_eval(value) == FOLDERS


# ------------------------------------------------------------------ version
def test_version_in_one_place(capsys):
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "wbc_dmp.__version__"}
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"wbc-dmp {wbc_dmp.__version__}"


def test_py_typed_marker_is_shipped():
    assert (Path(wbc_dmp.__file__).parent / "py.typed").is_file()


# ------------------------------------------------------------------ --demo FILE
def test_run_with_own_demo(tmp_path, capsys):
    t, Y = load_demo()
    own = save_demo(tmp_path / "my_reach.csv", t, Y + np.array([0.0, 0.05, -0.02]))
    loop = make_loop(demo=own)
    np.testing.assert_allclose(loop.dmp.goal_demo, Y[-1] + [0.0, 0.05, -0.02])
    assert experiment_dmp(str(own)).forcing is loop.dmp.forcing  # the same learned DMP (run-time options aside)
    assert main(["run", "E-3", "--rate", "60", "--demo", str(own)]) == 0
    words = capsys.readouterr().out.split()  # the rounded summary: name value pairs in columns
    assert dict(zip(words[::2], words[1::2], strict=True))["limit_violations"] == "0"


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "--demo: path: no demonstration file at"),
        ("t,x,y,z\n0,1,a,3\n", "--demo: bad.csv: not a number: line 2 column y: 'a'; 1 sample.*at least 5"),
        ("t,x,y\n0,1,2\n1,2,3\n", "--demo: bad.csv: missing column.s. z .the header must be t,x,y,z or t,x,y,z,qw"),
        ("t,x,y,z\n0,1,2,3\n", "--demo: bad.csv: 1 sample.s.; a demonstration needs at least 5"),
        ("t,x,y,z\n", "--demo: bad.csv: 0 sample.s.; a demonstration needs at least 5"),
    ],
)
def test_bad_demo_is_a_one_line_usage_error(tmp_path, capsys, content, message):
    bad = tmp_path / "bad.csv"
    if content is not None:
        bad.write_text(content)
    with pytest.raises(SystemExit) as exc:
        main(["run", "E-3", "--demo", str(bad)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("usage: wbc-dmp") and len(err) == 2 and "Traceback" not in err[1]
    assert re.search(message, err[1]), err[1]


# ------------------------------------------------------------------ sdist -> wheel, offline
def _can_build_wheel_offline() -> bool:
    import setuptools

    major, minor = (int(p) for p in setuptools.__version__.split(".")[:2])
    return (major, minor) >= (70, 1) or importlib.util.find_spec("wheel") is not None


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The sdist built from the checkout, and the wheel built from that sdist (no network)."""
    if not _can_build_wheel_offline():
        pytest.skip("building a wheel without the network needs the `wheel` package or setuptools >= 70.1")
    tmp = tmp_path_factory.mktemp("dist")
    name = (
        subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys; from setuptools import build_meta as b; print(b.build_sdist(sys.argv[1]))",
                str(tmp),
            ],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        )
        .stdout.strip()
        .splitlines()[-1]
    )
    sdist = tmp / name
    with tarfile.open(sdist) as tar:
        tar.extractall(tmp / "src", **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    (src,) = (tmp / "src").iterdir()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp / "wheel"),
            str(src),
        ],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"},
    )
    (wheel,) = (tmp / "wheel").glob("wbc_dmp-*.whl")
    return sdist, wheel


@pytest.mark.slow
def test_sdist_holds_what_the_wheel_is_built_from(built):
    sdist, _ = built
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    need = {
        "setup.py",
        "pyproject.toml",
        "MANIFEST.in",
        "README.md",
        "wbc_dmp/dmp/core.py",
        "wbc_dmp/dmp/_goal.c",
        "wbc_dmp/robot/plant_step.py",
        "wbc_dmp/control/tick_step.py",
        "wbc_dmp/sim/loop_command.py",
        "wbc_dmp/_avx.h",
        "wbc_dmp/_float64.h",
        "wbc_dmp/py.typed",
        "wbc_dmp/_resources.py",
    }
    need |= {f"{folder}/{name}" for folder in FOLDERS for name in shipped(folder)}
    assert need <= names, sorted(need - names)
    assert not any(n.endswith((".so", ".pyc")) or n.startswith("wbc_dmp/_data") for n in names)


@pytest.mark.slow
def test_wheel_carries_the_data_and_finds_it_from_a_zip(built, tmp_path):
    _, wheel = built
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        for folder in FOLDERS:
            for name in shipped(folder):
                assert zf.read(f"wbc_dmp/_data/{folder}/{name}") == (ROOT / folder / name).read_bytes()
        meta = zf.read(f"wbc_dmp-{wbc_dmp.__version__}.dist-info/METADATA").decode()
    assert "wbc_dmp/py.typed" in names and "wbc_dmp/cli.py" in names
    assert "wbc_dmp/dmp/core.py" in names  # the DMP step's source, run as Python under WBC_DMP_PURE_PYTHON=1
    assert not any(n.startswith(("models/", "controllers/", "tests/")) for n in names)
    assert f"\nVersion: {wbc_dmp.__version__}\n" in meta
    # the wheel itself on sys.path (zipimport): every shipped file is found and read
    code = (
        "import wbc_dmp, wbc_dmp._resources as r\n"
        "assert '.whl' in wbc_dmp.__file__, wbc_dmp.__file__\n"
        "for f in r.FOLDERS:\n"
        "    for n in r.data_files(f):\n"
        "        print(f, n, r.data_path(f, n).stat().st_size)\n"
        "from wbc_dmp.sim.experiments import controller_config, experiment_dmp\n"
        "print(controller_config(125.0).dt, experiment_dmp().goal_demo.shape)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(wheel)},
    ).stdout.splitlines()
    assert out[:-1] == [
        f"{folder} {name} {(ROOT / folder / name).stat().st_size}" for folder in FOLDERS for name in shipped(folder)
    ]
    assert out[-1] == "0.008 (3,)"
