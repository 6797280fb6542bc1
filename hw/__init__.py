"""Amaranth hardware mirroring the fixed-point model (not yet written: see the issues)."""
