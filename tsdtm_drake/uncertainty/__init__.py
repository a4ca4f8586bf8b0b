"""Frequency under uncertainty: uncertain structural inputs (inputs), the structural model with exact eigen-sensitivities
in them (structural), and the propagation methods: Monte Carlo (mc), polynomial chaos (pce), first order (first_order)."""
