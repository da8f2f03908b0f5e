"""The machine a benchmark ran on, recorded beside its figures (mrseat.machine)."""
from mrseat.machine import machine

__all__ = ["machine"]
