"""The lazy package: the checkers' modules load without pydrake, every public name still resolves."""

from __future__ import annotations

import ast
import importlib
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

import uavcert

SRC = Path(uavcert.__file__).resolve().parents[1]  # the tree under test, also for the subprocesses


def run_python(code: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)


def test_checker_modules_and_the_certificate_reader_load_no_pydrake():
    out = run_python(
        "import uavcert.check, uavcert.exact, uavcert.sets, uavcert.problem, uavcert.model, uavcert.options, "
        "uavcert.results, uavcert.certificate, uavcert.recheck; import sys; "
        "assert not any(m.startswith('pydrake') for m in sys.modules), "
        "sorted(m for m in sys.modules if m.startswith('pydrake'))[:5]; "
        "assert uavcert.__file__.startswith(" + repr(str(SRC)) + "), uavcert.__file__"
    )
    assert out.returncode == 0, out.stderr


def test_plain_import_loads_no_submodule_until_a_name_is_used():
    out = run_python(
        "import sys, uavcert; assert 'uavcert.pipeline' not in sys.modules; "
        "v = uavcert.verify; assert 'uavcert.pipeline' in sys.modules; "
        "from uavcert.pipeline import verify; assert v is verify"
    )
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("name", uavcert.__all__)
def test_every_public_name_resolves_to_its_module(name):
    module = uavcert._EXPORTS[name]
    assert getattr(uavcert, name) is getattr(importlib.import_module(module), name)


def test_all_exports_and_type_checking_imports_agree():
    tree = ast.parse(Path(uavcert.__file__).read_text())
    guarded = next(n for n in tree.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING")
    imports = {a.name: n.module for n in guarded.body if isinstance(n, ast.ImportFrom) for a in n.names}
    assert imports == uavcert._EXPORTS
    assert sorted(uavcert.__all__) == sorted(uavcert._EXPORTS)
    assert len(set(uavcert.__all__)) == len(uavcert.__all__)


def test_dir_star_import_and_unknown_names():
    assert set(uavcert.__all__) <= set(dir(uavcert))
    namespace: dict[str, object] = {}
    exec("from uavcert import *", namespace)
    assert set(uavcert.__all__) <= set(namespace)
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        uavcert.no_such_name  # noqa: B018
    assert isinstance(uavcert.pipeline, types.ModuleType)  # submodules still reachable as attributes


def test_simulate_stays_the_function_whoever_imports_the_submodule_first():
    out = run_python(
        "import uavcert, uavcert.simulate, sys; import types; "
        "assert callable(uavcert.simulate) and not isinstance(uavcert.simulate, types.ModuleType); "
        "assert uavcert.simulate is sys.modules['uavcert.simulate'].simulate"
    )
    assert out.returncode == 0, out.stderr
