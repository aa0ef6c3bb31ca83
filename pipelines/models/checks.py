"""Table-level checks that a row-wise GX suite cannot express."""

from __future__ import annotations

import pandas as pd

from pipelines.models.terms import FIT_KEY, MODEL_TERMS

KEY = list(FIT_KEY)


def term_set_problems(coefficients: pd.DataFrame) -> pd.DataFrame:
    """Fit keys whose rows do not list exactly their model's terms (missing or extra terms).

    The GX suite checks the recorded ``n_terms`` against the model; this recounts the rows themselves,
    so it also catches rows lost after the table was written.
    """
    rows = []
    for key, g in coefficients.groupby(KEY, dropna=False, sort=False):
        want, have = set(MODEL_TERMS[key[0]]), set(g["term"])
        if want != have or len(g) != len(want):
            rows.append(
                dict(zip(KEY, key, strict=True))
                | {
                    "missing": ",".join(sorted(want - have)),
                    "extra": ",".join(sorted(have - want)),
                    "rows": len(g),
                }
            )
    return pd.DataFrame(rows, columns=[*KEY, "missing", "extra", "rows"])
