"""The analysis stage: constraints phi(p, t) = 0 and their Jacobians, the side of the arm, the
constrained/free decomposition and modal analysis."""
