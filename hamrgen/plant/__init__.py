"""The plant model: one symbolic CasADi expression and what derives from it."""
