"""romo/_core.pyi must be what pybind11-stubgen makes of the built module.

Regenerate after changing a binding:
    pybind11-stubgen romo._core -o /tmp/stubs && cp /tmp/stubs/romo/_core.pyi romo/_core.pyi
"""
import inspect
import pathlib
import subprocess
import sys

import romo._core

STUB = pathlib.Path(__file__).resolve().parents[1] / "romo" / "_core.pyi"


def test_stub_is_current(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pybind11_stubgen", "romo._core", "-o", str(tmp_path)],
        check=True, capture_output=True, text=True,
    )
    generated = (tmp_path / "romo" / "_core.pyi").read_text()
    assert generated == STUB.read_text(), (
        "romo/_core.pyi is stale: regenerate it with "
        "`pybind11-stubgen romo._core -o /tmp/stubs && cp /tmp/stubs/romo/_core.pyi romo/_core.pyi`"
    )


def test_every_kernel_is_public_and_documented():
    import romo.kernels

    names = {n for n, f in inspect.getmembers(romo._core) if callable(f) and not n.startswith("_")}
    assert names <= set(romo.kernels.__all__)
    for n in names:
        doc = getattr(romo._core, n).__doc__
        assert doc and len(doc.splitlines()) >= 2, n
    assert (STUB.parent / "py.typed").exists()
