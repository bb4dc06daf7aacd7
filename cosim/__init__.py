"""Co-simulation of a telescopic robotic excavator: FMUs in C, a Python master, paper scenarios."""

__version__ = "0.1.0"
