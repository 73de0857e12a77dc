"""The model stage: arm descriptions, elastic-link models, kinematics, the derivation of the
equations of motion (SymPy and CasADi), URDF import, LaTeX views and the canonical arms."""
