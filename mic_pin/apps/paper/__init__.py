"""Reproductions of the paper's examples (Moosavian & Papadopoulos): one module per example."""

__all__: list[str] = []
