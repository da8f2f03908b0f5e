"""Identification from test data (issue 15): the absorber's empirical and low-speed laws, the occupant's 4-DOF
model; readers for CSV, a SIL trace.csv and ISO-MME. A layer beside tuning: above physics and control, below
analysis (see .importlinter)."""
