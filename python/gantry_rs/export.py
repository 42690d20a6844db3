"""The tuned controller for a real servo loop: C99 source and a JSON description.

:func:`export_controller` writes four files for one parameter vector under
one config: ``<name>.h`` and ``<name>.c``, a self-contained C99 controller
(one call per sample: measured positions in, three voltages out);
``<name>.json``, every coefficient of the same controller, for an
implementation in another language; and ``<name>_replay.c``, a program that
replays recorded samples through the C controller. The header's comment
block and the JSON's ``effort`` give the controller's control effort,
simulated on the paper's four contours; a controller that chatters (or
diverges) there is exported with a :class:`ChatterWarning`, or refused with
``strict=True``. The C and the JSON are
the simulator's controller exactly: compiled without floating-point
contraction (``-ffp-contract=off``) the C step returns the simulator's
voltages to the bit. docs/export.md describes the files and how to check
them on a recorded run.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Tuple, Union

from . import _core
from .config import SimConfig, resolve_config
from .contours import CONTOUR_NAMES, contour
from .results import ParamsLike, _params_vector
from .runs import TuningRun

__all__ = ["ControllerExport", "export_controller", "ChatterWarning"]


class ChatterWarning(UserWarning):
    """An exported controller chatters (or diverges) on the paper's
    contours: RMS du above ``CHATTER_DU_RMS`` V per sample on some axis, or
    some axis saturated at more than ``CHATTER_SATURATION`` of the samples."""


@dataclass(frozen=True)
class ControllerExport:
    """The files :func:`export_controller` wrote.

    Attributes
    ----------
    header, source : Path
        ``<name>.h`` and ``<name>.c``.
    replay : Path
        ``<name>_replay.c``: a program that replays recorded samples (CSV
        lines ``rx,ry,x,ym,ys`` on stdin) through the controller and prints
        ``ux,uym,uys,fault``, to check the controller on a machine's compiler.
    description : Path
        ``<name>.json``: format, version, sample time, sync architecture and
        ``kc``, divergence limit, fuzzy inference, the parameter vector by
        name, per axis the normalised gains and both fractional operators'
        coefficients in the form they run, the control effort on the
        paper's contours (``effort``) and the whole config.
    name : str
        The C symbols' prefix (``<name>_init``, ``<name>_step``).
    not_deployable : str or None
        Why the controller should not go to a drive (it chatters or diverges
        on some paper contour; the worst case), or None.
    """

    header: Path
    source: Path
    description: Path
    replay: Path
    name: str
    not_deployable: Optional[str] = None

    def coefficients(self) -> Dict[str, Any]:
        """The JSON description, parsed (floats exactly as the simulator's)."""
        out: Dict[str, Any] = json.loads(self.description.read_text())
        return out


def _write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole or not at all (a temporary file in the
    same directory, then a rename)."""
    _core.write_atomic(path, text.encode("utf-8"))


def controller_inputs(
    params: Union[ParamsLike, TuningRun],
    config: Union[SimConfig, Mapping[str, Any], None],
) -> Tuple[SimConfig, Any]:
    """The config and parameter vector a controller is built from: a
    finished :class:`TuningRun`'s best under its own config (``config`` must
    then be None), or ``params`` under ``config``."""
    if isinstance(params, TuningRun):
        if config is not None:
            raise TypeError("config: a TuningRun brings its own config; pass config=None")
        if params.best is None:
            raise _core.ParamsError(
                f"params: the run {params.path} has no best.json yet (resume it first)"
            )
        cfg = params.best_config or params.config
        return cfg, _params_vector(params.best, cfg)
    cfg = resolve_config(config)
    return cfg, _params_vector(params, cfg)


def export_controller(
    params: Union[ParamsLike, TuningRun],
    out_dir: Union[str, Path],
    config: Union[SimConfig, Mapping[str, Any], None] = None,
    name: Optional[str] = None,
    strict: bool = False,
) -> ControllerExport:
    """Write the controller of ``params`` under ``config`` as C99 and JSON.

    Parameters
    ----------
    params : Params, a parameter vector (as :func:`gantry_rs.simulate` takes:
        18 or 19 values, or a tuned vector with its nine log10 scales), or a
        finished :class:`TuningRun` (its best parameters under the config
        they were tuned with; ``config`` must then be None).
    out_dir : directory for the files (created if missing); files of the
        same name are replaced.
    config : SimConfig, a dict of fields, or None for the defaults. The
        controller depends on the sample time, the Oustaloup settings and
        realisation, the integral mode, the fuzzy inference, the sync
        architecture and ``kc``, the scales and the saturation.
    name : the C symbols' prefix and the files' stem; a C identifier.
        None: ``gantry_<law>`` (``gantry_fofpid``, ``gantry_pid``, ...).
    strict : refuse (raise :class:`ParamsError`, write nothing) a controller
        that chatters or diverges on the paper's contours; by default it is
        written with a :class:`ChatterWarning`.

    Returns
    -------
    ControllerExport

    Raises
    ------
    ConfigError
        ``name`` is not a C identifier, or the config is invalid.
    ParamsError
        The parameters do not fit the config's layout, or ``strict`` and the
        controller chatters.
    """
    if not isinstance(strict, bool):
        raise TypeError(f"strict: expected True or False, got {strict!r}")
    cfg, vector = controller_inputs(params, config)
    # The paper's contours as the package keeps them: the simulator keeps
    # their sampled references, shared with evaluate() and the next export.
    curves = [contour(n, cfg.contour_variant)._curve for n in CONTOUR_NAMES]
    *texts, why, name = _core.export_controller(vector, curves, cfg._sim, name)  # type: ignore[attr-defined]
    if why is not None:
        if strict:
            raise _core.ParamsError(f"params: strict export refuses a {why}; nothing written")
        warnings.warn(f"exporting a {why}", ChatterWarning, stacklevel=2)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = ControllerExport(
        header=out / f"{name}.h",
        source=out / f"{name}.c",
        description=out / f"{name}.json",
        replay=out / f"{name}_replay.c",
        name=name,
        not_deployable=why,
    )
    for path, text in zip((paths.header, paths.source, paths.description, paths.replay), texts):
        _write(path, text)
    return paths
