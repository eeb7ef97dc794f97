"""Reader for UIUC Propeller Data Site static-test files (``<prop>_static_<id>.txt``).

Format: a header line ``RPM  CT  CP`` then one ``rpm ct cp`` row per line, whitespace separated,
LF or CRLF endings, RPM integer or decimal.  UIUC's coefficients use n in rev/s and the diameter D,
``CT = T/(rho n^2 D^4)``, ``CP = P/(rho n^3 D^5)`` with P the SHAFT power.  They are converted to the
thesis's convention (``T = rho pi r^4 C_T w^2``, ``P = rho pi r^5 C_P w^3``)::

    C_T = CT * 4/pi^3        C_P = CP * 4/pi^4

Output columns: ``speed_rad_s``, ``c_t_1``, ``c_p_1`` (thesis convention) and the originals
``c_t_uiuc_1``, ``c_p_uiuc_1``; index ``line`` (1-based file line).
"""

from __future__ import annotations

import math
from pathlib import Path

from aliv3_ident.core.errors import InputError
from aliv3_ident.core.units import RPM
from aliv3_ident.ingest.readers.csv_tidy import finite_float

CT_FACTOR = 4.0 / math.pi ** 3   # UIUC CT -> thesis C_T
CP_FACTOR = 4.0 / math.pi ** 4   # UIUC CP -> thesis C_P


def read(path: Path, spec=None):
    """Read a UIUC static propeller file into a DataFrame (index ``line``).

    Raises
    ------
    InputError
        Empty or non-text file, a header other than ``RPM CT CP``, a row without three numbers,
        a negative or zero RPM.

    Parameters
    ----------
    path : Path
        The UIUC ``*_static_*.txt`` file.
    spec : LogSpec, optional
        The log's bench.yaml entry (the common reader signature; not used).
    """
    import pandas as pd

    path = Path(path)
    raw = path.read_bytes()
    if not raw.strip():
        raise InputError("file is empty", file=path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(f"not UTF-8 text (byte {e.start})", file=path) from None
    lines = text.splitlines()
    hline = next((i for i, l in enumerate(lines) if l.strip()), None)
    header = lines[hline].split()
    if [h.upper() for h in header] != ["RPM", "CT", "CP"]:
        raise InputError(f"expected the header 'RPM CT CP', found '{lines[hline].strip()}'",
                         file=path, row=hline + 1)
    rows, index = [], []
    for i, line in enumerate(lines[hline + 1:], start=hline + 2):
        if not line.strip():
            continue
        cells = line.split()
        if len(cells) != 3:
            raise InputError(f"{len(cells)} values, expected 3 (RPM CT CP)", file=path, row=i)
        vals = [finite_float(c, path, i, h) for h, c in zip(header, cells)]
        if vals[0] <= 0:
            raise InputError("RPM must be positive", file=path, row=i, column=header[0])
        rows.append(vals)
        index.append(i)
    if not rows:
        raise InputError("no data rows after the header", file=path, row=hline + 2)
    df = pd.DataFrame({
        "speed_rad_s": [r[0] * RPM for r in rows],
        "c_t_1": [r[1] * CT_FACTOR for r in rows],
        "c_p_1": [r[2] * CP_FACTOR for r in rows],
        "c_t_uiuc_1": [r[1] for r in rows],
        "c_p_uiuc_1": [r[2] for r in rows],
    }, index=pd.Index(index, name="line"))
    df.attrs["headers"] = {"speed_rad_s": header[0], "c_t_1": header[1], "c_p_1": header[2],
                           "c_t_uiuc_1": header[1], "c_p_uiuc_1": header[2]}
    df.attrs["source"] = str(path)
    return df
