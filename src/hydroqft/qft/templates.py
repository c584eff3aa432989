"""Plant families and their frequency-response templates (QFT step 1).

A :class:`PlantFamily` is a finite set of plants ``P_k`` plus a nominal
plant ``P_0``.  It is built from

* a parametric function ``make_tf(**params) -> TransferFunction`` and an
  uncertainty box (:class:`~hydroqft.params.uncertainty.UncertaintyBox` or
  ``{name: (low, high)}``) sampled with the box's samplers: grid, vertices,
  edges, random, Sobol' or Latin hypercube (:meth:`PlantFamily.from_box`);
* a list of transfer functions (:meth:`PlantFamily.from_transfer_functions`);
* measured frequency-response data (:meth:`PlantFamily.from_frequency_data`).

``templates(omega)`` returns ``P_k(j omega)`` as an ``(n_freq, n_plants)``
complex array.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from hydroqft._display import html_table, short_repr
from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.params.uncertainty import METHODS, UncertaintyBox, as_box

__all__ = ["PlantFamily", "as_omega"]


def as_omega(omega) -> np.ndarray:
    """A validated frequency grid.

    Parameters
    ----------
    omega : array_like, rad/s
        Frequencies (a scalar or a 1-D array), finite and > 0.

    Returns
    -------
    numpy.ndarray, rad/s
        ``omega`` as a 1-D float array.
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if w.ndim != 1 or w.size == 0:
        raise HydroqftError("omega must be a non-empty 1-D array of frequencies in rad/s")
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise HydroqftError("omega must be finite and > 0 rad/s; drop zero/NaN frequencies")
    return w


def _phase_db_steps(resp: np.ndarray, axis: int) -> tuple[float, float]:
    """Largest phase (deg) and magnitude (dB) step between neighbours along ``axis``."""
    if resp.shape[axis] < 2:
        return 0.0, 0.0
    a = np.take(resp, np.arange(resp.shape[axis] - 1), axis=axis)
    b = np.take(resp, np.arange(1, resp.shape[axis]), axis=axis)
    ratio = b / a
    return float(np.max(np.abs(np.angle(ratio, deg=True)))), float(
        np.max(np.abs(20.0 * np.log10(np.abs(ratio))))
    )


def _not_a_plant(k, tf):
    raise HydroqftError(f"plant {k} is a {type(tf).__name__}, not a transfer function")


class PlantFamily:
    """Finite plant set ``{P_k}`` with a nominal plant ``P_0``.

    Use the ``from_*`` constructors.  ``nominal`` is an index into the family,
    or (for transfer-function families) a :class:`TransferFunction`, or (for
    parametric families) a parameter dict; it defaults to plant 0 (for a box:
    the box's nominal point, the centre of a box given as ranges).

    Parameters
    ----------
    tfs : sequence of TransferFunction, optional
        The plants as transfer functions (keyword only, as all arguments).
    data_omega : numpy.ndarray, rad/s, optional
        Frequencies of measured data (with ``data_resp``).
    data_resp : numpy.ndarray, complex, optional
        ``(n_plants, n_freq)`` measured ``P_k(j omega)`` at ``data_omega``.
    params : list of dict, optional
        The parameter point of each plant (``{name: value}``, SI units).
    nominal : int or TransferFunction
        Index of the nominal plant, or (for a transfer-function family) the
        nominal plant itself.
    refinement : dict, optional
        Report of the template refinement (see :meth:`from_box`).
    """

    def __init__(self, *, tfs=None, data_omega=None, data_resp=None, params=None,
                 nominal=0, refinement=None):
        from hydroqft.lti.transfer import as_transfer_function, is_control_system

        if tfs is not None:
            tfs = [as_transfer_function(t, f"plant {k}") for k, t in enumerate(tfs)]
        if is_control_system(nominal):
            nominal = as_transfer_function(nominal, "nominal")
        self._tfs = tfs
        self._data_omega = data_omega
        self._data_resp = data_resp
        self.params = params
        self.refinement = refinement
        self._grid: tuple | None = None     # (make_tf, box, counts) of a grid-sampled box
        n = len(tfs) if tfs is not None else (0 if data_resp is None else data_resp.shape[0])
        if n == 0:
            raise HydroqftError("plant family is empty; give at least one plant")
        self._n = n
        self.nominal_index: int | None = None
        self._nominal_tf: TransferFunction | None = None
        if isinstance(nominal, TransferFunction):
            if tfs is None:
                raise HydroqftError("a TransferFunction nominal needs a TF family; pass an index")
            self._nominal_tf = nominal
        else:
            if isinstance(nominal, bool) or int(nominal) != nominal:
                raise HydroqftError(f"nominal must be a plant index or a TransferFunction, "
                                    f"got {nominal!r}")
            idx = int(nominal)
            if not -n <= idx < n:
                raise HydroqftError(f"nominal index {idx} out of range for {n} plants")
            self.nominal_index = idx % n

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_transfer_functions(cls, tfs: Sequence[TransferFunction], nominal=0):
        """Family of the given plants.

        Parameters
        ----------
        tfs : sequence of TransferFunction
            The plants (hydroqft or python-control transfer functions), e.g. in m/V.
        nominal : int or TransferFunction
            Index of the nominal plant ``P_0`` in ``tfs``, or a transfer function.

        Returns
        -------
        PlantFamily
            The family, in the order of ``tfs``.
        """
        from hydroqft.lti.transfer import as_transfer_function, is_control_system

        tfs = [as_transfer_function(tf, f"plant {k}") if not isinstance(tf, (int, float))
               else _not_a_plant(k, tf) for k, tf in enumerate(list(tfs))]
        if is_control_system(nominal):
            nominal = as_transfer_function(nominal, "nominal")
        return cls(tfs=tfs, nominal=nominal)

    @classmethod
    def from_frequency_data(cls, omega, responses, nominal=0):
        """Family of measured frequency responses.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies of the data (finite, > 0).
        responses : array_like, complex
            ``(n_plants, n_freq)``: one array per plant, each aligned with
            ``omega`` (a 1-D array is one plant); finite and non-zero.
        nominal : int
            Index of the nominal plant.

        Returns
        -------
        PlantFamily
            A family evaluable only at the frequencies of ``omega``.
        """
        w = as_omega(omega)
        resp = np.asarray(responses, dtype=complex)
        if resp.ndim == 1:
            resp = resp[None, :]
        if resp.size == 0 or resp.shape[0] == 0:
            raise HydroqftError("plant family is empty; give at least one response array")
        if resp.ndim != 2 or resp.shape[1] != w.size:
            raise HydroqftError(f"responses must be (n_plants, {w.size}) to match omega, "
                                f"got shape {resp.shape}")
        if not np.all(np.isfinite(resp)):
            raise HydroqftError("frequency-response data contain NaN/inf; remove those points")
        if np.any(resp == 0):
            raise HydroqftError("frequency-response data contain zeros; QFT templates need "
                                "P(jw) != 0")
        return cls(data_omega=w, data_resp=resp, nominal=nominal)

    @classmethod
    def from_box(cls, make_tf: Callable[..., TransferFunction],
                 box: UncertaintyBox | Mapping[str, Any] | str, sampling: str = "grid",
                 n: int | Sequence[int] = 5, seed=None, nominal=None, refine_omega=None,
                 max_deg: float = 5.0, max_db: float = 1.0, max_per_axis: int = 65,
                 max_plants: int = 20000):
        """Sample ``box`` and build the family of ``make_tf(**point)``.

        Parameters
        ----------
        make_tf : callable
            ``make_tf(**point) -> TransferFunction`` (or a python-control system).
        box : UncertaintyBox, mapping of str to (low, high), or box name
            The parameters of ``make_tf`` that vary (see
            :func:`hydroqft.params.uncertainty.as_box`).
        sampling : str
            A method of :meth:`UncertaintyBox.sample`: ``grid`` (``n`` per axis, an int
            or one per parameter; the nominal where a count is 1), ``vertices``,
            ``edges`` (``n`` per edge), ``random``, ``sobol`` or ``lhs`` (``n`` points).
        n : int or sequence of int
            Point count, see ``sampling``.
        seed : int, numpy.random.Generator or None
            Seed of the random methods.
        nominal : mapping or int, optional
            A parameter dict or a plant index (default: the box's nominal point, the
            centre of a box given as ranges).
        refine_omega : array_like, rad/s, optional
            With ``grid`` sampling, raise the per-axis density (``n -> 2n-1``, keeping old
            points) until neighbouring template points along every axis differ by at most
            ``max_deg`` degrees and ``max_db`` dB at every frequency of ``refine_omega``,
            or until ``max_per_axis`` / ``max_plants`` is reached; ``family.refinement``
            then reports the counts and the steps achieved.
        max_deg : float, deg
        max_db : float, dB
        max_per_axis, max_plants : int

        Returns
        -------
        PlantFamily
            ``family.params`` lists the sampled points (``{name: value}``).
        """
        ubox = as_box(box, name="template")
        refinement = None
        if refine_omega is not None:
            if sampling != "grid":
                raise HydroqftError("refine_omega works with sampling='grid' only")
            n, refinement = cls._refine(make_tf, ubox, n, as_omega(refine_omega),
                                        max_deg, max_db, max_per_axis, max_plants)
        if sampling not in METHODS:
            raise HydroqftError(f"unknown sampling {sampling!r}; use one of "
                                f"{', '.join(METHODS)}")
        pts = ubox.sample(sampling, n, seed)
        tfs = [make_tf(**p) for p in pts]
        if nominal is None:
            nominal = ubox.nominal()
        if isinstance(nominal, Mapping):
            nominal = make_tf(**nominal)
        fam = cls.from_transfer_functions(tfs, nominal=nominal)
        fam.params = pts.mappings()
        fam.refinement = refinement
        if sampling == "grid":
            fam._grid = (make_tf, ubox, list(n) if np.ndim(n) > 0 else [int(n)] * len(ubox))
        return fam

    @property
    def grid_counts(self) -> dict | None:
        """Points per axis of a grid-sampled box (``None``: not one, e.g. a list of TFs)."""
        if self._grid is None:
            return None
        return dict(zip(self._grid[1].symbols, self._grid[2], strict=True))

    def refined(self) -> PlantFamily | None:
        """The same box on a grid twice as dense per axis (``n -> 2n - 1``, the old points
        kept, the nominal fixed); ``None`` for a family that is not a grid over a box.

        Returns
        -------
        PlantFamily or None
            The denser family (its own :meth:`refined` refines it further).
        """
        if self._grid is None:
            return None
        make_tf, ubox, ns = self._grid
        new = [2 * k - 1 if k > 1 else k for k in ns]
        return PlantFamily.from_box(make_tf, ubox, sampling="grid", n=new,
                                    nominal=self.nominal_plant)

    def coarsened(self) -> PlantFamily | None:
        """The same box on about half the points per axis (``n -> (n + 2) // 2`` for
        ``n > 2``, whose :meth:`refined` has about ``n`` again; the nominal fixed);
        ``None`` for a family that is not a grid over a box, or no coarser one.

        Returns
        -------
        PlantFamily or None
        """
        if self._grid is None:
            return None
        make_tf, ubox, ns = self._grid
        new = [(k + 2) // 2 if k > 2 else k for k in ns]
        if new == list(ns):
            return None
        return PlantFamily.from_box(make_tf, ubox, sampling="grid", n=new,
                                    nominal=self.nominal_plant)

    def mapped(self, fn: Callable[[TransferFunction], TransferFunction],
               nominal: TransferFunction | None = None) -> PlantFamily:
        """The family of ``fn(P)`` for each member ``P``; a grid over a box stays one (its
        :meth:`refined` maps the denser members too), so a transformed template, such as
        the w-plane equivalents of a sampled loop's members, can still be refined.

        Parameters
        ----------
        fn : callable
            ``fn(P) -> TransferFunction``.
        nominal : TransferFunction, optional
            The new nominal plant (default ``fn`` of this family's nominal).

        Returns
        -------
        PlantFamily
        """
        tfs = self.transfer_functions
        if tfs is None:
            raise HydroqftError("mapped() needs a family of transfer functions, not "
                                "frequency-response data")
        nominal = fn(self.nominal_plant) if nominal is None else nominal
        if self._grid is not None:
            make_tf, ubox, ns = self._grid
            return PlantFamily.from_box(lambda **p: fn(make_tf(**p)), ubox, sampling="grid",
                                        n=ns, nominal=nominal)
        return PlantFamily.from_transfer_functions([fn(P) for P in tfs], nominal=nominal)

    @staticmethod
    def _refine(make_tf, box: UncertaintyBox, n, omega, max_deg, max_db, max_per_axis,
                max_plants):
        ns = list(n) if np.ndim(n) > 0 else [n] * len(box)
        while True:
            axes = box.grid_axes(ns)
            pts = box.grid(ns)
            resp = np.array([make_tf(**p).freqresp(omega) for p in pts])
            shape = [a.size for a in axes]
            resp = resp.reshape(*shape, omega.size)
            steps = [_phase_db_steps(resp, i) for i in range(len(ns))]
            grow = False
            new = list(ns)
            for i, (dp, dm) in enumerate(steps):
                if (dp > max_deg or dm > max_db) and shape[i] > 1 and ns[i] < max_per_axis:
                    new[i] = min(2 * ns[i] - 1, max_per_axis)
                    grow = True
            if not grow or int(np.prod(new)) > max_plants:
                rep = {"n_per_axis": dict(zip(box.symbols, ns, strict=True)),
                       "max_step_deg": max(s[0] for s in steps),
                       "max_step_db": max(s[1] for s in steps),
                       "converged": all(s[0] <= max_deg and s[1] <= max_db for s in steps)}
                return ns, rep
            ns = new

    # ---------------------------------------------------------------- display
    def __repr__(self) -> str:
        kind = ("measured frequency data" if self._tfs is None else "transfer functions")
        items: list[tuple[str, Any]] = [("nominal", "P0 given apart" if self.nominal_index
                                         is None else f"plant {self.nominal_index}")]
        if self.grid_counts:
            items.append(("grid", " x ".join(f"{k} {v}" for k, v in self.grid_counts.items())))
        if self.nominal_plant is not None:
            items.append(("P0", self.nominal_plant))
        return short_repr(type(self).__name__, f"{self._n} plants, {kind}", items)

    def _repr_html_(self) -> str:
        return html_table(self)

    def to_pandas(self):
        """One row per plant.

        Returns
        -------
        pandas.DataFrame
            ``nominal`` (bool), then the plant's parameter point (one column per
            parameter, SI) when the family was sampled from a box, else
            ``transfer_function`` (its text; ``None`` for measured data).
        """
        import pandas as pd

        df = pd.DataFrame({"nominal": [k == self.nominal_index for k in range(self._n)]})
        if self.params:
            return pd.concat([df, pd.DataFrame(list(self.params))], axis=1)
        df["transfer_function"] = (None if self._tfs is None
                                   else [str(tf) for tf in self._tfs])
        return df

    def plot(self, ax=None, *, omega=None):
        """Bode plot of every member, via :func:`hydroqft.plotting.ident.plot_family_bode`.

        Parameters
        ----------
        ax : (matplotlib.axes.Axes, matplotlib.axes.Axes), optional
            Magnitude and phase axes to draw into (default: a new figure).
        omega : array_like, rad/s, optional
            Frequencies (default: 300 from 0.01 to 1000 rad/s; the data's own for
            measured data).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from hydroqft.plotting.ident import plot_family_bode

        if omega is None:
            omega = np.logspace(-2, 3, 300) if self._tfs is not None else self._data_omega
        w = as_omega(omega)
        return plot_family_bode(w, self.templates(w).T, "plant family", ax=ax)

    # ---------------------------------------------------------------- evaluation
    def __len__(self) -> int:
        return self._n

    def _eval(self, omega: np.ndarray) -> np.ndarray:
        if self._tfs is not None:
            out = np.empty((omega.size, self._n), dtype=complex)
            for k, tf in enumerate(self._tfs):
                out[:, k] = tf.freqresp(omega)
            return out
        if omega.shape == self._data_omega.shape and np.array_equal(omega, self._data_omega):
            return self._data_resp.T.copy()         # at the data's own frequencies
        idx = []
        for w in omega:
            hit = np.flatnonzero(np.isclose(self._data_omega, w, rtol=1e-9, atol=0.0))
            if hit.size == 0:
                raise HydroqftError(f"frequency {w:g} rad/s is not in the measured data; "
                                    "use the data's frequencies")
            idx.append(hit[0])
        return self._data_resp[:, idx].T.copy()

    @property
    def transfer_functions(self) -> list[TransferFunction] | None:
        """The plants as transfer functions (``None`` for a measured-frequency-data family)."""
        return None if self._tfs is None else list(self._tfs)

    @property
    def nominal_plant(self) -> TransferFunction | None:
        """The nominal plant ``P_0`` as a transfer function (``None`` for measured data)."""
        if self._nominal_tf is not None:
            return self._nominal_tf
        return None if self._tfs is None else self._tfs[self.nominal_index]

    def templates(self, omega) -> np.ndarray:
        """The templates ``P_k(j omega)``.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies (for measured data: frequencies of the data).

        Returns
        -------
        numpy.ndarray, complex
            ``(n_freq, n_plants)`` responses, in the plants' unit (e.g. m/V).
        """
        w = as_omega(omega)
        out = self._eval(w)
        if not np.all(np.isfinite(out)) or np.any(out == 0):
            raise HydroqftError("a plant response is zero, infinite or NaN at a design "
                                "frequency (pole/zero on the jw axis?); move that frequency")
        return out

    def nominal_response(self, omega) -> np.ndarray:
        """The nominal response ``P_0(j omega)``.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies (for measured data: frequencies of the data).

        Returns
        -------
        numpy.ndarray, complex
            ``(n_freq,)`` responses, in the plants' unit (e.g. m/V).
        """
        w = as_omega(omega)
        if self._nominal_tf is not None:
            out = self._nominal_tf.freqresp(w)
        else:
            out = self._eval(w)[:, self.nominal_index]
        if not np.all(np.isfinite(out)) or np.any(out == 0):
            raise HydroqftError("nominal plant response is zero, infinite or NaN at a design "
                                "frequency; choose another nominal or frequency")
        return out
