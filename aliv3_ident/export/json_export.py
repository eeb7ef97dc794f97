"""JSON export: params.yaml as JSON, valid against ``aliv3_ident/schema/params.schema.json``.

JSON has no comments, so the header (frame, units, noise convention, status of each value), the spin
convention with each rotor's yaw sign, and the tilt geometry and servo as the exporters use them
(``vehicle.tilt`` of params.yaml, else the simulator's defaults, each value with its status) go into
``provenance.export``, the one free-form object the schema allows.
"""

from __future__ import annotations

import copy
import json

from aliv3_ident.export.model import Model, header_lines



def file_name(m: Model) -> str:
    """``<campaign stem>.json``.

    Parameters
    ----------
    m : Model
        The model (its ``stem``).
    """
    return f"{m.stem}.json"


def export_json(params: dict, m: Model) -> dict[str, str]:
    """``{'<stem>.json': text}``: ``params`` unchanged plus ``provenance.export``.

    Parameters
    ----------
    params : dict
        The parsed params.yaml.
    m : Model
        The model built from it (header, status table).
    """
    d = copy.deepcopy(params)
    prov = d.setdefault("provenance", {})
    if not isinstance(prov, dict):
        prov = d["provenance"] = {"original": prov}
    prov["export"] = {
        "format": "aliv3-ident params (JSON)",
        "schema": "aliv3_ident/schema/params.schema.json",
        "params_sha256": m.params_sha256,
        "header": header_lines(m, "JSON", f"as params.yaml: inertial NED; body FRD, {m.axes_text(False)}, z down."),
        "status": m.status_table(),
        "spin": {"convention": "sense of rotation seen from above; reaction torque about body z (down) = "
                               "yaw_sign*K_Q*w^2, yaw_sign +1 for ccw, -1 for cw (sim.plant.params.spin_yaw_sign)",
                 "yaw_sign": {r.id: r.yaw_sign for r in m.rotors}},
        "tilt": None if m.tilt is None else m.tilt.summary(),
    }
    return {file_name(m): json.dumps(d, indent=2, ensure_ascii=False, default=_default) + "\n"}


def _default(o):
    try:
        import numpy as np
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")
