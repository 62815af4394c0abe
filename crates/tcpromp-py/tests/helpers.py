"""Small helpers of the test suite (pytest puts this folder on sys.path)."""


def nums(values):
    """Numbers as a CLI list, every float written exactly (repr round-trips)."""
    return ",".join(repr(float(v)) for v in values)
