"""The tuned controller, one sample at a time.

:class:`Controller` runs the three axis controllers of a parameter vector
under a config the way the simulator does, without the plant: close the
loop around your own plant model, a hardware-in-the-loop rig or a recorded
experiment. Replaying a simulated run's references and measured positions
gives its voltages to the bit (the core's own step, not a re-implementation);
the exported C controller (:func:`gantry_rs.export_controller`) does the
same on a machine.
"""

from __future__ import annotations

import numbers
import os
from typing import Any, Dict, Mapping, Optional, Tuple, Union

import numpy as np

from . import _core
from .config import SimConfig
from .export import controller_inputs
from .results import ParamsLike
from .runs import TuningRun

__all__ = ["Controller"]

#: The trace columns :meth:`Controller.run` reads from a table.
INPUTS = ("rx", "ry", "x", "ym", "ys")


class Controller:
    """The controllers of ``params`` under ``config``, with their state.

    Parameters
    ----------
    params : Params, a parameter vector (as :func:`gantry_rs.simulate` takes),
        or a finished :class:`TuningRun` (its best under its own config;
        ``config`` must then be None).
    config : SimConfig, a dict of fields, or None for the defaults. The
        controllers depend on the sample time, the fractional operators'
        realisation, the fuzzy inference, the sync architecture and ``kc``,
        the scales, the saturation and the anti-windup.

    Each :meth:`step` takes the references ``rx, ry`` and the *measured*
    positions ``x, ym, ys`` (um) of one sample and returns the saturated
    voltages ``(ux, uym, uys)`` (V) to apply until the next sample
    (``config.ts`` later). :attr:`tripped` is the first sample at which the
    simulator's divergence rule held (an error beyond ``abort_error``, a NaN,
    a voltage that is not finite): the simulator stops there, and a real loop
    should switch its drives off. A NaN input passes through to the voltages
    (as in the simulator and the exported C, so that the rule sees it) and
    stays in the controllers' state until :meth:`reset`. Example::

        c = gantry_rs.Controller(p, cfg)
        for k in range(n):
            u = c.step(rx[k], ry[k], *read_encoders())
            if c.tripped is not None:
                drives_off()
                break
            write_drives(u)

    ``copy.copy(c)`` is a controller with its own state, as it is now.
    """

    def __init__(
        self,
        params: Union[ParamsLike, TuningRun],
        config: Union[SimConfig, Mapping[str, Any], None] = None,
    ) -> None:
        if isinstance(params, (str, bytes, os.PathLike)):
            raise TypeError(
                f"params: a Params or a vector of numbers (or g.load_run(path) for a run "
                f"directory), got {str(params)[:60]!r}"
            )
        cfg, vector = controller_inputs(params, config)
        self.config: SimConfig = cfg
        self._s = _core.Stream(vector, cfg._sim)  # type: ignore[attr-defined]

    def step(
        self, rx: float, ry: float, x: float, ym: float, ys: float
    ) -> Tuple[float, float, float]:
        """One sample: the voltages ``(ux, uym, uys)``."""
        ux, uym, uys, _ = self._s.step(
            _number(rx, "rx"),
            _number(ry, "ry"),
            _number(x, "x"),
            _number(ym, "ym"),
            _number(ys, "ys"),
        )
        return ux, uym, uys

    def run(self, *columns: Any) -> np.ndarray:
        """Step through many samples: ``run(rx, ry, x, ym, ys)`` with five
        arrays of equal length, or ``run(table)`` with a table (a polars or
        pandas DataFrame, or a mapping) holding those columns (a
        :attr:`SimResult.trace`). Returns an ``(n, 3)`` array of voltages;
        the state carries on from the last sample, as :meth:`step` does."""
        if len(columns) == 1:
            table = columns[0]
            if isinstance(table, (str, bytes, os.PathLike, np.ndarray)):
                raise TypeError(
                    "run: takes rx, ry, x, ym, ys or one table with those columns (a polars or "
                    f"pandas DataFrame or a mapping), got {type(table).__name__}"
                )
            arrays = []
            for c in INPUTS:
                try:
                    col = table[c]
                except Exception:  # each table library raises its own
                    have = list(getattr(table, "columns", None) or getattr(table, "keys", list)())
                    raise _core.ParamsError(
                        f"run: the table has no column {c!r} (it needs {', '.join(INPUTS)}; "
                        f"it has {', '.join(map(str, have))[:200]})"
                    ) from None
                arrays.append(_column(col, c))
        elif len(columns) == 5:
            arrays = [_column(c, name) for c, name in zip(columns, INPUTS)]
        else:
            raise TypeError(
                f"run: takes rx, ry, x, ym, ys or one table with those columns, got "
                f"{len(columns)} arguments"
            )
        arrays = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in arrays]
        u, _ = self._s.run(*arrays)
        return u

    def reset(self) -> None:
        """Back to the state every simulated run starts from."""
        self._s.reset()

    def __copy__(self) -> Controller:
        c = Controller.__new__(Controller)
        c.config, c._s = self.config, self._s.copy()
        return c

    def __deepcopy__(self, memo: Dict[int, Any]) -> Controller:
        return self.__copy__()

    @property
    def samples(self) -> int:
        """Samples stepped since the start or the last :meth:`reset`."""
        return int(self._s.samples)

    @property
    def tripped(self) -> Optional[int]:
        """The first sample (0-based, since the last reset) at which the
        divergence rule held, or None."""
        t = self._s.tripped
        return None if t is None else int(t)

    @property
    def ts(self) -> float:
        """The sample time (s) the controllers are discretised for."""
        return float(self.config.ts)

    @property
    def u_max(self) -> float:
        """The voltage the outputs are saturated to (V)."""
        return float(self.config.u_max)

    def __repr__(self) -> str:
        state = f"tripped at sample {self.tripped}" if self.tripped is not None else "running"
        return (
            f"Controller({self.config.controller}, sync={self.config.sync}, "
            f"ts={self.ts:g} s, {self.samples} samples, {state})"
        )


def _number(v: Any, field: str) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise TypeError(f"{field}: must be a real number, got {type(v).__name__} {str(v)[:40]}")
    try:
        return float(v)
    except OverflowError:
        raise _core.ParamsError(
            f"{field}: too large for a float, got an integer of {len(str(abs(int(v))))} digits"
        ) from None


def _column(v: Any, field: str) -> np.ndarray:
    """``v`` as a 1-D float array: numbers only (text, None, flags and
    complex values are refused, where numpy would convert them)."""
    a = np.asarray(v.to_numpy() if hasattr(v, "to_numpy") else v)
    if a.dtype.kind not in "iuf":
        raise _core.ParamsError(f"{field}: must be an array of real numbers, got {a.dtype} values")
    if a.ndim != 1:
        raise _core.ParamsError(f"{field}: must be one-dimensional, got shape {a.shape}")
    return a.astype(np.float64, copy=False)
