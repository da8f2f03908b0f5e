"""MREA design study (SPEC.md §1.2, "Design optimisation"; docs/DESIGN.md).

  model.py     one geometry evaluated term by term on the BPM of physics/bpm.py (plain and modified), vectorised
               over geometries; the design bounds; the magnetic circuit's current
  pareto.py    the epsilon-constraint front: maximise F_MR s.t. F_V(v) <= eps, multi-start SLSQP, one task per
               (coil count, eps) on the batch executor
  device.py    a design of the front written as a device file of config/absorbers/ that every tool accepts
  codesign.py  each design of the front against the sink-rate crash envelope (TTC-cc and CSLC), ranked

Layer: above physics (it evaluates the BPM and runs sink-rate drops), below analysis.
"""
