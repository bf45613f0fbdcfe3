"""`cmake --install` puts a package that imports on its own: the extension, the pure-Python
part, the stubs and py.typed, under <prefix>/lib/python3.X/dist-packages/cage."""
import os
import subprocess
import sys

from conftest import BINARY_DIR


def test_cmake_install_gives_an_importable_package(tmp_path):
    install = subprocess.run(["cmake", "--install", str(BINARY_DIR), "--component", "python", "--prefix", str(tmp_path)],
                             capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stderr
    site = tmp_path / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "dist-packages"
    names = sorted(p.name for p in (site / "cage").iterdir())
    assert {"__init__.py", "errors.py", "__init__.pyi", "_cage.pyi", "py.typed"} <= set(names), names
    assert any(n.startswith("_cage.") and n.endswith(".so") for n in names), names
    env = dict(os.environ, PYTHONPATH=str(site))
    probe = subprocess.run([sys.executable, "-c", "import cage; print(cage.__file__); print(len(cage.Store()))"],
                           capture_output=True, text=True, env=env, cwd=tmp_path, timeout=60)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.split() == [str(site / "cage" / "__init__.py"), "0"]
