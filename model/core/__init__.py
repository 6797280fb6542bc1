"""The core every layer stands on: situations, the fixed-point spec, the LFSR, the sensor model, file I/O.

It imports nothing else of famnn (checked by import-linter: docs/architecture.md).
"""
