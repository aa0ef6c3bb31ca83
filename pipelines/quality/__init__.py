"""Data expectations: Great Expectations suites in ``expectations/`` and the runner that applies them."""

from pipelines.quality.gx import (
    ExpectationFailure,
    ValidationOutcome,
    load_suite,
    submit_validation,
    validate_frame,
)

__all__ = ["ExpectationFailure", "ValidationOutcome", "load_suite", "submit_validation", "validate_frame"]
