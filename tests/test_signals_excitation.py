"""Excitation profiles for identification (issue 24, item 4): PRBS and chirp, checked
against their definitions (a maximum-length register's period and balance, its taps'
polynomial primitive over GF(2), the sweep's instantaneous frequency) and through a
scenario file."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft.errors import ScenarioError
from hydroqft.signals import _PRBS_TAPS, Profile


def _factors(n: int) -> set[int]:
    out, d = set(), 2
    while d * d <= n:
        while n % d == 0:
            out.add(d)
            n //= d
        d += 1
    return out | ({n} if n > 1 else set())


def _mulmod(a: int, b: int, poly: int, deg: int) -> int:
    """a * b modulo poly over GF(2) (bit k is the coefficient of x^k)."""
    out = 0
    while b:
        if b & 1:
            out ^= a
        b >>= 1
        a <<= 1
        if a >> deg & 1:
            a ^= poly
    return out


def _x_power(e: int, poly: int, deg: int) -> int:
    result, base = 1, 0b10
    while e:
        if e & 1:
            result = _mulmod(result, base, poly, deg)
        base = _mulmod(base, base, poly, deg)
        e >>= 1
    return result


@pytest.mark.parametrize("order", sorted(_PRBS_TAPS))
def test_every_registers_polynomial_is_primitive(order):
    """x has order 2^n - 1 modulo x^n + sum x^(n - tap) + 1 (the register's
    characteristic polynomial): the sequence has the maximal period."""
    poly = 1 << order | 1
    for tap in _PRBS_TAPS[order][1:]:
        poly |= 1 << (order - tap)
    period = 2 ** order - 1
    assert _x_power(period, poly, order) == 1
    assert all(_x_power(period // q, poly, order) != 1 for q in _factors(period))


@pytest.mark.parametrize("order", [2, 3, 5, 7, 10])
def test_prbs_repeats_after_its_full_period_with_one_more_high_bit(order):
    period = 2 ** order - 1
    prof = Profile.prbs(-1.0, 1.0, 0.01, 2 * period * 0.01, order=order, seed=1)
    bits = prof(0.01 * np.arange(2 * period) + 0.005)
    assert np.array_equal(bits[:period], bits[period:])
    first = bits[:period]
    assert all(not np.array_equal(first, np.roll(first, s)) for s in range(1, period))
    assert np.sum(first > 0) == 2 ** (order - 1) and np.sum(first < 0) == period // 2
    assert set(np.unique(bits)) == {-1.0, 1.0}


def test_prbs_switches_on_its_bits_and_picks_its_order():
    prof = Profile.prbs(0.5, 2.5, 0.05, 3.0)            # 60 bits: order 6 (63) is least
    edges = prof.times[1::2]
    assert np.allclose(edges / 0.05, np.round(edges / 0.05), atol=1e-9)
    assert np.array_equal(prof(0.05 * np.arange(60) + 0.01),
                          Profile.prbs(0.5, 2.5, 0.05, 3.0, order=6)(
                              0.05 * np.arange(60) + 0.01))
    other = Profile.prbs(0.5, 2.5, 0.05, 3.0, order=6, seed=5)
    assert not np.array_equal(other.values, prof.values)
    for kw, msg in ((dict(order=21), "order 21 is not supported"),
                    (dict(order=4, seed=16), "seed 16 is not a nonzero state"),
                    (dict(seed=0), "seed 0")):
        with pytest.raises(ScenarioError, match=msg):
            Profile.prbs(0.0, 1.0, 0.05, 3.0, **kw)


@pytest.mark.parametrize("logarithmic", [True, False])
def test_chirp_instantaneous_frequency(logarithmic):
    f0, f1, dur = 0.5, 20.0, 8.0
    prof = Profile.chirp(0.2, 1.5, f0, f1, dur, logarithmic=logarithmic)
    assert prof(0.0) == pytest.approx(0.2) and np.max(prof.values) <= 1.7 + 1e-12
    # zero crossings upward: their spacing is the period at that time
    v = prof.values - 0.2
    t = prof.times
    up = np.flatnonzero((v[:-1] < 0) & (v[1:] >= 0))
    tc = t[up] - v[up] * (t[up + 1] - t[up]) / (v[up + 1] - v[up])
    mid, f_meas = 0.5 * (tc[1:] + tc[:-1]), 1.0 / np.diff(tc)
    want = (f0 * (f1 / f0) ** (mid / dur) if logarithmic
            else f0 + (f1 - f0) * mid / dur)
    assert np.allclose(f_meas, want, rtol=0.02)
    with pytest.raises(ScenarioError, match="0 < f0 < f1"):
        Profile.chirp(0.0, 1.0, 5.0, 1.0, 2.0)


def test_a_scenario_file_drives_the_valve_with_a_prbs_and_a_chirp(tmp_path):
    from hydroqft.sim.scenario import load_scenario

    for kind, table in (("prbs", 'kind = "prbs"\nlow = "-2 V"\nhigh = "2 V"\n'
                                 'bit_time = "50 ms"\nseed = 3\n'),
                        ("chirp", 'kind = "chirp"\namplitude = "1.5 V"\nf0 = "0.5 Hz"\n'
                                  'f1 = "10 Hz"\n')):
        path = tmp_path / f"{kind}.toml"
        path.write_text(f'name = "{kind}"\nduration = "2 s"\ncontrol = "open_loop"\n'
                        f'[voltage]\n{table}')
        setup = load_scenario(path).runs[0][1]
        want = (Profile.prbs(-2.0, 2.0, 0.05, 2.0, seed=3) if kind == "prbs"
                else Profile.chirp(0.0, 1.5, 0.5, 10.0, 2.0))
        t = np.linspace(0.0, 2.0, 401)
        assert np.array_equal(setup.voltage(t), want(t))
