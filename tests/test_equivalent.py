"""Model-based LTI-equivalent families (Sec. 4.2.2): inverse model + Golubev fit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydroqft.cli import main
from hydroqft.ident.equivalent import THESIS_RANGES, model_based_family


def test_force_family_has_the_thesis_form_and_sane_ranges():
    fam = model_based_family("force", samples=4, outputs_per_sample=2, seed=1)
    assert fam.alphas.shape[1] == 3 and len(fam.alphas) >= 6
    r = fam.ranges()
    assert set(r) == {"alpha_1", "alpha_2", "alpha_3"}
    # alpha_1 / alpha_3 is the force rate per volt: same order as the thesis's (4.46)
    ratio = fam.alphas[:, 0] / fam.alphas[:, 2]
    thesis = THESIS_RANGES["force"]
    assert thesis["alpha_1"][0] / thesis["alpha_3"][1] / 10 < ratio.min()
    assert ratio.max() < thesis["alpha_1"][1] / thesis["alpha_3"][0] * 10
    assert np.all(fam.fit_percent > 95.0)       # the thesis's model: no dead-band
    # the valve pole dominates alpha_3, as in the thesis (1/tau over tau = 20-40 ms)
    assert 15.0 < r["alpha_3"][0] and r["alpha_3"][1] < 55.0
    for tf in fam.transfer_functions:
        assert tf.is_strictly_proper


def test_family_is_deterministic():
    a = model_based_family("position", samples=2, outputs_per_sample=2, seed=3)
    b = model_based_family("position", samples=2, outputs_per_sample=2, seed=3)
    assert np.array_equal(a.alphas, b.alphas)


def test_cli_equivalent_json(tmp_path, capsys):
    assert main(["equivalent", "force", "--samples", "2", "--outputs", "2", "--json",
                 "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["ranges"]) == {"alpha_1", "alpha_2", "alpha_3"}
    assert out["pairs"] >= 3 and out["worst_fit_percent"] > 0
    assert (tmp_path / "force_family.json").exists()
    assert main(["equivalent", "force", "--samples", "0"]) == 2
    assert main(["equivalent", "position", "--method", "experiment"]) == 2


@pytest.mark.parametrize("kind", ["bogus"])
def test_unknown_family(kind):
    from hydroqft.errors import HydroqftError

    with pytest.raises(HydroqftError, match="unknown family"):
        model_based_family(kind)
