"""Plant-family TOML files (hydroqft.ident.family_file)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from hydroqft.errors import HydroqftError
from hydroqft.ident.equivalent import FamilyResult, model_based_family
from hydroqft.ident.family_file import nominal_index, read_family_file, write_family_file


def _family(kind="force", form="alpha"):
    alphas = np.array([[1e5, 0.01, 30.0], [2e5, 0.02, 40.0], [4e5, 0.03, 50.0],
                       [8e5, -0.01, 20.0]])
    return FamilyResult(kind, alphas, np.array([99.0, 98.5, 97.1, 99.9]),
                            [{}] * 4, form=form)


def test_roundtrip_alpha_form(tmp_path):
    fam = _family()
    path = write_family_file(tmp_path / "f.toml", fam)
    text = path.read_text()
    assert text.startswith("# hydroqft plant family\n")
    doc = tomllib.loads(text)
    assert doc["kind"] == "force" and doc["form"] == "alpha" and doc["source"] == "model"
    assert doc["pairs"] == 4 and doc["worst_fit_percent"] == 97.1
    assert doc["ranges"]["alpha_1"] == [1e5, 8e5]
    tfs, nominal, meta = read_family_file(path)
    assert len(tfs) == 4 and meta["kind"] == "force" and meta["ranges"]["alpha_3"] == [20, 50]
    # descending powers: a1/((s+a2)(s+a3)) = a1/(s^2 + (a2+a3)s + a2 a3)
    np.testing.assert_allclose(tfs[1].den_coeffs, [1.0, 40.02, 0.8])
    np.testing.assert_allclose(tfs[1].num_coeffs, [2e5])
    # median: log a1 between 2e5 and 4e5, a2 0.015, a3 35 -> member 1 or 2, 1 is nearer
    assert nominal == 1 == nominal_index(fam.alphas)
    for tf, ref in zip(tfs, fam.transfer_functions, strict=True):
        w = np.logspace(-1, 3, 20)
        np.testing.assert_allclose(tf.freqresp(w), ref.freqresp(w), rtol=1e-12)


def test_roundtrip_quadratic_model_family(tmp_path):
    fam = model_based_family("position-disturbance", samples=1, outputs_per_sample=3, seed=4)
    path = write_family_file(tmp_path / "p.toml", fam, source="logs")
    tfs, nominal, meta = read_family_file(path)
    assert meta["form"] == "quadratic" and meta["source"] == "logs"
    assert 0 <= nominal < len(tfs) == len(fam.alphas)
    np.testing.assert_allclose(tfs[0].den_coeffs, [1.0, *fam.alphas[0, 1:]], rtol=1e-15)
    assert meta["worst_fit_percent"] == pytest.approx(fam.fit_percent.min())


def _rewrite(tmp_path, old, new):
    path = write_family_file(tmp_path / "f.toml", _family())
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("old,new,match", [
    ("nominal = 1", "nominal = 7", "nominal = 7 is not an index"),
    ("nominal = 1", "nominal_ = 1", "nominal_: unknown key \\(did you mean 'nominal'\\?\\)"),
    ("den = [1.0", "den = [nan", "replace NaN"),
    ('kind = "force"', 'kind = "torque"', "kind: 'torque' is unknown"),
    ("alpha_2 = ", "alpha_x = ", "ranges.alpha_x: unknown key \\(did you mean 'alpha_2'"),
    ("pairs = 4", "pairs = 4\n[[[", "malformed TOML"),
])
def test_bad_files(tmp_path, old, new, match):
    path = _rewrite(tmp_path, old, new)
    with pytest.raises(HydroqftError, match=match) as info:
        read_family_file(path)
    assert "\n" not in str(info.value)


def test_empty_tfs_and_missing_file(tmp_path):
    path = write_family_file(tmp_path / "f.toml", _family())
    text = path.read_text()
    head = text[:text.index("[[tfs]]")]
    path.write_text(head.replace("[ranges]", "tfs = []\n[ranges]"))
    with pytest.raises(HydroqftError, match="tfs: expected a non-empty list"):
        read_family_file(path)
    with pytest.raises(HydroqftError, match="family file not found"):
        read_family_file(tmp_path / "nope.toml")


def test_non_finite_member_is_not_written(tmp_path):
    fam = _family()
    fam.alphas[2, 2] = np.nan
    with pytest.raises(HydroqftError, match="non-finite"):
        write_family_file(tmp_path / "bad.toml", fam)
    assert not (tmp_path / "bad.toml").exists()
