"""Result pytrees -> pandas DataFrames that carry their inputs (I/O edge, not jitted)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .._core.status import status_message


def equilibrium_frame(result, **inputs) -> pd.DataFrame:
    """One row per case: the given inputs (broadcast) followed by every result field."""
    fields = result._asdict()
    shape = np.shape(fields["status"])
    columns = {name: np.broadcast_to(np.asarray(v), shape).reshape(-1) for name, v in inputs.items()}
    for name, v in fields.items():
        columns[name] = np.asarray(v).reshape(-1)
    columns["status_message"] = np.asarray(
        status_message(np.asarray(fields["status"]).reshape(-1)), dtype=object
    )
    return pd.DataFrame(columns)
