"""One LTI design per distinct problem, for the tests that compare a job with a direct call.

The loop shaper's rig-design job and :func:`~hydroqft.studies.rig_design.design_on_rig`
called directly each run :func:`hydroqft.qft.design.design` on their problem; a test that
checks the two agree pays the same (seconds-long, deterministic) design twice.
:func:`memo_design` replaces ``design`` for one test by a memo keyed on the *content*
of the problem (its family's and disturbance paths' responses, nominal, specs,
frequencies, structures, loop and search settings) and on every keyword, so two calls
share a result only when the design would see exactly the same input: a job that passed
another problem, rate, seed or margin still gets its own design, and the comparison
still fails.

:func:`small_position_file` writes a cheaper position problem for the tests whose property
is not the shipped design's (the CLI's report, the loop shaper's jobs).
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import pytest

_RESULTS: dict[str, Any] = {}


def _tf_bytes(tf: Any, w: np.ndarray) -> bytes:
    return b"" if tf is None else np.asarray(tf.freqresp(w)).tobytes()


def fingerprint(problem: Any, kwargs: dict) -> str:
    """A digest of everything :func:`hydroqft.qft.design.design` reads of ``problem``
    (a DesignProblem) and of its keywords."""
    d = problem
    w = np.unique(np.concatenate([d.omega, d.extra_omega, np.geomspace(1e-3, 1e3, 13)]))
    h = hashlib.sha256()
    for part in (d.name, d.sample_rate, d.delay, d.seed, d.maxiter, d.dense_ratio,
                 d.bounds_w_lo, repr(d.structure), d.prefilter_structure,
                 sorted((k, repr(v)) for k, v in kwargs.items())):
        h.update(repr(part).encode())
    h.update(d.omega.tobytes() + d.extra_omega.tobytes())
    h.update(np.asarray(d.family.templates(w)).tobytes())
    h.update(_tf_bytes(d.nominal, w) + _tf_bytes(d.G, w) + _tf_bytes(d.F, w))
    for tf in d.disturbance_tfs:
        h.update(_tf_bytes(tf, w))
    for s in d.specs:
        h.update(repr(s).encode())
        fam = getattr(s, "disturbance_plant", None)
        if fam is not None:
            h.update(np.asarray(fam.templates(w)).tobytes())
    return h.hexdigest()


def memo_design(mp: pytest.MonkeyPatch) -> None:
    """Replace :func:`hydroqft.qft.design.design` (looked up at call time by its callers,
    the rig-design loop among them) with the content-keyed memo for this test."""
    import importlib

    qd = importlib.import_module("hydroqft.qft.design")     # the package exports design()
    real = qd.design

    def design(problem, **kwargs):
        d = qd.as_design(problem)
        key = fingerprint(d, kwargs)
        if key not in _RESULTS:
            _RESULTS[key] = real(d, **kwargs)
        return _RESULTS[key]

    mp.setattr(qd, "design", design)


def small_position_file(folder) -> Any:
    """The shipped position file on the 2-point grid (32 plants with the disturbance
    paths), 7 design frequencies and 40 iterations, written to ``folder/position.toml``
    (the name, and so the output names, stay ``position``): a design that still meets
    every spec where the thesis pair fails three, made in a few seconds.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    import re
    from pathlib import Path

    from hydroqft.qft.design_file import DATA_DIR

    text = (DATA_DIR / "position.toml").read_text(encoding="utf-8")
    for old, new in (("n = 3\n", "n = 2\n"), ("maxiter = 120", "maxiter = 40")):
        assert old in text
        text = text.replace(old, new, 1)
    text = re.sub(r"^frequencies = .*$", "frequencies = [0.01, 0.1, 1, 5, 10, 30, 100]", text,
                  count=1, flags=re.M)
    text = re.sub(r"^extra_frequencies = .*$", "extra_frequencies = []", text, count=1,
                  flags=re.M)
    path = Path(folder) / "position.toml"
    path.write_text(text, encoding="utf-8")
    return path
