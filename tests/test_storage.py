"""Stored certificates: exact round trips, binding to their plant, and seeded fuzzing of the files.

Every corrupted variant of a saved table or design must either be rejected with the file
format's own error, or load a certificate that passes verification: never another exception.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

import lurempc as lm

FUZZ_VARIANTS = 300
"""Corrupted variants per file kind (truncations, byte flips, digit changes, semantic edits)."""
FUZZ_SECONDS_PER_VARIANT = 2.0
"""A generous bound on one load of a small file (bounded work: size and entry limits)."""


@pytest.fixture(scope="module")
def small_table(arm):
    return lm.design_offline_table(
        arm.system, arm.constraints, arm.Q, arm.R, tau=arm.tau, n_ellipsoids=3, alpha_max=arm.alpha_max
    )


def _text_variants(text: str, rng: np.random.Generator, count: int) -> list[bytes]:
    data = text.encode("utf-8")
    digits = [i for i, ch in enumerate(text) if ch.isdigit()]
    out = []
    for k in range(count):
        kind = k % 4
        if kind == 0:  # truncation
            out.append(data[: int(rng.integers(0, len(data)))])
        elif kind == 1:  # byte flips
            b = bytearray(data)
            for i in rng.integers(0, len(b), size=int(rng.integers(1, 4))):
                b[i] ^= 1 << int(rng.integers(0, 8))
            out.append(bytes(b))
        elif kind == 2:  # digit changes
            chars = list(text)
            for i in rng.choice(digits, size=int(rng.integers(1, 4))):
                chars[i] = str(int(rng.integers(0, 10)))
            out.append("".join(chars).encode("utf-8"))
        else:  # structural noise: an inserted or removed character
            i = int(rng.integers(0, len(data)))
            out.append(data[:i] + (b"" if rng.random() < 0.5 else bytes([int(rng.integers(32, 127))])) + data[i + 1 :])
    return out


def _semantic_variants(doc: dict, rng: np.random.Generator, paths: list[list], count: int) -> list[bytes]:
    out = []
    for _ in range(count):
        d = json.loads(json.dumps(doc))
        path = paths[int(rng.integers(0, len(paths)))]
        target = d
        for key in path[:-1]:
            target = target[key]
        value = np.array(target[path[-1]], dtype=float)
        value = value * (1.0 + rng.normal(scale=float(rng.choice([1e-12, 1e-6, 1e-2, 1.0])), size=value.shape))
        target[path[-1]] = value.tolist()
        out.append(json.dumps(d).encode("utf-8"))
    return out


def _check_variants(tmp_path, variants, load, error, verify):
    loaded = 0
    for k, data in enumerate(variants):
        p = tmp_path / f"v{k}.json"
        p.write_bytes(data)
        t0 = time.perf_counter()
        try:
            obj = load(p)
        except error:
            pass
        else:
            verify(obj)
            loaded += 1
        assert time.perf_counter() - t0 < FUZZ_SECONDS_PER_VARIANT, f"variant {k} took too long"
    return loaded


def test_fuzzed_tables_are_rejected_or_verified(small_table, tmp_path):
    rng = np.random.default_rng(11)
    doc = small_table.to_dict()
    text = json.dumps(doc, indent=1)
    paths = [["entries", j, key] for j in range(3) for key in ("P", "K", "alpha")]
    paths += [["system", "A"], ["system", "B"], ["constraints", "C"], ["tau"], ["Q"]]
    variants = _text_variants(text, rng, FUZZ_VARIANTS // 2) + _semantic_variants(doc, rng, paths, FUZZ_VARIANTS // 2)

    def verify(table):
        assert all(c.ok for c in table.certificates)

    loaded = _check_variants(tmp_path, variants, lm.LookupTable.load, lm.TableFormatError, verify)
    assert 0 < loaded < len(variants)  # some edits are harmless (a 1e-12 change), most are not


def test_fuzzed_designs_are_rejected_or_verified(arm_terminal, tmp_path):
    rng = np.random.default_rng(12)
    doc = arm_terminal.to_dict()
    text = json.dumps(doc, indent=1)
    paths = [["P"], ["K"], ["alpha"], ["tau"], ["system", "A"], ["system", "G"], ["constraints", "D"], ["Q"], ["R"]]
    variants = _text_variants(text, rng, FUZZ_VARIANTS // 2) + _semantic_variants(doc, rng, paths, FUZZ_VARIANTS // 2)

    def verify(design):
        assert design.certificate.ok

    loaded = _check_variants(tmp_path, variants, lm.FeedbackDesign.load, lm.DesignFormatError, verify)
    assert 0 < loaded < len(variants)


def test_design_round_trip_is_exact_and_bound(arm, arm_terminal, tmp_path):
    path = arm_terminal.save(tmp_path / "terminal.json")
    loaded = lm.FeedbackDesign.load(path, system=arm.system, constraints=arm.constraints)
    for name in ("K", "P", "X", "Q", "R"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(arm_terminal, name), err_msg=name)
    assert (loaded.alpha, loaded.tau, loaded.log_det, loaded.theorem) == (
        arm_terminal.alpha,
        arm_terminal.tau,
        arm_terminal.log_det,
        arm_terminal.theorem,
    )
    other = lm.examples.flexible_link_arm(a43=-16.17)
    with pytest.raises(lm.PlantMismatchError, match="plant's A"):
        lm.FeedbackDesign.load(path, system=other.system)
    with pytest.raises(lm.OutputError, match="exists"):
        arm_terminal.save(path)


def test_a_tampered_design_is_rejected(arm_terminal, tmp_path):
    doc = arm_terminal.to_dict()
    doc["K"] = (1.5 * np.array(doc["K"])).tolist()  # a more aggressive gain the ellipsoid does not certify
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(lm.DesignFormatError, match="fails verification"):
        lm.FeedbackDesign.load(path)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.__setitem__("version", True), r"version: unsupported version True"),
        (lambda d: d.__setitem__("alpha_max", 1.0), r"alpha_max = 1 is below alpha_0"),
        (lambda d: d["entries"][1].__setitem__("j", 1.0), r"entries\[1\]\.j: must be an integer"),
        (lambda d: d["entries"][1].__setitem__("alpha", [0.5]), r"entries\[1\]\.alpha: must be a number"),
        (lambda d: d.__setitem__("extra", 1), r"unknown key 'extra'"),
        (lambda d: d["system"].__setitem__("z_max", ["inf"]), r"system\.z_max\[0\]: must be a number"),
    ],
)
def test_strict_table_schema(small_table, edit, message):
    doc = json.loads(json.dumps(small_table.to_dict()))
    edit(doc)
    with pytest.raises(lm.TableFormatError, match=message):
        lm.LookupTable.from_dict(doc)


def test_table_limits_and_encoding(small_table, tmp_path):
    path = small_table.save(tmp_path / "t.json")
    with pytest.raises(lm.TableFormatError, match="more than the limit of 100"):
        lm.LookupTable.load(path, max_bytes=100)
    with pytest.raises(lm.TableFormatError, match="must have 1 to 2 items"):
        lm.LookupTable.load(path, max_entries=2)
    (tmp_path / "latin1.json").write_bytes(b'{"format": "\xe9"}')
    with pytest.raises(lm.TableFormatError, match="not UTF-8"):
        lm.LookupTable.load(tmp_path / "latin1.json")
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(lm.TableFormatError, match="nested too deeply|not a lurempc"):
        lm.LookupTable.load(tmp_path / "deep.json")
    (tmp_path / "huge.json").write_text(path.read_text().replace('"tau": 2.68', '"tau": 1e999'))
    with pytest.raises(lm.TableFormatError, match="tau: must be a finite number"):
        lm.LookupTable.load(tmp_path / "huge.json")


def test_load_compares_the_weights_and_tau(arm, small_table, tmp_path):
    path = small_table.save(tmp_path / "t.json")
    lm.LookupTable.load(path, system=arm.system, constraints=arm.constraints, Q=arm.Q, R=arm.R, tau=arm.tau)
    with pytest.raises(lm.PlantMismatchError, match="another Q"):
        lm.LookupTable.load(path, Q=2.0 * arm.Q)
    with pytest.raises(lm.PlantMismatchError, match="tau"):
        lm.LookupTable.load(path, tau=1.0)
    wider = lm.Constraints.box(4, 1, x_max=[np.pi / 2, None, np.pi / 2, None], u_max=15.0)
    with pytest.raises(lm.PlantMismatchError, match="constraints' D"):
        lm.LookupTable.load(path, constraints=wider)
