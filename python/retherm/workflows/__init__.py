"""End-to-end workflows as package functions, each with a console script: :mod:`.demo` (``retherm-demo``)."""
