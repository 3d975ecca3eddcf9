"""What a newcomer installs: the sdist and the wheel built from it carry the shipped configs, and
the wheel, installed into a fresh venv, runs `rlv init demo && cd demo && rlv simulate
reference.toml -c cond1` from a directory outside the checkout.

To stay quick (about 15 s) the fresh venv has no pip and no dependencies of its own: a .pth
file puts this environment's site-packages after its own (a path listed in a .pth file is only
appended to sys.path, the .pth files inside it, like an editable install of this checkout, are
not read), and the wheel goes in with --no-deps. The test asserts that rlv_mujoco is imported
from the wheel's copy in the fresh venv, not from the checkout.
"""

import os
import subprocess
import sys
import sysconfig
import tarfile
import venv
import zipfile
from pathlib import Path

import pytest

from rlv_mujoco.resources import HOWTO_NAME, INIT_CONFIGS, shipped_configs

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = [f"rlv_mujoco/configs/{name}" for name in shipped_configs()]


def _run(args, cwd, env=None, timeout=120) -> subprocess.CompletedProcess:
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{' '.join(map(str, args))} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    return done


def test_the_checkout_configs_are_the_package_configs():
    """One copy: the top-level configs is a link to the package's directory."""
    assert (ROOT / "configs").is_symlink()
    assert (ROOT / "configs").resolve() == (ROOT / "rlv_mujoco" / "configs").resolve()
    assert {"reference.toml", "pin4.toml"} <= set(shipped_configs()) and set(INIT_CONFIGS) <= set(shipped_configs())


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[str, Path]:
    """The sdist, built from the checkout, and the wheel, built from the sdist (as `python -m build` does)."""
    dist = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-c", f"from setuptools import build_meta; build_meta.build_sdist({str(dist)!r})"], cwd=ROOT)
    (sdist,) = dist.glob("*.tar.gz")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(dist), str(sdist)], cwd=dist,
         timeout=300)
    (wheel,) = dist.glob("*.whl")
    return {"sdist": sdist, "wheel": wheel}


def test_sdist_and_wheel_carry_the_configs(built):
    with tarfile.open(built["sdist"]) as archive:
        names = {name.split("/", 1)[1] for name in archive.getnames() if "/" in name}
    assert set(SHIPPED) <= names and "rlv_mujoco/native/laws.c" in names and "LICENSE" in names
    with zipfile.ZipFile(built["wheel"]) as archive:
        names = set(archive.namelist())
        assert set(SHIPPED) <= names
        shipped = archive.read("rlv_mujoco/configs/reference.toml").decode()
    assert shipped == (ROOT / "configs" / "reference.toml").read_text()


def test_the_wheel_runs_outside_the_checkout(built, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    own = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp_path)
               .stdout.strip())
    here = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (own / "_outer_environment.pth").write_text("\n".join(sorted(here)) + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--quiet", str(built["wheel"])],
         cwd=tmp_path, timeout=300)

    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(RERUN="off", MPLBACKEND="Agg", PATH=f"{env_dir / 'bin'}{os.pathsep}{env.get('PATH', '')}")
    where = _run([python, "-c", "import rlv_mujoco; print(rlv_mujoco.__file__)"], cwd=work, env=env).stdout.strip()
    assert Path(where).is_relative_to(own), f"rlv_mujoco came from {where}, not from the wheel in {own}"
    assert not Path(where).is_relative_to(ROOT)

    rlv = str(env_dir / "bin" / "rlv")
    _run([rlv, "init", "demo"], cwd=work, env=env)
    demo = work / "demo"
    assert sorted(p.name for p in demo.iterdir()) == sorted([*INIT_CONFIGS, HOWTO_NAME])
    assert (demo / "reference.toml").read_text() == (ROOT / "configs" / "reference.toml").read_text()
    landing = _run([rlv, "simulate", "reference.toml", "-c", "cond1", "--json", "cond1.json"], cwd=demo, env=env)
    assert "peak body acceleration" in landing.stdout
    assert '"a_max"' in (demo / "cond1.json").read_text()

    again = subprocess.run([rlv, "init", "demo"], cwd=work, env=env, capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "already exist" in again.stderr and "Traceback" not in again.stderr
    missing = subprocess.run([rlv, "geometry", "configs/reference.toml"], cwd=work, env=env, capture_output=True,
                             text=True, timeout=60)
    assert missing.returncode == 2 and "rlv init" in missing.stderr


def test_init_refuses_to_overwrite_without_force(tmp_path):
    from typer.testing import CliRunner

    from rlv_mujoco.cli import app

    runner = CliRunner()
    target = tmp_path / "new" / "dir"
    first = runner.invoke(app, ["init", str(target)])
    assert first.exit_code == 0, first.output
    assert (target / "pin4.toml").read_text() == (ROOT / "configs" / "pin4.toml").read_text()
    (target / "reference.toml").write_text("# mine\n")
    refused = runner.invoke(app, ["init", str(target)])
    assert refused.exit_code == 2 and "already exist" in refused.output and "--force" in refused.output
    assert (target / "reference.toml").read_text() == "# mine\n"  # nothing written
    forced = runner.invoke(app, ["init", str(target), "--force"])
    assert forced.exit_code == 0 and (target / "reference.toml").read_text().startswith("# Reference vehicle")
    not_dir = runner.invoke(app, ["init", str(target / HOWTO_NAME)])
    assert not_dir.exit_code == 2 and "not a directory" in not_dir.output
    assert len(not_dir.output.strip().splitlines()) == 1
