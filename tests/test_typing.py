"""Type checkers read the installed package: py.typed ships, and the lazy names have their real types (the stubs)."""

import ast
import importlib.metadata
import subprocess
import sys
from pathlib import Path

import pytest

import dnpl
import dnpl.gbn

ROOT = Path(__file__).resolve().parent.parent

USER_CODE = """\
import dnpl
from dnpl.rng import Rng

program = dnpl.load("parking.dnp")
reveal_type(program.run(seed=1))
Rng("one")
dnpl.lod("parking.dnp")
"""


def installed_package(cwd: Path) -> Path:
    """Where `import dnpl` finds the package when the checkout is not on sys.path."""
    out = subprocess.run(
        [sys.executable, "-c", "import dnpl, pathlib; print(pathlib.Path(dnpl.__file__).parent)"],
        cwd=cwd,
        capture_output=True,
        text=True,
        check=True,
    )
    return Path(out.stdout.strip())


def test_the_installed_package_has_py_typed(tmp_path):
    package = installed_package(tmp_path)
    assert (package / "py.typed").is_file(), f"no py.typed in {package}"
    # A regular (not editable) install lists every file it put in site-packages: py.typed is one of them.
    record = [str(f) for f in importlib.metadata.files("dnpl") or []]
    if "dnpl/__init__.py" in record:
        assert "dnpl/py.typed" in record, "the wheel did not ship dnpl/py.typed"


@pytest.mark.slow  # about 10 s: a wheel built and installed, then mypy over a user's script
def test_a_type_checker_sees_the_installed_api(tmp_path):
    (tmp_path / "mypy.ini").write_text("[mypy]\n")  # this file's settings, not the user's or the project's
    (tmp_path / "user.py").write_text(USER_CODE)
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", "mypy.ini", "--no-incremental", "user.py"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    lines = out.stdout.splitlines()
    assert not [line for line in lines if "import-untyped" in line or "import-not-found" in line], out.stdout
    assert 'user.py:5: note: Revealed type is "dnpl.engine.run.RunResult"' in lines, out.stdout
    assert any(line.startswith("user.py:6: error:") and "[arg-type]" in line for line in lines), out.stdout
    assert any(line.startswith("user.py:7: error:") and "[attr-defined]" in line for line in lines), out.stdout
    assert out.returncode == 1, out.stdout + out.stderr


def stub_imports(path: Path) -> dict[str, str]:
    """name → module of the imports in the stub `path`."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {a.asname or a.name: n.module or "" for n in tree.body if isinstance(n, ast.ImportFrom) for a in n.names}


def test_the_typed_names_are_the_lazy_ones():
    # The type checker's view of `dnpl.X` and what `dnpl.X` is at run time come from the same module.
    assert stub_imports(ROOT / "dnpl" / "__init__.pyi") == dnpl._API
    for name, module in dnpl._API.items():
        assert getattr(dnpl, name) is getattr(sys.modules[module], name), name
    lazy = {name: f"dnpl.gbn.{module}" for name, module in dnpl.gbn._EXPORTS.items()}
    assert stub_imports(ROOT / "dnpl" / "gbn" / "__init__.pyi") == lazy
    for name, module in lazy.items():
        assert getattr(dnpl.gbn, name) is getattr(sys.modules[module], name), name
