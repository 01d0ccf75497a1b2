"""Fixed-point C generation: integer program, Python twin, jinja2 rendering."""
