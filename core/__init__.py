"""The core every stage builds on: units, diagnostics, the errors, the System IR and the
symbols of model expressions, and the numerical constants. It imports nothing else of
ptmc; ``dsl`` and ``compiler`` depend on it (and on ``elements``), never on each other."""
