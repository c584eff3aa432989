"""A rig sweep over Table 4.1's box (the linear model's coefficients) is refused with a
line that says why and what to give instead."""

from __future__ import annotations

import pytest

from hydroqft.cli import main
from hydroqft.errors import HydroqftError
from hydroqft.sweep import sweep_box


def test_the_linear_models_box_is_not_a_rig_box(tmp_path, capsys):
    with pytest.raises(HydroqftError, match=r"^box 4\.1: unknown parameter 'K_s'.*Table "
                       r"4\.1's box holds the linear model's coefficients K_s, K_p and C, "
                       r"not rig parameters\); a rig sweep varies rig parameters: give 4\.2"):
        sweep_box("4.1")
    assert len(sweep_box("4.2")) > 0
    with pytest.raises(HydroqftError, match=r"^the box: unknown parameter 'zeta'"):
        sweep_box({"zeta": (0.1, 0.2)})
    assert main(["sweep", "fig4.20", "--box", "4.1", "--samples", "2",
                 "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "Table 4.1's box holds the linear model's coefficients" in err
    assert "Traceback" not in err and not (tmp_path / "s").exists()
