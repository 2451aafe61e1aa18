"""The disk cache of compiled code: atomic entries, corruption detected and rebuilt."""

from __future__ import annotations

import pytest

from lurempc import _cache


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(_cache.ENV_VAR, str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_an_entry_is_built_once_and_reused(cache):
    calls = []

    def build(folder):
        calls.append(folder)
        (folder / "lib.txt").write_text("built")

    key = _cache.cache_key("source", b"\x00numbers")
    first = _cache.cached_entry("demo", key, ["lib.txt"], build)
    second = _cache.cached_entry("demo", key, ["lib.txt"], build)
    assert first == second == cache / "demo" / key and len(calls) == 1
    assert (first / "lib.txt").read_text() == "built"


def test_a_corrupted_entry_is_rebuilt(cache):
    key = _cache.cache_key("x")
    entry = _cache.cached_entry("demo", key, ["lib.txt"], lambda f: (f / "lib.txt").write_text("good"))
    (entry / "lib.txt").write_text("truncated")
    rebuilt = _cache.cached_entry("demo", key, ["lib.txt"], lambda f: (f / "lib.txt").write_text("good"))
    assert (rebuilt / "lib.txt").read_text() == "good"


def test_a_failed_build_leaves_no_entry(cache):
    def build(folder):
        (folder / "lib.txt").write_text("half")
        raise RuntimeError("compiler crashed")

    with pytest.raises(RuntimeError, match="compiler crashed"):
        _cache.cached_entry("demo", _cache.cache_key("y"), ["lib.txt"], build)
    assert list((cache / "demo").iterdir()) == []


def test_keys_separate_their_parts():
    assert _cache.cache_key("ab", "c") != _cache.cache_key("a", "bc")


@pytest.mark.skipif(_cache.c_compiler() is None, reason="no C compiler")
def test_a_c_library_compiles(tmp_path):
    src = tmp_path / "f.c"
    src.write_text("double twice(double x) { return 2.0 * x; }\n")
    _cache.compile_shared_library(src, tmp_path / "f.so")
    import ctypes

    lib = ctypes.CDLL(str(tmp_path / "f.so"))
    lib.twice.restype, lib.twice.argtypes = ctypes.c_double, [ctypes.c_double]
    assert lib.twice(1.5) == 3.0
    bad = tmp_path / "bad.c"
    bad.write_text("this is not C")
    with pytest.raises(RuntimeError, match="compiler failed"):
        _cache.compile_shared_library(bad, tmp_path / "bad.so")
