"""colour-science, imported once without its "Matplotlib not installed" warning."""

import warnings

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import colour

__all__ = ["colour"]
