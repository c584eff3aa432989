"""``studies.families``: the families a design for a user's rig is made over: the rig's
own plants (not the design file's thesis-rig family), with the contact certificate's
linearized members among them, so that the loop designed is the loop certified."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.contact.certificate.rig_family import rig_family
from hydroqft.params.uncertainty import UncertaintyBox
from hydroqft.qft.design_file import load_design
from hydroqft.sim.scenario import load_scenario
from hydroqft.studies.families import (
    CONTACT_SCENARIO,
    design_families,
    problem_over,
    spread_members,
)

RIG = ActuatorParameters.default().with_overrides(m_a=25.0, A_i=0.002, A_o=0.0011,
                                                  V_i0=3e-4, V_o0=2e-4, f_samp=500.0)
BOX = UncertaintyBox({"k_e": (70e3, 40e3, 150e3), "p_s": (6.9e6, 6e6, 8e6)}, name="test")


def _coeffs(tf):
    return (tuple(np.round(np.asarray(tf.num_coeffs, float), 12)),
            tuple(np.round(np.asarray(tf.den_coeffs, float), 12)))


@pytest.fixture(scope="module")
def force_families():
    return design_families("force", RIG, BOX, samples=2, outputs=1, seed=0)


def test_linearized_members_are_the_certificates(force_families):
    lin = force_families["force-linearized"]
    cert = rig_family(load_scenario(CONTACT_SCENARIO, base=RIG), RIG, box=BOX,
                      box_method="vertices").force
    assert [_coeffs(p) for p in lin.transfer_functions] == [_coeffs(m.plant) for m in cert]
    # 4 vertices x the scenario's force set-points, each a distinct plant
    sc = load_scenario(CONTACT_SCENARIO, base=RIG)
    n_set = len({float(s.force) for _, st in sc.runs for s in st.schedule
                 if s.force is not None and np.isfinite(s.force)}) or 1
    assert len(lin.transfer_functions) == 4 * n_set
    # the box's k_e ends, not the scenario's own 35 kN/m
    ks = [m.parameters["k_e"] for m in cert]
    assert sorted(set(ks)) == [40e3, 150e3]


def test_model_family_is_the_rigs(force_families):
    fam = force_families["force"]
    assert len(fam.transfer_functions) == 2 * 1
    for row in fam.conditions:     # the parameter sets drawn lie in the box, on this rig
        assert 40e3 <= row["k_e"] <= 150e3 and 6e6 <= row["p_s"] <= 8e6


def test_problem_over_puts_the_files_specs_over_the_rigs_plants(force_families):
    base = load_design("force_nonlinear", rig=RIG)
    d = problem_over(base, "force", force_families, linearized=True)
    plain = problem_over(base, "force", force_families)
    n_lin = len(force_families["force-linearized"].transfer_functions)
    expect = [*force_families["force"].transfer_functions,
              *(force_families["force-experiment"].transfer_functions
                if "force-experiment" in force_families else ()),
              *force_families["force-linearized"].transfer_functions]
    dist = spread_members(force_families["force-disturbance"])
    # every plant paired with every disturbance plant (the spread members of the
    # disturbance family), the plants in order
    assert len(d.family) == len(expect) * len(dist)
    assert len(plain.family) == (len(expect) - n_lin) * len(dist)   # by default left out
    assert [_coeffs(p) for p in d.family.transfer_functions[::len(dist)]] == \
        [_coeffs(p) for p in expect]
    assert [_coeffs(p) for p in d.disturbance_tfs] == [_coeffs(p) for p in dist]
    assert d.sample_rate == base.sample_rate == 500.0
    assert d.thesis_G == base.thesis_G and d.tracking == base.tracking


def test_spread_members_brute_force():
    class Fam:
        alphas = np.array([[1.0, 5.0], [3.0, 2.0], [2.0, 9.0], [0.5, 4.0]])
        transfer_functions = ["a", "b", "c", "d"]
    # extremes of column 0 (rows 3, 1) then of column 1 (rows 1 again, 2)
    assert spread_members(Fam()) == ["d", "b", "c"]
    assert spread_members(Fam(), n=2) == ["d", "b"]


def test_reprs_are_short(force_families):
    from hydroqft.studies.commission import CommissionResult, Stage

    lin = force_families["force-linearized"]
    assert repr(lin) == f"LinearizedFamily('force-linearized', {len(lin.transfer_functions)} " \
                        "plants)"
    big = CommissionResult("out", [Stage("designs", "ok", 1.0, "x" * 5000, {"a": "y" * 5000})],
                           ["f"] * 3)
    assert repr(big) == "CommissionResult(ok: designs ok; 3 files in out)"
