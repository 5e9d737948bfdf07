"""The kernel cache guard: an edit of any kernel source clears every cached kernel."""

from cablehaptics._jit import _fingerprint, _invalidate_stale_kernels


def _package(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "__pycache__").mkdir()
    (pkg / "a.py").write_text("@maybe_jit\ndef f(x):\n    return x\n")
    (pkg / "sub" / "b.py").write_text("@maybe_jit\ndef g(x):\n    return 2 * x\n")
    (pkg / "plain.py").write_text("def h(x):\n    return x\n")
    return pkg


def test_fingerprint_tracks_kernel_sources_only(tmp_path):
    pkg = _package(tmp_path)
    before = _fingerprint(pkg)
    (pkg / "plain.py").write_text("def h(x):\n    return -x\n")
    assert _fingerprint(pkg) == before
    (pkg / "sub" / "b.py").write_text("@maybe_jit\ndef g(x):\n    return 3 * x\n")
    assert _fingerprint(pkg) != before


def test_stale_caches_are_removed_in_every_subpackage(tmp_path):
    pkg = _package(tmp_path)
    cached = [pkg / "__pycache__" / "a.f-1.py311.nbi", pkg / "sub" / "__pycache__" / "b.g.nbc"]
    _invalidate_stale_kernels(pkg)  # first run: stamp written
    for path in cached:
        path.write_text("x")
    _invalidate_stale_kernels(pkg)  # nothing changed: caches kept
    assert all(p.exists() for p in cached)
    (pkg / "a.py").write_text("@maybe_jit\ndef f(x):\n    return x + 1\n")
    _invalidate_stale_kernels(pkg)  # a kernel source changed: every cache goes
    assert not any(p.exists() for p in cached)
    assert (pkg / "__pycache__" / "kernels.sha256").read_text().strip() == _fingerprint(pkg)
